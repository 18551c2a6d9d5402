"""The names of the vehicle's axes and channels, defined once for the whole package.

Every table, CSV header, TOML key and figure that names an axis or a channel takes the
name from here (the metric names live with the metrics, :mod:`quadafc.analysis.metrics`;
the scheme names with the registry, :mod:`quadafc.control.registry`).
"""

from __future__ import annotations

__all__ = ["DOF", "INPUT_CHANNELS", "POSITIONS", "STATE_NAMES", "TRACKED"]

#: The six degrees of freedom, in the paper's order: the positions, then the Euler angles.
#: They name the disturbance channels (d1-d3 in m/s^2, M_dp-M_dr in rad/s^2) and the loops
#: of the cascade alike.
DOF = ("x", "y", "z", "phi", "theta", "psi")

#: The position axes (the paper's tables compare the schemes on these).
POSITIONS = DOF[:3]

#: The state vector's twelve entries: the degrees of freedom and their rates.
STATE_NAMES = (*DOF, *(f"{n}_dot" for n in DOF))

#: The axes a reference moves and the step metrics are taken on.
TRACKED = ("x", "y", "z", "psi")

#: The channels behind the four inputs U1-U4 (altitude, roll, pitch, yaw): AFC's and the
#: self-tuning's, and the inner loops of the baselines.
INPUT_CHANNELS = ("z", "phi", "theta", "psi")
