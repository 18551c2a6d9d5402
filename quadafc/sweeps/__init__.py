"""Monte Carlo sweeps over perturbed scenarios, batched in process or on a Dask cluster."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from quadafc.sweeps.runner import read_sweep, run_chunk, run_sweep
from quadafc.sweeps.spec import Parameter, SweepSpec, load_spec

__all__ = ["Parameter", "SweepSpec", "load_spec", "read_sweep", "run_chunk", "run_sweep", "sweep"]


def sweep(spec: SweepSpec | str | Path, out: str | Path | None = None, **kwargs) -> pd.DataFrame:
    """Run a sweep (a spec object or a spec file) and return its table; with ``out``, stream
    it there (a folder that already holds a sweep is refused: read it back with
    :func:`read_sweep`, or pass ``resume=True``). Keyword arguments go to :func:`run_sweep`."""
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    return run_sweep(spec, out, **kwargs)
