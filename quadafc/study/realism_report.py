"""Writing the realism study: realism.csv, realism_runs.csv, one figure per factor, and
report.md / report.html with the findings in numbers."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from quadafc.control.registry import SCHEMES
from quadafc.io import write_csv
from quadafc.study.realism import (
    GYRO_TYPICAL,
    IMU_TYPICAL,
    ROTOR_DRAG,
    W20,
    RealismResult,
    residual,
    wind_forcing,
)
from quadafc.study.report import text_table, write_pages

__all__ = ["findings", "main_table", "summary", "write_realism"]

AFC = [s for s, v in SCHEMES.items() if v.afc]
OTHERS = [s for s in SCHEMES if s != "pid"]
#: The rules the findings use, stated in the report: AFC's advantage has *shrunk* at the
#: first level where the ratio (AFC z error / PID's) is at least SHRUNK times its value in
#: the paper's setting, and *vanished* where it reaches 1.
SHRUNK = 2.0


def _g(v: float, digits: int = 2) -> str:
    if v is None or not np.isfinite(v):
        return "-"
    return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.3g}"


def _ratio_cell(row: pd.Series) -> str:
    if row.diverged_runs == row.seeds:
        return f"div {row.diverged_runs}/{row.seeds}"
    text = _g(row.z_ratio_mean)
    if row.seeds > 1 and np.isfinite(row.z_ratio_min):
        text += f" [{_g(row.z_ratio_min)}-{_g(row.z_ratio_max)}]"
    if row.diverged_runs:
        text += f" (div {row.diverged_runs}/{row.seeds})"
    return text


def main_table(res: RealismResult, spread: bool = False) -> pd.DataFrame:
    """Per factor and level: PID's z RMS error [mm] from the transient and every other
    scheme's ratio to it, "from the transient / over the last quarter" (means over seeds;
    ``spread``: the from-the-transient ratio with its range instead); ``div k/N``: k of N
    seeds diverged, ``*``: some did (the mean is over the others)."""
    t = res.table
    rows = []
    for f in res.factors:
        for li, lv in enumerate(f.levels):
            if li == 0 and rows:  # every factor starts from the paper's setting: shown once
                continue
            sub = t[(t.factor == f.name) & (t.level_index == li)].set_index("scheme")
            pid = sub.loc["pid"]
            row = {"factor": "(every factor's first level)" if li == 0 else f.title,
                   "level": "the paper's setting" if li == 0 else lv.label,
                   "seeds": int(pid.seeds)}  # fmt: skip
            row["PID z RMS [mm]"] = (
                f"div {pid.diverged_runs}/{pid.seeds}" if pid.diverged_runs == pid.seeds
                else _g(1e3 * pid.z_rms_mean, 3))  # fmt: skip
            for s in OTHERS:
                r = sub.loc[s]
                if r.diverged_runs == r.seeds:
                    row[s.upper()] = f"div {r.diverged_runs}/{r.seeds}"
                elif spread:
                    row[s.upper()] = _ratio_cell(r)
                else:
                    row[s.upper()] = (f"{_g(r.z_ratio_mean)} / {_g(r.z_late_ratio_mean)}"
                                      + ("*" if r.diverged_runs else ""))  # fmt: skip
            rows.append(row)
    return pd.DataFrame(rows)


def _range(r: pd.Series, col: str, k: float = 1.0) -> str:
    """`` [lowest-highest]`` seed of metric ``col`` (times ``k``) of row ``r``; empty for a
    deterministic setting or one whose every seed diverged."""
    if r.seeds > 1 and r.diverged_runs < r.seeds:
        return f" [{_g(k * r[f'{col}_min'])}-{_g(k * r[f'{col}_max'])}]"
    return ""


#: The factors whose levels are settings side by side, not a sweep of one value.
SIDE_BY_SIDE = ("combined", "estimator")


def _factor_table(res: RealismResult, name: str) -> pd.DataFrame:
    t = res.table[res.table.factor == name]
    horizontal = name.startswith("turbulence") or name in SIDE_BY_SIDE
    late = res.config.duration - res.config.late
    rows = []
    for _, r in t.iterrows():
        rng = functools.partial(_range, r)
        row = {
            "level": r.level, "scheme": r.scheme.upper(),
            "z RMS [mm]": _g(1e3 * r.z_rms_mean, 3) + rng("z_rms", 1e3),
            "z / PID": _g(r.z_ratio_mean) + (rng("z_ratio") if r.scheme != "pid" else ""),
            f"z / PID, last {late:g} s": _g(r.z_late_ratio_mean) + (
                rng("z_late_ratio") if r.scheme != "pid" else ""),
            "attitude dev. [deg]": _g(math.degrees(r.att_rms_mean)) + rng(
                "att_rms", math.degrees(1)),
            "z jerk [m/s³]": _g(r.z_jerk_mean, 3) + rng("z_jerk"),
        }  # fmt: skip
        if horizontal:
            row["x, y RMS [mm]"] = f"{_g(1e3 * r.x_rms_mean, 3)}, {_g(1e3 * r.y_rms_mean, 3)}"
        row["max tilt [deg]"] = _g(r.tilt_max_mean, 2)
        row["rotor samples clipped"] = _g(r.clipped_mean, 3)
        row["diverged"] = f"{r.diverged_runs}/{r.seeds}" if r.diverged_runs else "no"
        rows.append(row)
    return pd.DataFrame(rows)


def _ratios(
    res: RealismResult, name: str, scheme: str, col: str = "z_ratio_mean"
) -> list[tuple[str, float, int, int]]:
    t = res.table[(res.table.factor == name) & (res.table.scheme == scheme)]
    return [(r.level, r[col], int(r.diverged_runs), int(r.seeds)) for _, r in
            t.sort_values("level_index").iterrows()]  # fmt: skip


def _verdict(rs: list[tuple[str, float, int, int]]) -> str:
    """Where a ratio sequence (the paper's level first) reaches SHRUNK x its first value
    and where it reaches 1, by the rules of the report."""
    r0 = rs[0][1]
    shrunk = next((lb for lb, r, d, n in rs[1:] if d < n and r >= SHRUNK * r0), None)
    gone = next((lb for lb, r, d, n in rs[1:] if d < n and r >= 1.0), None)
    parts = []
    if gone is not None:
        parts.append(f"**no advantage at {gone}**")
    if shrunk is not None and shrunk != gone:
        parts.append(f"at least halved at {shrunk}")
    return ", ".join(parts) or "more than half kept at every level"


def findings(res: RealismResult, name: str) -> list[str]:
    """One line per AFC scheme: its ratio at each level, from the transient and over the
    last quarter of the run, and where the advantage shrinks (ratio at least SHRUNK x the
    paper's), vanishes (ratio >= 1) or the runs diverge; then the z jerk."""
    out = []
    late = res.config.duration - res.config.late
    for s in AFC:
        rs = _ratios(res, name, s)
        rl = _ratios(res, name, s, "z_late_ratio_mean")
        seq = []
        for (label, r, div, n), (_, q, _, _) in zip(rs, rl, strict=True):
            if div == n:
                seq.append(f"div {div}/{n} at {label}")
                continue
            cell = f"{_g(r)} / {_g(q)}" + (f" (div {div}/{n})" if div else "")
            seq.append(f"{cell} at {label}")
        div = next((lb for lb, _r, d, _n in rs[1:] if d), None)
        verdict = (f"From {res.config.transient:g} s: {_verdict(rs)}; last {late:g} s: "
                   f"{_verdict(rl)}")  # fmt: skip
        if div is not None:
            verdict += f"; **diverges at {div}**"
        out.append(f"- {s.upper()}: " + "; ".join(seq) + ". " + verdict + ".")
    t = res.table[res.table.factor == name]
    jerk = []
    for li in (0, int(t.level_index.max())):
        lv = t[t.level_index == li].set_index("scheme")
        afc = lv.loc[AFC].z_jerk_mean.dropna()
        rng = f"{_g(afc.min(), 3)}-{_g(afc.max(), 3)}" if len(afc) else "-"
        jerk.append(f"PID {_g(lv.loc['pid'].z_jerk_mean, 3)}, AFC schemes {rng} at "
                    f"{lv.level.iloc[0]}")  # fmt: skip
    out.append("- z RMS jerk [m/s³]: " + "; ".join(jerk) + ".")
    return out


def summary(res: RealismResult) -> list[str]:
    """One line per factor: the AFC schemes' ratio in the paper's setting and at the last
    level, and which schemes lose the advantage or diverge, from which level."""
    out = []
    for f in res.factors:
        t = res.table[(res.table.factor == f.name) & res.table.scheme.isin(AFC)]
        first, last = t[t.level_index == 0], t[t.level_index == len(f.levels) - 1]

        def span(rows: pd.DataFrame) -> str:
            ok = rows[rows.diverged_runs < rows.seeds]
            a, b = ok.z_ratio_mean, ok.z_late_ratio_mean
            text = (f"{_g(a.min())}-{_g(a.max())} / {_g(b.min())}-{_g(b.max())}" if len(ok)
                    else "every run diverged")  # fmt: skip
            n_div = int((rows.diverged_runs > 0).sum())
            if not n_div or not len(ok):
                return text
            return text + f" ({n_div} of {len(rows)} schemes with diverged runs)"

        notes = []
        for s in AFC:
            rs = _ratios(res, f.name, s)
            gone = next((lb for lb, r, d, n in rs[1:] if d < n and r >= 1.0), None)
            div = next((lb for lb, _r, d, _n in rs[1:] if d), None)
            if div is not None:
                notes.append(f"{s.upper()} diverges at {div}")
            elif gone is not None:
                notes.append(f"{s.upper()} no better than PID at {gone}")
        pid = res.table[(res.table.factor == f.name) & (res.table.scheme == "pid")]
        jerk = last.z_jerk_mean.dropna()
        jerk_text = (f"; z jerk {_g(jerk.min(), 2)}-{_g(jerk.max(), 2)} m/s³ against PID's "
                     f"{_g(pid.z_jerk_mean.iloc[-1], 2)}" if len(jerk) else "")  # fmt: skip
        if f.name in SIDE_BY_SIDE:  # settings side by side, not a sweep: each of them
            each = "; ".join(f"{lv.label}: {span(t[t.level_index == i])}"
                             for i, lv in enumerate(f.levels) if i)  # fmt: skip
            out.append(f"- **{f.title}**: AFC schemes' z error ratio to PID {span(first)} in "
                       f"the paper's setting; {each}.")  # fmt: skip
            continue
        line = (f"- **{f.title}**: AFC schemes' z error ratio to PID {span(first)} in the "
                f"paper's setting, {span(last)} at {f.levels[-1].label}{jerk_text}")  # fmt: skip
        out.append(line + (" (" + "; ".join(notes) + ")." if notes else "."))
    return out


def _level(res: RealismResult, name: str, label: str) -> pd.DataFrame:
    t = res.table
    return t[(t.factor == name) & (t.level == label)].set_index("scheme")


def _val(res: RealismResult, name: str, label: str, col: str, scheme: str = "pid-afc") -> float:
    """One number of the table; NaN where the level is not in this run (quick mode)."""
    rows = _level(res, name, label)
    return float(rows.loc[scheme, col]) if scheme in rows.index else math.nan


def _mechanism(res: RealismResult, name: str) -> str:
    cfg = res.config
    f = next(f for f in res.factors if f.name == name)
    base = cfg.base("pid")  # the study's scenario: its vehicle and control sample time
    veh = base.vehicle
    ts = base.control_sample_time
    fs = 1 / ts
    if name == "accel_noise":
        sig = IMU_TYPICAL * math.sqrt(fs)
        return (
            f"A density N gives a per-sample standard deviation N sqrt(f_s) at the {fs:g} Hz "
            f"control rate: {sig:.3g} m/s² at the typical {IMU_TYPICAL:.2g} (m/s²)/√Hz, "
            f"{10 * sig:.3g} m/s² at 10x. AFC adds IN alpha' to the thrust command every sample, "
            f"unfiltered, so the thrust command carries m x that: {veh.mass * sig:.2g} N (hover "
            f"needs {veh.hover_thrust:.3g} N). The vehicle's mass filters it before it reaches "
            "z, so the error grows slowly while the jerk (the derivative of the acceleration) "
            "takes the noise at full rate. The paper's PID reads position and attitude (the "
            "pose sensor, ideal here), never the IMU: its rows do not change."
        )
    if name == "gyro_noise":
        n_rotor = 4 * (round(cfg.duration / ts) + 1)

        def share(i: int) -> str:
            label = f.levels[min(i, len(f.levels) - 1)].label
            return f"{_g(100 * _val(res, name, label, 'clipped_mean') / n_rotor)} %"

        sig = math.sqrt(2) * GYRO_TYPICAL * math.sqrt(fs) / ts
        return (
            "AFC's angular acceleration is the backward difference of the measured rate over "
            f"one {1e3 * ts:g} ms sample, so white rate noise N becomes sqrt(2) N sqrt(f_s) / Ts: "
            f"{sig:.3g} rad/s² per sample at the typical {GYRO_TYPICAL:.3g} (rad/s)/√Hz, a torque "
            f"noise of Ixx x that = {veh.ixx * sig:.2g} N m on roll and pitch. It acts on the "
            "attitude channels, not on z: read the attitude panel. The vehicle's inertia "
            "integrates white torque noise twice, so the attitude hardly moves; the command "
            "does: with the paper's ideal actuators a rotor whose commanded speed squared is "
            f"negative still pushes as commanded, and that happens in {share(0)} of PID-AFC's "
            f"rotor samples in the paper's setting, {share(2)} at the typical and {share(3)} at "
            "10x noise ('rotor samples clipped'). Real rotors would rectify that noise: see the "
            "combined settings."
        )
    if name in ("imu_latency", "imu_lowpass", "motor_lag"):
        late = cfg.duration - cfg.late
        paper = _level(res, name, f.levels[0].label).loc["pid-afc"]
        lines = []
        for lv in f.levels[1:]:
            g = residual(lv, ts)
            if g is None or lv.label.startswith(("0 ", "none")):
                continue
            here = _level(res, name, lv.label).loc["pid-afc"]
            lines.append(
                f"{lv.label}: |1 - G| = {g:.3f}; from {cfg.transient:g} s predicted "
                f"{math.hypot(paper.z_ratio_mean, g):.3f}, measured {here.z_ratio_mean:.3f}; "
                f"last {late:g} s predicted {math.hypot(paper.z_late_ratio_mean, g):.3f}, "
                f"measured {here.z_late_ratio_mean:.3f}"
            )
        if name == "motor_lag":
            text = (
                "With ideal sensors T' is the force the rotors actually produce, so AFC "
                "estimates the disturbance exactly (one sample late) and then asks the motors "
                "for it: the correction reaches the vehicle through the lag G = 1 / (tau s + 1)"
            )
        else:
            text = (
                "With T' delayed and filtered like alpha' (afc_sync), AFC's estimate of a "
                "disturbance d is G d, G the transfer function of the "
                + ("delay" if name == "imu_latency" else "filter")
            )
        text += (
            ", and a part |1 - G(j 2 pi f)| of a sine of frequency f is left for the PID to "
            "reject. Added in quadrature to what AFC leaves in the paper's setting (PID-AFC's "
            "ratio there), it predicts PID-AFC's ratio: " + "; ".join(lines) + "."
        )
        if name == "imu_latency":
            lat = max(lv.value for lv in f.levels[1:] if math.isfinite(lv.value)) / 1e3
            tau = lat + ts  # the latency and AFC's one sample
            text += (
                " For a pure delay tau the cancellation is lost (|1 - G| >= 1) once the phase "
                "lag reaches 60 degrees, tau >= 1 / (6 f): against the 1 Hz sine only near "
                f"{1e3 / 6:.0f} ms, but with {1e3 * lat:g} ms of IMU latency (plus the one "
                "sample) AFC no longer helps against anything faster than "
                f"1 / (6 x {tau:.3g} s) = {1 / (6 * tau):.2g} Hz."
            )
        if name == "motor_lag":
            text += (
                f" From {cfg.transient:g} s the rotors' start-up saturation at TW 2 (the "
                "factor below) adds its slow transient; over the last "
                f"{late:g} s the prediction holds. PID suffers from the lag too (its ratio is 1 "
                "by definition; its error is in the table)."
            )
        return text
    if name == "motor_lag_command":

        def poles(tau_ms: float) -> str:
            r = math.sqrt(math.exp(-ts / (tau_ms / 1e3)))
            zeta = -math.log(r) / math.hypot(math.log(r), math.acos(r))
            return (f"at {tau_ms:g} ms radius {r:.4f}, damping {zeta:.2f}, near "
                    f"{math.acos(r) / (2 * math.pi * ts):.0f} Hz")  # fmt: skip

        taus = [lv.value for lv in f.levels[1:] if lv.value > 0]
        return (
            "With the IMU model and no speed telemetry, AFC's T' is the thrust and torques of "
            "the rotor speeds the mixer commanded, after clipping them to the limits "
            "(sensors.afc_thrust = 'mixer', the default), while the rotors deliver them "
            "through the lag. T' - IN alpha' then holds the motors' own lag error, which AFC "
            "adds back to the command: the AFC loop tries to invert the lag. For a mass in a "
            "linear model (input u, force F = L u, one-sample AFC delay) the loop's poles "
            "solve z² - 2 a z + a = 0, a = exp(-Ts / tau): radius sqrt(a), a damping ratio "
            "of about 0.5 sqrt(Ts / tau); "
            + "; ".join(poles(t) for t in taus)
            + ": stable but barely damped. PID-AFC over the last "
            f"{res.config.duration - res.config.late:g} s: "
            + ", ".join(
                f"{lv.label} {_g(_val(res, name, lv.label, 'z_late_ratio_mean'))}"
                for lv in f.levels[1:]
            )
            + " of PID's error. With T' the force the rotors produce (the motor-lag factor "
            "above, or sensors.afc_thrust = 'rotors') that loop does not exist."
        )
    if name == "motor_lag_raw":
        lag0 = f.levels[1].label
        return (
            "T' from the controller's command before the mixer clips it (sensors.afc_thrust "
            "= 'command'): where a rotor saturates, the command exceeds the force produced, "
            "AFC reads the shortfall as a disturbance and asks for more, a wind-up of its own "
            f"(PID-AFC at {lag0}: {_g(_val(res, name, lag0, 'clipped_mean'), 3)} control "
            "samples with a rotor at a limit, against "
            f"{_g(_val(res, 'motor_lag_command', lag0, 'clipped_mean'), 3)} with T' from "
            "the clipped speeds). This is why the mixer's clipped speeds are the default."
        )
    if name == "rotor_limits":
        b = res.config.base("pid")
        tw = min(lv.value for lv in f.levels[1:])  # the tightest limits of the factor
        late = res.config.duration - res.config.late
        return (
            "The paper's raw set-point step makes the PID's derivative term kick: the first "
            "control samples command far more thrust and torque than hovering needs "
            "(docs/paper-notes.md), and with the paper's ideal actuators a rotor may even push "
            "backwards (a negative omega squared, applied as commanded). Real rotors cannot: "
            "with TW 100 only the lower limit (omega >= 0) binds, and the kick rectified by it "
            "leaves a sustained oscillation; an upper limit (TW 4 and below) caps the kick. "
            "Where a rotor sits at a limit, T' (the command, or the force the rotors give) and "
            "the force AFC assumes part ways ('rotor samples clipped': at a limit). "
            f"Hover needs {b.vehicle.hover_thrust:.3g} N; TW {tw:g} leaves "
            f"{(tw - 1.0) * b.vehicle.hover_thrust:.3g} N of headroom. The rotors saturate in the "
            "first tenths of a second, at the step, and the saturated start leaves a slow "
            "transient (integrators wound up during saturation) that is still decaying after "
            f"5 s: PID-AFC's ratio at TW 2 is {_g(_val(res, name, 'TW 2', 'z_ratio_mean'))} "
            f"from 5 s but {_g(_val(res, name, 'TW 2', 'z_late_ratio_mean'))} over the last "
            f"{late:g} s, against {_g(_val(res, name, 'paper', 'z_late_ratio_mean'))} in the "
            "paper's setting. The limits cost AFC its start, not its disturbance rejection."
        )
    if name == "inertia_mismatch":
        return (
            "For a mass m with IN = f m and AFC's one-sample delay, Q*_k = (1 - f) u_{k-1} - f m "
            "d_{k-1}: at low frequency AFC still cancels the disturbance whatever f, but scales "
            "the PID's effective gain by 1 / f, and the AFC loop has a pole at 1 - f, stable "
            "for 0 < f < 2. So a crude IN should cost little until f nears 2; the sweep's "
            "0.5-1.5 stays inside. PID-ILAFC starts from the wrong IN and learns it; PID-FLAFC "
            "does not use the factor (same numbers by construction)."
        )
    if name in ("turbulence", "turbulence_drag"):
        k = 0.01 if name == "turbulence" else ROTOR_DRAG
        parts = []
        for sev in ("light", "moderate", "severe"):
            h, v = wind_forcing(k, sev, 10.0)
            parts.append(f"{sev} {h:.3g} / {v:.3g}")
        paper = (
            "The paper's drag coefficient, 0.01 1/s, turns even severe turbulence into a "
            "force of a few hundredths of a m/s²: next to the sine disturbance's RMS of "
            f"{1 / math.sqrt(2):.3g} m/s² on z it is invisible. That is itself a finding: on "
            "the paper's vehicle, wind cannot be what AFC is for. "
            if name == "turbulence"
            else f"With a rotor drag of {ROTOR_DRAG:g} 1/s (not the paper's vehicle) the same "
            "turbulence reaches tenths of a m/s², and PID's largest tilt after 5 s grows to "
            f"{_g(_val(res, name, 'severe', 'tilt_max_mean', 'pid'))} degrees under severe "
            "turbulence, near the cascade's 20 degree limit on phi_d, theta_d: there the "
            "loops are no longer linear, and the sine's effect on the attitude (the twin "
            "difference) grows with the turbulence for every scheme. "
        )
        return (
            paper + "RMS drag force per unit mass, horizontal / vertical [m/s²], "
            f"k x sigma at 10 m, airspeed W20 ({', '.join(f'{W20[s]:.3g}' for s in W20)} m/s): "
            + "; ".join(parts)
            + ". The wind acts through the drag on x, y and z only; AFC runs on z, phi, theta "
            "and psi, so the horizontal part meets PID alone (the x, y column)."
        )
    if name == "combined":
        return (
            "The combined settings use the IMU model with lagged motors, where AFC's T' is the "
            "thrust of the commanded rotor speeds (sensors.afc_thrust = 'mixer', the "
            "default): the loop of the factor 'Motor time constant, AFC's T' from the "
            "commanded speeds', now with IMU latency, noise and, in the harsh setting, a wrong "
            "IN on top. The rows 'T' from rotor speeds' change only that "
            "(sensors.afc_thrust = 'rotors', as ESC speed telemetry would give): a diagnosis "
            "of what the lag in T' costs, not a tuning; every gain stays the paper's. "
            f"Seeds: {cfg.seeds} per setting."
        )
    if name == "estimator":
        return _estimator_note(res)
    return ""


def _estimator_note(res: RealismResult) -> str:
    """What the estimator changes, in the table's numbers: PID's and PID-AFC's z error and
    jerk with the pose read as it is, through each estimator, and with alpha' from it."""
    f = next(f for f in res.factors if f.name == "estimator")
    raw = f.levels[1].label

    def cell(label: str, scheme: str) -> str:
        z = _val(res, "estimator", label, "z_rms_mean", scheme)
        j = _val(res, "estimator", label, "z_jerk_mean", scheme)
        if math.isnan(z):
            return "diverged"
        return f"{_g(1e3 * z, 3)} mm, {_g(j, 3)} m/s³"

    parts = [f"{lv.label}: PID {cell(lv.label, 'pid')}, PID-AFC {cell(lv.label, 'pid-afc')}"
             for lv in f.levels[1:]]  # fmt: skip
    return (
        "Each row is the typical combined setting with a pose sensor that is not perfect "
        "(the combined factor's pose is the truth at every sample): motion capture at 100 Hz, "
        "5 ms late, with 1 mm, 1 cm/s and 2 mrad of white noise per sample, or GNSS at 10 "
        "Hz, 100 ms late, 0.5 m and 0.1 m/s, with a barometer of 0.1 m at 50 Hz (the "
        "constants MOCAP, GNSS, BARO of quadafc/study/realism.py). 'Read as it is': the "
        "controller reads the held motion-capture sample and the gyroscope, no estimator. "
        "The estimators ([estimator], docs/scenarios.md) predict with the IMU and fuse the "
        "pose at its samples; with GNSS they fuse no attitude (it gives none) and the "
        "barometer's altitude at 50 Hz. 'alpha' from it': AFC's force-channel acceleration "
        "is the estimator's R(f - b_a) - g (sensors.afc_accel = 'estimator'), the "
        "accelerometer's reading turned with the estimated attitude and cleared of the "
        "estimated bias: as noisy as the accelerometer itself, since neither filter has a "
        "disturbance-force state. Without an attitude from the pose sensor the "
        "complementary filter corrects the tilt with the accelerometer's direction, which on "
        "a multicopter is the thrust axis at any tilt; the EKF sees a tilt error through "
        "the GNSS velocity. z RMS error and z RMS jerk (means over the seeds; 'diverged': "
        "every seed): "
        + "; ".join(parts)
        + f". The first row ({raw}) is the baseline of the others."
    )


def _settings_text(res: RealismResult) -> list[str]:
    cfg = res.config
    scn = cfg.base()
    return [
        f"- Every run: the paper's scenario (`StudyConfig().base()`: Table 3 vehicle, Table 4 "
        f"gains, derivative filter N = 100, raw set-point step at t = 0 to x = y = z = 1 m), "
        f"the 1 Hz sine of amplitude 1 on z, phi and theta, {cfg.duration:g} s at dt = "
        f"{1e3 * scn.dt:g} ms; one departure at a time (the first level of every factor is "
        "the paper's setting, whose numbers a plain `quadafc.simulate` of that scenario "
        "reproduces to the bit).",
        f"- Metrics over t = {cfg.transient:g}-{cfg.duration:g} s "
        f"(`MetricsConfig(window=({cfg.transient:g}, {cfg.duration:g}))`) at every plant step: "
        "z RMS error, z RMS jerk; the attitude deviation, RMS over phi and theta of the "
        "run minus its twin without the disturbance (same setting and seed), from the state "
        f"recorded every {cfg.save_every} steps (module docstring of quadafc/study/realism.py); "
        f"and the z RMS error over the last {cfg.duration - cfg.late:g} s from that record, "
        "which tells a transient still decaying at 5 s from the steady response.",
        f"- Stochastic settings (sensor noise, turbulence) run under seeds 1-{cfg.seeds}; PID "
        "and each scheme see the same noise for the same seed, so the ratio is taken seed by "
        "seed. Tables give the mean and, in brackets, the lowest and the highest seed. "
        "Deterministic settings run once.",
        f"- The ratio is a scheme's z RMS error over PID's under the same setting and seed: "
        f"AFC's advantage is *at least halved* at the first level where the ratio reaches "
        f"{SHRUNK:g} times its value in the paper's setting, and *gone* where it reaches 1. "
        "A diverged run (the engine's criteria: tilt beyond 90 degrees, ...) has no metrics; "
        "`div k/N` counts them. Nothing was tuned: every scheme keeps the paper's gains.",
        f"- Typical MEMS noise: accelerometer {IMU_TYPICAL:.3g} (m/s²)/√Hz = 300 ug/√Hz "
        "(ICM-20602 datasheet 100, MPU-6000 400 ug/√Hz), gyroscope "
        f"{GYRO_TYPICAL:.3g} (rad/s)/√Hz = 0.01 deg/s/√Hz (datasheets 0.004-0.005; doubled "
        "for vibration); accelerometer and gyroscope noise are separate factors and appear "
        "together only in the combined settings.",
    ]


def report_md(res: RealismResult, figures: dict[str, str], command: str) -> str:
    cfg = res.config
    tm = res.timing
    parts = [
        "# quadafc: where active force control stops helping, and why",
        "",
        f"Produced by `{command}`"
        + (
            " (quick mode: two levels per factor, "
            f"{cfg.duration:g} s runs, one seed; not for conclusions)"
            if cfg.quick
            else ""
        )
        + ". "
        f"{res.n_runs} runs (every scheme, factor, level and seed, a setting shared by "
        "factors once, each with its twin without the disturbance for the attitude "
        f"deviation) in one batch of {res.groups} (scheme, stages) groups, simulated "
        f"in {tm['simulate']:.1f} s ({tm['total']:.1f} s with the metrics) on this machine, "
        "the kernel compile included if it was not cached. Data: `realism.csv` (one row "
        "per factor, level and scheme), `realism_runs.csv` (one row per run and seed).",
        "",
        "## Settings and rules",
        "",
        *_settings_text(res),
        "",
        "## Summary",
        "",
        "Per factor, the four AFC schemes (PID-AFC, PID-ILAFC, PID-FLAFC, ST-FPID-AFC): the "
        "range of their z RMS error over PID's (below 1: AFC helps), from "
        f"{cfg.transient:g} s / over the last {cfg.duration - cfg.late:g} s. In the paper's "
        f"setting the error from {cfg.transient:g} s still holds the tail of the step "
        "response; the last seconds measure the disturbance rejection alone, and there AFC's "
        "advantage is larger and falls further. The sections below give every level, the "
        "mechanism in numbers, the jerk and the attitude.",
        "",
        *summary(res),
        "",
        "## Each scheme's z RMS error over PID's, every factor and level",
        "",
        f"PID's own error from {cfg.transient:g} s in mm; for every other scheme the mean "
        f"ratio over seeds, from {cfg.transient:g} s / over the last "
        f"{cfg.duration - cfg.late:g} s (`*`: some seeds diverged, the mean is over the "
        "others; `div k/N`: k of N diverged).",
        "",
        text_table(main_table(res)),
        "",
    ]
    where = (f"**Where the advantage goes**: z error ratio to PID, from {cfg.transient:g} s / "
             f"over the last {cfg.duration - cfg.late:g} s (the disturbance alone, the step's "
             "tail gone).")  # fmt: skip
    for f in res.factors:
        parts += [f"## {f.title}", "", f"{f.note}." if f.note else "", "",
                  "**Why.** " + _mechanism(res, f.name), "", where, "",
                  *findings(res, f.name), "",
                  text_table(_factor_table(res, f.name)), ""]  # fmt: skip
        if f.name in figures:
            parts += [f"![{f.title}](figures/{figures[f.name]}.png)", ""]
    parts += [
        "## Left out",
        "",
        "- The pose sensor (position, velocity, attitude) stays ideal: the paper's PID reads "
        "only it, so the IMU factors reach the AFC term alone. A real attitude estimate "
        "comes from the same IMU, and its noise and lag would reach the PID too.",
        "- Bias and bias random walk, a mean wind, gusts, weak motors, a thrust-coefficient "
        "error and other disturbances than the paper's 1 Hz sine; the AFC formulation "
        "options (afc.gravity, afc.thrust_for_attitude: their own table in "
        "docs/paper-notes.md).",
        "- Two-factor interactions beyond the three combined settings.",
        "",
    ]
    return "\n".join(parts)


def write_realism(
    res: RealismResult,
    out: str | Path,
    *,
    command: str = "quadafc study --realism",
    svg: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write realism.csv, realism_runs.csv, figures/*.png, report.md and report.html."""
    from quadafc import plots

    say = progress or (lambda _msg: None)
    out = Path(out)
    write_csv(out / "realism.csv", res.table)
    write_csv(out / "realism_runs.csv", res.runs)
    say("drawing figures")
    figures = {}
    for f in res.factors:
        stem = f"realism_{f.name}"
        # a factor whose every level has a value (IN / true) is drawn in the value's order
        values = [lv.value for lv in f.levels]
        order = None
        if all(np.isfinite(values)):
            order = [lv.label for lv in sorted(f.levels, key=lambda lv: lv.value)]
        fig = plots.realism_figure(res.table, f.name, f.title, order,
                                   f.name not in SIDE_BY_SIDE)  # fmt: skip
        plots.save_figure(fig, out / "figures" / stem, ["png", "svg"] if svg else ["png"])
        figures[f.name] = stem
    say("writing the report")
    md = report_md(res, figures, command)
    write_pages(out, md, "quadafc realism study")
    return out
