"""A controller exported as a self-contained C99 library (``quadafc export-c``).

:func:`write_library` writes, into a folder:

- ``NAME.h``: the API: ``NAME_real`` (``double`` or ``float``), the sizes and the layouts
  of the measurement and reference records, ``NAME_state`` (parameters and state),
  ``NAME_init``, ``NAME_step`` and ``NAME_step_with`` (parameters and state held elsewhere);
- ``NAME.c``: the step written from the controller's Python source
  (:mod:`quadafc.export.c_emit`) and the scenario's parameters baked in as a ``const``
  table. No heap, no globals that change, nothing from the C library but ``math.h``;
- ``NAME_sil.c``: the entry quadafc's own loop calls (double records either way), used by
  ``scheme = "c"`` (:mod:`quadafc.control.c_library`); a flight build leaves it out;
- ``crazyflie/``: a worked wrapper for the Crazyflie's out-of-tree controller API, with stub
  headers standing for the firmware's, so it compiles here;
- ``README.md`` and ``export.json`` (what the loop needs to load it: the sizes, the record
  layout versions, the real type).

Every file is a function of the controller's source, the parameters, the real type and
the quadafc version: exporting twice writes the same bytes. Each header comment carries
a SHA-256 of the whole library with that line blanked (``content hash``).
"""

from __future__ import annotations

import hashlib
import json
import re
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from quadafc.control.c_library import EXPORT_FILE, LIBRARY_FORMAT
from quadafc.control.protocol import controller_name, step_function
from quadafc.export.c_emit import CStep, c_literal, emit_step
from quadafc.records import (
    M_ACC,
    M_BARO,
    M_STATE,
    M_T,
    M_TS,
    M_UPREV,
    N_MEAS,
    N_REF,
    R_ACC,
    R_JERK,
    R_POS,
    R_VEL,
)

__all__ = ["EXPORT_FILE", "LIBRARY_FORMAT", "c_name", "library_files", "write_library"]

_HASH = "content hash: "


def _version() -> str:
    try:
        return metadata.version("quadafc")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def c_name(name: str) -> str:
    """A C identifier from a scheme name (``pid-ilafc`` -> ``pid_ilafc``)."""
    out = re.sub(r"\W", "_", name).strip("_").lower() or "controller"
    return out if not out[0].isdigit() else "c_" + out


def _table(values: np.ndarray, real: str) -> str:
    if values.size == 0:
        return "    0"  # C has no empty initialiser; the table then has one unused slot
    items = [c_literal(v, real) for v in values]
    lines = []
    for i in range(0, len(items), 4):
        lines.append("    " + ", ".join(items[i : i + 4]) + ",")
    return "\n".join(lines)


_RECORDS = [
    ("M_T", M_T, 1, "time t of this sample, s"),
    ("M_TS", M_TS, 1, "control sample time, s"),
    ("M_STATE", M_STATE, 12, "x, y, z [m], phi, theta, psi [rad], then their time derivatives"),
    ("M_ACC", M_ACC, 6, "x'', y'', z'' [m/s^2], phi'', theta'', psi'' [rad/s^2] (AFC's alpha')"),
    ("M_UPREV", M_UPREV, 4, "U1 [N], U2..U4 [N m] applied over the previous sample"),
    ("M_BARO", M_BARO, 1, "barometer altitude [m] (NaN without one)"),
    ("N_MEAS", N_MEAS, 0, "measurement record length"),
    ("R_POS", R_POS, 4, "x, y, z [m], psi [rad] set-points"),
    ("R_VEL", R_VEL, 4, "their first derivatives"),
    ("R_ACC", R_ACC, 4, "their second derivatives"),
    ("R_JERK", R_JERK, 4, "their third derivatives"),
    ("N_REF", N_REF, 0, "reference record length"),
]


def _header(n: str, step: CStep, real: str, np_: int, nx: int, info: dict[str, Any]) -> str:
    N = n.upper()
    rec = "\n".join(f"#define {N}_{k} {v}  /* {f'{s} slot(s): ' if s else ''}{d} */"
                    for k, v, s, d in _RECORDS)  # fmt: skip
    return f"""/* {n}.h: the {info["scheme"]} controller, exported by quadafc {info["version"]}.
 * Generated from the controller's Python source; do not edit.
 * Real type: {real}. Parameters: {info["parameters"]}.
 * {_HASH}@@HASH@@
 */
#ifndef {N}_H
#define {N}_H

#ifdef __cplusplus
extern "C" {{
#endif

typedef {real} {n}_real;  /* (not float_t: math.h's own float_t is a different type) */

#define {N}_N_PARAM {np_}
#define {N}_N_STATE {nx}
#define {N}_N_U 4
#define {N}_FLOAT32 {int(real == "float")}

/* The measurement record meas[] and the reference record ref[]: offsets and meaning. */
{rec}

/* Parameters and state of one controller instance: no heap, copy it freely. */
typedef struct {{
    {n}_real p[{max(np_, 1)}];  /* the parameters ({np_}); {n}_init fills them */
    {n}_real x[{max(nx, 1)}];  /* the state ({nx}), advanced by each step */
}} {n}_state;

/* The parameters and the initial state baked in at export. */
extern const {n}_real {n}_default_params[];
extern const {n}_real {n}_initial_state[];

/* Fill s with the baked-in parameters and the initial state. */
void {n}_init({n}_state *s);

/* One control sample: read meas[{N}_N_MEAS] and ref[{N}_N_REF], write u[4] = U1 [N],
 * U2, U3, U4 [N m]; advances s->x. Call it every {N}_M_TS seconds (meas[{N}_M_TS]). */
void {n}_step({n}_state *s, const {n}_real meas[], const {n}_real ref[], {n}_real u[]);

/* The same step on parameters p[{N}_N_PARAM] and state x[{N}_N_STATE] held elsewhere. */
void {n}_step_with(const {n}_real p[], {n}_real x[], const {n}_real meas[],
                   const {n}_real ref[], {n}_real u[]);

#ifdef __cplusplus
}}
#endif

#endif /* {N}_H */
"""


def _source(n: str, step: CStep, real: str, p: np.ndarray, x0: np.ndarray,
            info: dict[str, Any]) -> str:  # fmt: skip
    zero = "0.0f" if real == "float" else "0.0"
    warn = "".join(f"\n * float: {w}" for w in step.warnings)
    return f"""/* {n}.c: the {info["scheme"]} controller, exported by quadafc {info["version"]}.
 * Generated from the controller's Python source; do not edit.{warn}
 * {_HASH}@@HASH@@
 */
#include <math.h>

#include "{n}.h"

const {n}_real {n}_default_params[{max(p.size, 1)}] = {{
{_table(p, real)}
}};

const {n}_real {n}_initial_state[{max(x0.size, 1)}] = {{
{_table(x0, real)}
}};

{step.source}
void {n}_init({n}_state *s)
{{
    int i;
    for (i = 0; i < {p.size}; i++) {{
        s->p[i] = {n}_default_params[i];
    }}
    for (i = 0; i < {x0.size}; i++) {{
        s->x[i] = {n}_initial_state[i];
    }}
}}

void {n}_step_with(const {n}_real p[], {n}_real x[], const {n}_real meas[],
                   const {n}_real ref[], {n}_real u[])
{{
    u[0] = {zero}; /* an output the step leaves unwritten is zero */
    u[1] = {zero};
    u[2] = {zero};
    u[3] = {zero};
    {step.core}(p, x, meas, ref, u);
}}

void {n}_step({n}_state *s, const {n}_real meas[], const {n}_real ref[], {n}_real u[])
{{
    {n}_step_with(s->p, s->x, meas, ref, u);
}}
"""


def _sil(n: str, real: str, np_: int, nx: int, info: dict[str, Any]) -> str:
    head = f"""/* {n}_sil.c: the entry quadafc's loop calls ([controller] library, scheme "c").
 * Double records in and out, whatever {n}_real is; not part of a flight build.
 * {_HASH}@@HASH@@
 */
#include "{n}.h"

void {n}_sil(const double *p, double *x, const double *meas, const double *ref, double *u);
"""
    if real == "double":
        return (
            head
            + f"""
void {n}_sil(const double *p, double *x, const double *meas, const double *ref, double *u)
{{
    {n}_step_with(p, x, meas, ref, u);
}}
"""
        )
    return (
        head
        + f"""
/* The state stays float between samples: a float stored in the double x converts back
 * exactly. The measurement is rounded to float as a flight computer would receive it. */
void {n}_sil(const double *p, double *x, const double *meas, const double *ref, double *u)
{{
    float pf[{max(np_, 1)}], xf[{max(nx, 1)}], mf[{N_MEAS}], rf[{N_REF}], uf[4];
    int i;
    for (i = 0; i < {np_}; i++) {{
        pf[i] = (float)p[i];
    }}
    for (i = 0; i < {nx}; i++) {{
        xf[i] = (float)x[i];
    }}
    for (i = 0; i < {N_MEAS}; i++) {{
        mf[i] = (float)meas[i];
    }}
    for (i = 0; i < {N_REF}; i++) {{
        rf[i] = (float)ref[i];
    }}
    {n}_step_with(pf, xf, mf, rf, uf);
    for (i = 0; i < {nx}; i++) {{
        x[i] = xf[i];
    }}
    for (i = 0; i < 4; i++) {{
        u[i] = uf[i];
    }}
}}
"""
    )


def library_files(controller: Any, scenario: Any, *, real: str = "double",
                  name: str | None = None, scheme: str | None = None,
                  scenario_label: str = "defaults") -> dict[str, str]:  # fmt: skip
    """The library's files (relative path -> text) for ``controller`` with the parameters
    of ``scenario``; ``real`` ``"double"`` or ``"float"``."""
    from quadafc.export.c_stack import crazyflie_files, readme

    scheme = scheme or controller_name(controller)
    n = c_name(name or scheme)
    step = emit_step(controller, real=real, prefix=n)
    p = np.ascontiguousarray(controller.params(scenario), dtype=np.float64).ravel()
    x0 = np.ascontiguousarray(controller.init_state(scenario), dtype=np.float64).ravel()
    info = {
        "scheme": scheme,
        "version": _version(),
        "parameters": f"{scenario_label} ({p.size} values)",
    }
    files = {
        f"{n}.h": _header(n, step, real, p.size, x0.size, info),
        f"{n}.c": _source(n, step, real, p, x0, info),
        f"{n}_sil.c": _sil(n, real, p.size, x0.size, info),
        **crazyflie_files(n),
    }
    manifest = {
        "format": LIBRARY_FORMAT,
        "version": 1,
        "name": n,
        "scheme": scheme,
        "real": real,
        "quadafc_version": info["version"],
        "scenario": scenario_label,
        "n_param": int(p.size),
        "n_state": int(x0.size),
        "n_meas": N_MEAS,
        "n_ref": N_REF,
        "needs_accel": bool(getattr(controller, "needs_accel", True)),
        "sources": [f"{n}.c", f"{n}_sil.c"],
        "float_warnings": list(step.warnings),
        "step_source": _step_origin(controller),
        "probes": {k: int(v) for k, v in dict(getattr(controller, "probes", {}) or {}).items()},
        "inertia_probes": list(getattr(controller, "inertia_probes", ()) or ()),
    }
    files["README.md"] = readme(n, scheme, real, p.size, x0.size, step.warnings)
    files[EXPORT_FILE] = json.dumps(manifest, indent=2, sort_keys=True) + "@@HASHJSON@@"
    digest = hashlib.sha256()
    for rel in sorted(files):
        digest.update(rel.encode() + b"\0" + files[rel].encode() + b"\0")
    h = digest.hexdigest()
    out = {rel: text.replace("@@HASH@@", h) for rel, text in files.items()}
    out[EXPORT_FILE] = out[EXPORT_FILE].replace("@@HASHJSON@@", "")
    data = json.loads(out[EXPORT_FILE])
    data["content_hash"] = h
    out[EXPORT_FILE] = json.dumps(data, indent=2, sort_keys=True) + "\n"
    return out


def _step_origin(controller: Any) -> str:
    fn = getattr(step_function(controller), "py_func", None)
    mod = getattr(fn, "__module__", "?")
    if mod.startswith("quadafc_generated."):  # a composed scheme's generated step
        mod = "quadafc_generated (composed by quadafc.control.cascade)"
    return f"{mod}.{getattr(fn, '__name__', '?')}"


def write_library(folder: str | Path, files: dict[str, str]) -> list[Path]:
    """Write ``files`` (from :func:`library_files`) under ``folder``."""
    out = []
    for rel, text in sorted(files.items()):
        path = Path(folder) / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        out.append(path)
    return out
