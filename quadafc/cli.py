"""Command-line interface: ``quadafc run``, ``quadafc schemes``.

Bad input prints one line naming the field, the value and what is allowed, and exits 2.
A run that diverges still writes what it computed up to that time, says where it stopped,
and exits 3.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

EXIT_OK, EXIT_USAGE, EXIT_DIVERGED = 0, 2, 3

_CHANNELS = ("x", "y", "z", "phi", "theta", "psi")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump, exit 2
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _number(name: str, positive: bool = True):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name}: got {text!r}; allowed: a number{' > 0' if positive else ''}"
            ) from None
        if not math.isfinite(v) or (positive and v <= 0):
            raise argparse.ArgumentTypeError(
                f"{name}: got {text!r}; allowed: a finite number{' > 0' if positive else ''}"
            )
        return v

    return parse


def _axes(text: str) -> tuple[str, ...]:
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in parts if p not in _CHANNELS]
    if not parts or bad or len(set(parts)) != len(parts):
        raise argparse.ArgumentTypeError(
            f"--axes: got {text!r}; allowed: a comma-separated list of distinct channels from "
            + ", ".join(_CHANNELS)
        )
    return parts


def build_parser() -> argparse.ArgumentParser:
    from quadafc import __version__

    p = _Parser(
        prog="quadafc",
        description="Simulate a quadrotor under disturbance with PID and AFC-based controllers "
        "(Abdelmaksoud, Mailah & Abdallah, IEEE Access 2020).",
    )
    p.add_argument("--version", action="version", version=f"quadafc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser(
        "run",
        help="simulate one scenario and write timeseries.csv, metrics.json, response.png",
        description="Simulate one scenario. Options given here override the scenario file. "
        "Writes DIR/timeseries.csv, DIR/metrics.json and DIR/response.png and prints a "
        "metrics table. Exit status: 0 completed, 2 bad input, 3 the run diverged.",
    )
    r.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        metavar="SCENARIO.toml",
        help="scenario file (default: the paper's scenario, steps to x = y = z = 1 m)",
    )
    r.add_argument(
        "--scheme",
        metavar="NAME",
        help="control scheme: a name from 'quadafc schemes' or module:Class (default: pid)",
    )
    r.add_argument(
        "--disturbance",
        choices=("none", "sine", "pulse"),
        help="replace the scenario's disturbances with one of the paper's: sine "
        "(amplitude 1, 1 Hz) or pulse (amplitude 1, period 2 s, width 30 %%, delay 1 s)",
    )
    r.add_argument(
        "--axes",
        type=_axes,
        default=None,
        help="channels the --disturbance acts on, comma-separated from "
        "x,y,z,phi,theta,psi (default: z,phi,theta)",
    )
    r.add_argument(
        "--frequency-unit",
        choices=("Hz", "rad/s"),
        default="Hz",
        help="unit of the paper's '1 Hz' sine (default Hz; rad/s is Simulink's field)",
    )
    r.add_argument("--duration", type=_number("--duration"), help="simulated time, s (default 20)")
    r.add_argument("--dt", type=_number("--dt"), help="plant step, s (default 0.001)")
    r.add_argument(
        "--control-dt",
        type=_number("--control-dt"),
        help="controller sample time, s, a multiple of --dt (default: --dt)",
    )
    r.add_argument(
        "--engine",
        choices=("compiled", "python", "ivp"),
        default="compiled",
        help="compiled fixed-step RK4 (default), python, or solve_ivp RK45 rtol 1e-3",
    )
    r.add_argument(
        "--out",
        type=Path,
        default=Path("results/run"),
        metavar="DIR",
        help="output folder (default results/run)",
    )
    r.add_argument("--no-plot", action="store_true", help="skip response.png")

    st = sub.add_parser(
        "study",
        help="run the paper's whole comparative study and write tables, figures and a report",
        description="Every scheme under the sinusoidal and the pulsating disturbance, the "
        "body-jerk study (Tables 5, 6) and the paper's claims checked. Writes "
        "DIR/timeseries/*.csv, characteristics.csv, table5.csv, table6.csv, claims.csv, "
        "figures/*.png, report.md and report.html.",
    )
    st.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        metavar="DIR",
        help="output folder (default results)",
    )
    st.add_argument("--svg", action="store_true", help="also write every figure as SVG")
    st.add_argument(
        "--sensitivity",
        action="store_true",
        help="repeat the claims over the unstated choices and write sensitivity.csv",
    )
    st.add_argument(
        "--frequency-unit",
        choices=("Hz", "rad/s"),
        default="Hz",
        help="unit of the paper's '1 Hz' sine (default Hz)",
    )
    st.add_argument(
        "--reference",
        choices=("step", "min_jerk"),
        default="step",
        help="raw set-point steps (the paper, default) or a 5 s minimum-jerk move",
    )

    sw = sub.add_parser(
        "sweep",
        help="Monte Carlo sweep over perturbed scenarios (docs/sweeps.md)",
        description="Run every sample of SPEC.toml under every scheme, streaming one Parquet "
        "part per chunk to DIR/parts with DIR/manifest.json. In process by default; "
        "--workers N starts a Dask LocalCluster, --scheduler joins an existing cluster. "
        "The same spec gives the same table whichever way it runs.",
    )
    sw.add_argument("spec", type=Path, metavar="SPEC.toml")
    sw.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output folder (default results/sweep-NAME)",
    )
    sw.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="finish an interrupted sweep in DIR (same spec only)",
    )
    sw.add_argument("--workers", type=int, default=None, help="Dask LocalCluster of N processes")
    sw.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="address of a running Dask scheduler",
    )
    sr = sub.add_parser(
        "sweep-report",
        help="summary statistics and figures of a sweep folder",
        description="Write DIR/summary.csv, DIR/summary.md and DIR/figures/.",
    )
    sr.add_argument("dir", type=Path, metavar="DIR")

    sub.add_parser("schemes", help="list the control schemes", description="List the schemes.")
    return p


def _scenario(args: argparse.Namespace):
    from quadafc.scenario import Scenario, paper_disturbance

    scn = Scenario.from_toml(args.scenario) if args.scenario else Scenario(name="default")
    changes = {}
    for key in ("scheme", "duration", "dt"):
        v = getattr(args, key)
        if v is not None:
            changes[key] = v
    if args.control_dt is not None:
        changes["control_dt"] = args.control_dt
    if args.disturbance is not None:
        axes = args.axes or ("z", "phi", "theta")
        changes["disturbances"] = paper_disturbance(args.disturbance, axes, args.frequency_unit)
        if not args.scenario:
            changes["name"] = f"default-{args.disturbance}"
    elif args.axes is not None:
        from quadafc.errors import ConfigError

        raise ConfigError("--axes", ",".join(args.axes), "only together with --disturbance")
    return scn.replace(**changes) if changes else scn


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def metrics_table(metrics: dict) -> str:
    """A plain-text table of per-axis metrics."""
    from quadafc.analysis.metrics import METRIC_NAMES

    axes = metrics["axes"]
    head = ["axis", *METRIC_NAMES]
    rows = [[a] + [_fmt(axes[a].get(k)) for k in METRIC_NAMES] for a in axes]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in [head, *rows]]
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    from quadafc.io import write_csv, write_json
    from quadafc.sim.engine import simulate

    scn = _scenario(args)
    result = simulate(scn, engine=args.engine)
    out: Path = args.out
    df = result.to_dataframe(0)
    write_csv(out / "timeseries.csv", df)
    metrics = result.metrics(0)
    metrics["settings"] = {
        "dt": scn.dt,
        "control_dt": scn.control_sample_time,
        "duration": scn.duration,
        "engine": args.engine,
        "jerk_method": scn.metrics.jerk_method,
        "disturbances": [
            {"kind": d.kind, **{k: v for k, v in vars(d).items()}} for d in scn.disturbances
        ],
    }
    write_json(out / "metrics.json", metrics)
    if not args.no_plot:
        from quadafc.plots import response_figure, save_figure

        save_figure(response_figure(result, 0), out / "response.png")
    print(f"{scn.name}: scheme {scn.scheme}, {scn.duration:g} s at dt = {scn.dt:g} s "
          f"({args.engine}); outcome: {metrics['outcome']}")  # fmt: skip
    if metrics["axes"] is not None:
        print(metrics_table(metrics))
    print(f"wrote {out / 'timeseries.csv'}, {out / 'metrics.json'}"
          + ("" if args.no_plot else f", {out / 'response.png'}"))  # fmt: skip
    if result.divergences[0] is not None:
        print(f"quadafc: {scn.name}: {result.divergences[0]}", file=sys.stderr)
        return EXIT_DIVERGED
    return EXIT_OK


def cmd_study(args: argparse.Namespace) -> int:
    import time

    from quadafc.study.paper import StudyConfig, run_sensitivity, run_study
    from quadafc.study.report import write_study

    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    cfg = StudyConfig(frequency_unit=args.frequency_unit, reference=args.reference)
    res = run_study(cfg, progress=say)
    sens = run_sensitivity(progress=say) if args.sensitivity else None
    write_study(res, args.out, svg=args.svg, sensitivity=sens, progress=say)
    print()
    for _, c in res.claims.iterrows():
        print(f"{c.verdict:>15}  {c.claim}: {c.ours}")
    print()
    t5 = res.tables["table5"]
    print("Table 5 (sine on z), RMS body jerk x, y, z  [ours | paper]")
    for case in t5.case.unique():
        rows = t5[t5.case == case]
        ours = ", ".join(f"{v:.2f}" for v in rows.rms_jerk)
        paper = ", ".join(f"{v:.2f}" for v in rows.paper_rms_jerk)
        print(f"  {case:<28} {ours:<28} | {paper}")
    print(f"wrote {args.out / 'report.md'} and {args.out / 'report.html'} "
          f"in {time.perf_counter() - t0:.1f} s")  # fmt: skip
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    from quadafc.errors import ConfigError
    from quadafc.sweeps import load_spec, run_sweep

    spec = load_spec(args.spec)
    if args.resume is not None and args.out is not None and args.out != args.resume:
        raise ConfigError("--out", str(args.out), "the same folder as --resume, or nothing")
    out = args.resume or args.out or Path("results") / f"sweep-{spec.name}"
    df = run_sweep(spec, out, resume=args.resume is not None, workers=args.workers,
                   scheduler=args.scheduler, progress=True)  # fmt: skip
    div = int((df.outcome == "diverged").sum())
    print(f"{spec.name}: {len(df)} runs ({spec.samples} samples x {len(spec.schemes)} schemes), "
          f"{div} diverged; parts in {out / 'parts'}")  # fmt: skip
    return EXIT_OK


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from quadafc.sweeps import read_sweep
    from quadafc.sweeps.report import write_sweep_report

    write_sweep_report(read_sweep(args.dir), args.dir)
    print(f"wrote {args.dir / 'summary.csv'}, {args.dir / 'summary.md'}, {args.dir / 'figures'}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadafc`` command."""
    from quadafc.errors import ConfigError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            return cmd_run(args)
        if args.command == "study":
            return cmd_study(args)
        if args.command == "sweep":
            return cmd_sweep(args)
        if args.command == "sweep-report":
            return cmd_sweep_report(args)
        if args.command == "schemes":
            from quadafc.control.registry import describe_schemes

            print(describe_schemes())
            return EXIT_OK
        parser.print_help()
        return EXIT_USAGE
    except ConfigError as e:
        print(f"quadafc: error: {e}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
