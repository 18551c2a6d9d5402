"""The paper's schemes as compositions of blocks, and the composition itself.

:class:`CascadeScheme` composes the cascade (Table 4 PID loops, the thrust and attitude
law) with a gain source (``"table4"`` or the fuzzy schedule of Zhao et al. 1993) and, when
``afc`` is on, the AFC term with an inertia estimator (``"fixed"`` crude approximation,
``"learned"`` eq. 32, ``"fuzzy"`` Table 1). It is a compiled controller like any user's:
its ``step`` is generated from the template :mod:`quadafc.control._cascade_step` with only
the blocks it uses. Any combination is allowed, e.g. the fuzzy gain schedule with the
learned inertia, which the paper does not study::

    register_scheme("st-fpid-ilafc", lambda: CascadeScheme(gains="fuzzy", afc=True,
                                                          inertia="learned"))
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from quadafc._jit import KERNEL, load_module, options_source
from quadafc._layout import LOOPS
from quadafc.control import _cascade_step as template
from quadafc.control import afc as afc_block
from quadafc.control import fuzzy_inertia, learning, selftuning
from quadafc.control.afc import nominal_inertia
from quadafc.control.cascade import N_CASCADE
from quadafc.control.fuzzy import _MAX_CAND
from quadafc.control.layout import Block, Layout
from quadafc.control.settings import ControlSettings
from quadafc.errors import require_choice

__all__ = ["BUILTIN", "CascadeScheme"]

N_WORK = template.W_CAND + _MAX_CAND
_INERTIA = {"fixed": 0, "learned": 1, "fuzzy": 2}


def _nominal(scn: ControlSettings) -> dict[str, float]:
    # The controller's belief of each channel's inertia: the configured absolute IN where
    # given (so a sweep that perturbs the vehicle keeps the controller's model fixed), else
    # the vehicle's value. Learning bounds and the fuzzy range are relative to it.
    return {**nominal_inertia(scn.vehicle), **scn.afc.inertia}


class CascadeScheme:
    """The paper's cascade composed from blocks (a compiled controller).

    Parameters
    ----------
    gains : {"table4", "fuzzy"}
        Fixed gains from ``scenario.pid`` or the fuzzy self-tuning schedule
        (``scenario.self_tuning``).
    afc : bool
        Add active force control on ``scenario.afc.channels``.
    inertia : {"fixed", "learned", "fuzzy"}
        The AFC's estimated inertia (``scenario.afc``, ``scenario.learning``,
        ``scenario.fuzzy_inertia``).
    name : str
    """

    def __init__(
        self,
        gains: str = "table4",
        afc: bool = False,
        inertia: str = "fixed",
        name: str = "",
        description: str = "",
    ) -> None:
        self.gains = require_choice("gains", gains, ("table4", "fuzzy"))
        if not isinstance(afc, bool):
            raise TypeError("afc: expected True or False")
        self.afc = afc
        self.inertia = require_choice("inertia", inertia, tuple(_INERTIA))
        self.name = name or self._default_name()
        self.description = description or f"cascade: gains {gains}" + (
            f", AFC with {inertia} inertia" if afc else ""
        )
        blocks = [
            Block("pid", 48, 12, lambda s: s.pid.pack_loops(s.control_sample_time)),
            Block("cascade", N_CASCADE, 7, lambda s: s.pid.pack_cascade(s.vehicle)),
        ]
        if afc:
            blocks.append(Block("afc", afc_block.N_PARAM, afc_block.N_STATE, self._pack_afc))
            if inertia == "learned":
                blocks.append(Block("learning", learning.N_PARAM, 0, self._pack_learning))
            if inertia == "fuzzy":
                blocks.append(Block("fuzzy_inertia", fuzzy_inertia.N_PARAM, 0, self._pack_fuzzy))
        if self.gains == "fuzzy":
            blocks.append(Block("self_tuning", selftuning.N_PARAM, 0, self._pack_st))
        blocks += [Block("rates", 0, 12), Block("work", 0, N_WORK)]
        self.layout = Layout(blocks)
        self._module: Any = None

    def _default_name(self) -> str:
        base = "st-fpid" if self.gains == "fuzzy" else "pid"
        if not self.afc:
            return base
        return base + {"fixed": "-afc", "learned": "-ilafc", "fuzzy": "-flafc"}[self.inertia]

    # -- packing ---------------------------------------------------------------------------
    def _pack_afc(self, scn: ControlSettings) -> np.ndarray:
        out = afc_block.pack(scn.afc, scn.vehicle)
        if self.inertia == "fuzzy":  # IN starts at the low end; the first sample sets it
            nominal = _nominal(scn)
            lo = scn.fuzzy_inertia.inertia_range[0]
            for c, name in enumerate(LOOPS):
                out[c * afc_block.A_PER + afc_block.A_IN0] = lo * nominal[name]
        return out

    @staticmethod
    def _pack_learning(scn: ControlSettings) -> np.ndarray:
        return learning.pack(scn.learning, _nominal(scn))

    @staticmethod
    def _pack_fuzzy(scn: ControlSettings) -> np.ndarray:
        return fuzzy_inertia.pack(scn.fuzzy_inertia, _nominal(scn))

    @staticmethod
    def _pack_st(scn: ControlSettings) -> np.ndarray:
        return selftuning.pack(scn.self_tuning, scn.pid.gains)

    def params(self, scenario: ControlSettings) -> np.ndarray:
        """Parameter vector for ``scenario``, shape (layout.n_param,)."""
        return self.layout.pack(scenario)

    def init_state(self, scenario: ControlSettings) -> np.ndarray:
        return self.layout.init(scenario)

    def lanes_ready(self, params: np.ndarray) -> bool:
        """Whether the lane kernel may run this scheme's lane rewrite for parameter rows
        ``params`` (B, n_param): what its fuzzy blocks assume there
        (:func:`quadafc._jit.lanes_assume`) holds in every row (ordered output sets whose
        centroid plans have no tails: the paper's systems). Otherwise the lane kernel
        calls the scheme per lane."""
        p = np.asarray(params)
        for name, block in (("fuzzy_inertia", fuzzy_inertia), ("self_tuning", selftuning)):
            o = self.layout.p.get(name)
            if o is not None and not block.lanes_ready(p[..., o : o + block.N_PARAM]):
                return False
        return True

    @property
    def self_tuning(self) -> bool:
        """True when the gains come from the fuzzy schedule."""
        return self.gains == "fuzzy"

    @property
    def needs_accel(self) -> bool:
        return self.afc

    @property
    def probes(self) -> dict[str, int]:
        """State slots recorded with every saved sample: the estimated inertia IN."""
        if not self.afc:
            return {}
        o = self.layout.x["afc"]
        return dict(zip(self.inertia_probes, range(o, o + len(LOOPS)), strict=True))

    @property
    def inertia_probes(self) -> tuple[str, ...]:
        """The probes that hold the estimated inertia of each loop (x ... psi), recorded
        as ``SimulationResult.inertia``; none without AFC."""
        return tuple(f"IN_{c}" for c in LOOPS) if self.afc else ()

    # -- code ------------------------------------------------------------------------------
    def source(self) -> str:
        """The generated module's text: the template with this composition's header."""
        L = self.layout
        off = lambda d, k: d.get(k, 0)  # noqa: E731
        lines = [
            "import numba",
            '_CACHE = globals().get("_CACHE", True)',
            f"AFC = {self.afc}",
            f"INERTIA = {_INERTIA[self.inertia]}",
            f"SCHEDULE = {self.gains == 'fuzzy'}",
            "P_PID, P_CASC, P_AFC, P_LEARN, P_FUZZY, P_ST = "
            + ", ".join(str(off(L.p, k)) for k in
                        ("pid", "cascade", "afc", "learning", "fuzzy_inertia", "self_tuning")),
            "X_PID, X_EPREV, X_INIT, X_IN, X_RATES, X_WORK = "
            + ", ".join(str(v) for v in (L.x["pid"], L.x["cascade"], L.x["cascade"] + 6,
                                         off(L.x, "afc"), L.x["rates"], L.x["work"])),
            f"A_IN0 = {afc_block.A_IN0}",
            f"A_PER = {afc_block.A_PER}",
            "A_GRAVITY, A_GACC, A_THRUST = "
            f"{afc_block.A_GRAVITY}, {afc_block.A_GACC}, {afc_block.A_THRUST}",
            "measured_forces = specific_force = afc_term = learn = fuzzy_inertia = st_gains = None",
            "scheduled = None",
        ]  # fmt: skip
        if self.afc:
            lines.append(
                "from quadafc.control.afc import afc_term, measured_forces, specific_force"
            )
            if self.inertia == "learned":
                lines.append("from quadafc.control.learning import learn")
            if self.inertia == "fuzzy":
                lines.append("from quadafc.control.fuzzy_inertia import fuzzy_inertia")
        if self.gains == "fuzzy":
            lines.append("from quadafc.control.selftuning import scheduled, st_gains")
        text = Path(template.__file__).read_text()
        a = text.index("# <composition>")
        b = text.index("# </composition>")
        text = text[:a] + "# <composition>\n" + "\n".join(lines) + "\n" + text[b:]
        text = text.replace("@kernel\n", f"@numba.njit(cache=_CACHE, {options_source(KERNEL)})\n")
        text = re.sub(r"^from quadafc\._jit import kernel\n", "", text, flags=re.M)
        return f"# Generated scheme {self.name!r}; do not edit.\n" + text

    def module(self) -> Any:
        if self._module is None:
            stem = "scheme_" + "".join(c if c.isalnum() else "_" for c in self.name)[:40]
            self._module = load_module(stem, self.source(), [])
        return self._module

    @property
    def step(self) -> Any:
        """The compiled step ``step(p, x, meas, ref, u)``."""
        return self.module().step

    def __reduce__(self) -> tuple:
        return (CascadeScheme, (self.gains, self.afc, self.inertia, self.name, self.description))

    def __repr__(self) -> str:
        return (f"CascadeScheme(gains={self.gains!r}, afc={self.afc}, inertia={self.inertia!r}, "
                f"name={self.name!r})")  # fmt: skip


#: The paper's six schemes: name -> (description, composition).
BUILTIN: dict[str, tuple[str, dict[str, Any]]] = {
    "pid": ("Cascaded PID, Table 4 gains, Simulink parallel form (paper III.A)", {}),
    "pid-afc": ("PID + active force control, estimated inertia by crude approximation",
                {"afc": True}),
    "pid-ilafc": ("PID + AFC, estimated inertia tuned on line by PD-type iterative learning "
                  "(eq. 32)", {"afc": True, "inertia": "learned"}),
    "pid-flafc": ("PID + AFC, estimated inertia from a Mamdani fuzzy system (Table 1)",
                  {"afc": True, "inertia": "fuzzy"}),
    "st-fpid": ("Fuzzy self-tuning PID after Zhao, Tomizuka & Isaka 1993 (Table 2)",
                {"gains": "fuzzy"}),
    "st-fpid-afc": ("Fuzzy self-tuning PID + AFC with crude-approximation inertia",
                    {"gains": "fuzzy", "afc": True}),
}  # fmt: skip
