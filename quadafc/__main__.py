"""``python -m quadafc``: the command line, the same as the ``quadafc`` script."""

import sys

from quadafc.cli import main

sys.exit(main())
