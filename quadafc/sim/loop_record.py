"""The loop's argument record: every array and constant a batch's loop reads or writes, by
name, in one object.

Both generated loops (:mod:`quadafc.sim._loop_template`, :mod:`quadafc.sim._lane_template`)
and the Gymnasium driver (:mod:`quadafc.envs._batch`) take one :class:`LoopRecord` and read
its fields by name (Numba types a NamedTuple's fields statically, so this costs nothing in
the compiled code); :meth:`quadafc.sim.loop.Simulation.record` builds it, the one place the
arrays are put together. What changes between calls of one batch (the steps ``k0``..``k1``,
``save_every``, whether the metrics accumulate) is passed beside it.

Shapes: B lanes; ``n`` recorded samples of this call; the widths of the parameter, state
and stage arrays are the batch's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["LoopRecord"]


class LoopRecord(NamedTuple):
    """The arrays and constants of one batch's loop (see the module docstring)."""

    # parameters, read only
    P: np.ndarray  #: (B, n_p) the controller's parameters
    SP: np.ndarray  #: (B, .) the sensors' parameters
    AP: np.ndarray  #: (B, .) the actuators' parameters
    WP: np.ndarray  #: (B, .) the wind's parameters
    EP: np.ndarray  #: (B, .) the estimator's parameters
    vp: np.ndarray  #: (B, 24) the vehicle
    dist: np.ndarray  #: (B, m, N_DIST_FIELDS) the disturbance components
    nd: np.ndarray  #: (B,) int64, how many of them each lane has
    segs: np.ndarray  #: (B, s, .) the reference segments
    nseg: np.ndarray  #: (B,) int64, how many of them each lane has
    bounds: np.ndarray  #: (B, 3) divergence bounds: tilt, position, rate
    probe_idx: np.ndarray  #: int64, the controller-state slots recorded as probes
    ycfg: np.ndarray  #: (B, 4, 2) the online metrics' per-axis settings
    gcfg: np.ndarray  #: (B, N_CFG) the online metrics' per-run settings
    dt: float  #: plant step, s
    n_steps: int  #: plant steps of the whole run
    n_sub: int  #: plant steps per control sample
    # state, carried between calls
    carry: np.ndarray  #: (B, N_CARRY) plant state, input, rotor speeds, outcome
    X: np.ndarray  #: (B, n_x) the controller's state
    SS: np.ndarray  #: (B, .) the sensors' state
    AS: np.ndarray  #: (B, .) the actuators' state
    WS: np.ndarray  #: (B, .) the wind's state
    ES: np.ndarray  #: (B, .) the estimator's state
    AUX: np.ndarray  #: (B, n_aux) the stages' recorded columns now
    acc: np.ndarray  #: (B, 4, N_ACC) the online metrics' accumulators
    # outputs of this call
    o_x: np.ndarray  #: (B, n, 12) state
    o_ref: np.ndarray  #: (B, n, 4) reference positions and yaw
    o_u: np.ndarray  #: (B, n, 4) U1..U4 applied
    o_w: np.ndarray  #: (B, n, 4) rotor speeds
    o_acc: np.ndarray  #: (B, n, 6) accelerations
    o_d: np.ndarray  #: (B, n, 6) disturbance signals
    o_probe: np.ndarray  #: (B, n, n_probe) probes
    o_aux: np.ndarray  #: (B, n, n_aux) the stages' recorded columns
    n_valid: np.ndarray  #: (B,) int64, samples recorded per lane
