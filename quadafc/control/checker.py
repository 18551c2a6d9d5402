"""A checker every controller passes, in the spirit of Gymnasium's ``env_checker``.

``check_controller(scheme_or_controller)`` runs the checks and raises
:class:`ControllerCheckError` naming the first one that fails and why. Built-in schemes are
checked in the compiled engine, controller objects in the Python engine.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from quadafc.control.base import Controller
from quadafc.scenario import Scenario, paper_disturbance
from quadafc.signals.disturbances import Sine

__all__ = ["ControllerCheckError", "check_controller"]


class ControllerCheckError(AssertionError):
    """A controller failed one of the checks; the message says which and why."""


def _fail(check: str, why: str) -> None:
    raise ControllerCheckError(f"{check}: {why}")


def check_controller(
    subject: str | Controller,
    *,
    make: Callable[[], Controller] | None = None,
    duration: float = 4.0,
    output_bound: float = 1e4,
) -> None:
    """Check a scheme name or a controller object.

    Checks: output shapes for B = 1 and B = 64 and a state that keeps its batch axis; no
    NaN or inf on the default scenario with the paper's sine; same input, same bits (with
    ``make``, a second fresh instance must agree too); a batch equals its single runs;
    bounded outputs (|U| < ``output_bound``) and a completed run under a bounded disturbance.
    """
    from quadafc.sim.engine import simulate

    if isinstance(subject, str):
        base = Scenario(scheme=subject, duration=duration)

        def run(scns):
            return simulate(scns)
    else:
        if not isinstance(subject, Controller):
            _fail("interface", f"{type(subject).__name__} has no init(batch) and step(state, obs)")
        base = Scenario(duration=duration)
        for batch in (1, 64):
            state = subject.init(batch)
            if not isinstance(state, np.ndarray) or state.ndim != 2 or state.shape[0] != batch:
                _fail("init", f"init({batch}) must return an array of shape ({batch}, n); got "
                      f"{getattr(state, 'shape', type(state).__name__)}")  # fmt: skip

        def run(scns):
            return simulate(scns, controller=subject)

    scn = base.replace(disturbances=paper_disturbance("sine"))
    for batch in (1, 64):
        r = run([scn] * batch)
        if r.u.shape != (batch, r.t.size, 4):
            _fail("shapes", f"B = {batch}: inputs of shape {r.u.shape}")
    r1 = run(scn)
    if r1.outcomes[0] != "completed":
        _fail("default scenario", f"the run {r1.divergences[0]}")
    for name in ("state", "u", "accel"):
        if not np.all(np.isfinite(getattr(r1, name))):
            _fail("no NaN", f"non-finite values in {name}")
    r2 = run(scn)
    if not (np.array_equal(r1.state, r2.state) and np.array_equal(r1.u, r2.u)):
        _fail("determinism", "two runs of the same input differ")
    if make is not None:
        r3 = simulate(scn, controller=make())
        if not np.array_equal(r1.u, r3.u):
            _fail("determinism", "a fresh instance gives different inputs")
    variants = [
        scn,
        base.replace(disturbances=paper_disturbance("pulse")),
        base.replace(disturbances=(Sine(0.5, 0.3, "Hz", 1.0, 0.0, ("x", "psi")),)),
    ]
    if isinstance(subject, str):
        rb = run(variants)
        for i, v in enumerate(variants):
            single = run(v)
            if not np.array_equal(rb.state[i], single.state[0]):
                _fail("batch equals single runs", f"scenario {i} differs inside a batch")
    else:
        rb = run([scn, scn])
        if not np.array_equal(rb.state[0], r1.state[0]) or not np.array_equal(
            rb.state[1], r1.state[0]
        ):
            _fail("batch equals single runs", "a batch of two copies differs from the single run")
    bounded = base.replace(disturbances=(Sine(2.0, 1.0, "Hz", 0.0, 0.0, ("z", "phi", "theta")),))
    rbd = run(bounded)
    if rbd.outcomes[0] != "completed":
        _fail("bounded disturbance", f"the run {rbd.divergences[0]}")
    umax = float(np.max(np.abs(rbd.u[0, rbd.t >= 0.5])))
    if not umax < output_bound:
        _fail("bounded outputs", f"max |U| = {umax:g} after 0.5 s, allowed < {output_bound:g}")
