"""One ownership rule for every output folder (quadafc/results_folder.py): every command
writes a manifest; none deletes or replaces a folder holding another command's results,
nested at any depth, without --force; none writes inside another command's results.

The documentation's own sequence is run here: ``make demo``, the README's and every page's
example commands with their own ``--out`` paths (made cheap: short durations, tiny specs),
then ``make demo`` again. Nothing is lost and nothing needs ``--force``.
"""

from __future__ import annotations

import functools
import re
import shlex
import sys
from pathlib import Path

import pytest

from quadafc.cli import main
from quadafc.results_folder import owner, read_manifest, verify, write_manifest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
        *sorted((ROOT / "examples").glob("*.toml"))]  # fmt: skip
_COMMAND = re.compile(r"quadafc ((?:run|study|sweep|sweep-report|tune|benchmark|analyze-loops"
                      r"|animate)\b[^`#|\n]*)")  # fmt: skip


def _doc_commands() -> list[tuple[str, list[str]]]:
    """Every ``quadafc COMMAND ...`` the docs print, as (file, argv) without placeholders."""
    found = []
    for doc in DOCS:
        text = re.sub(r"&&\s*(#\s*)?quadafc", "&& quadafc", doc.read_text(encoding="utf-8"))
        for m in _COMMAND.finditer(text.replace("&&", "\n")):
            line = m.group(1).strip().rstrip(".;,:)")
            if any(c in line for c in "[]<>()") or "DIR" in line or "SPEC" in line:
                continue  # a usage line, not an example
            try:
                argv = shlex.split(line)
            except ValueError:
                continue
            found.append((doc.relative_to(ROOT).as_posix(), argv))
    return found


def _outs(argv: list[str]) -> list[str]:
    """The folders (or files) a command line writes: --out, and sweep-report's DIR."""
    outs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--out"]
    if argv[0] == "sweep-report" and len(argv) > 1:
        outs.append(argv[1])
    return outs


def test_no_documented_path_is_inside_the_demo_results_folder():
    """`make demo` replaces results/ as a whole: a documented --out inside it would make
    the next `make demo` refuse (or, before manifests, delete it)."""
    commands = _doc_commands()
    assert len(commands) > 20, commands  # the docs' examples were found
    demo = (ROOT / "Makefile").read_text().split("demo: ")[1].splitlines()[1].split()
    assert demo[1:] == ["study", "--out", "results"]
    for doc, argv in commands:
        for out in _outs(argv):
            parts = Path(out).parts
            if argv[0] == "study" and "--realism" not in argv and parts == ("results",):
                continue  # the demo's own folder
            assert parts[0] != "results", (doc, argv)
    # the defaults too: beside results, never inside it
    from quadafc.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices
    for name in ("run", "benchmark", "analyze-loops"):
        default = sub[name].get_default("out")
        assert Path(default).parts[0].startswith("results-"), (name, default)


def _cheap(argv: list[str], tmp: Path) -> list[str]:
    """A documented command made cheap, writing where the docs say."""
    cmd = argv[0]
    if cmd == "run":
        if "--metrics-from" in argv:  # after the transient: not in a 50 ms run
            i = argv.index("--metrics-from")
            argv = argv[:i] + argv[i + 2 :]
        return [*argv, "--duration", "0.05", "--no-plot", "-q"]
    if cmd == "tune":
        return ["tune", str(tmp / "tune.toml"), *argv[2:], "-q"]
    if cmd == "sweep":
        return ["sweep", str(tmp / "sweep.toml"), *argv[2:], "-q"]
    if cmd == "benchmark":
        out = _outs(argv) or ["results-benchmark"]  # the default
        return ["benchmark", "--suite", "quick", "--schemes", "pid", "--out", out[0], "-q"]
    if cmd == "animate" and "--frame" in argv:
        i = argv.index("--frame")
        return [*argv[:i], "--frame", "0.02", *argv[i + 2 :], "-q"]
    return [*argv, "-q"]


TUNE = """name = "cheap"
scheme = "pid"
[base]
duration = 0.2
[parameters]
"pid.gains.z.kp" = [4.0, 20.0]
[objective]
window = [0.1, 0.2]
[optimizer]
popsize = 2
maxiter = {maxiter}
seed = 1
"""
SWEEP = """name = "cheap"
samples = 2
chunk_size = 2
schemes = ["pid"]
[base]
duration = 0.05
[parameters]
"vehicle.mass" = { dist = "uniform", low = 0.6, high = 0.7 }
"""


def _snapshot(cwd: Path) -> dict[str, bytes]:
    return {p.relative_to(cwd).as_posix(): p.read_bytes() for p in sorted(cwd.rglob("*"))
            if p.is_file() and not p.is_symlink() and "examples" not in p.parts
            and not p.relative_to(cwd).as_posix().startswith("results/")}  # fmt: skip


def test_readme_then_the_docs_then_make_demo_loses_nothing(tmp_path, monkeypatch, capsys):
    import quadafc.study.paper as paper

    cwd = tmp_path / "clone"
    cwd.mkdir()
    (cwd / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("QUADAFC_FIGURE_WORKERS", "0")
    monkeypatch.setattr(sys, "path", [str(ROOT / "examples"), *sys.path])  # PYTHONPATH=examples
    monkeypatch.setattr(paper, "StudyConfig", functools.partial(paper.StudyConfig, duration=6.0))
    (tmp_path / "tune.toml").write_text(TUNE.format(maxiter=1))
    (tmp_path / "sweep.toml").write_text(SWEEP)
    demo = ["study", "--out", "results", "-q"]
    assert main(demo) == 0  # the README's quick start
    # Then every documented command that is cheap to repeat, with its own paths; the
    # expensive ones (the realism study, analyze-loops' figures, the sensitivity study into
    # results itself) are covered by the test above.
    expensive = {"analyze-loops"}
    ran, seen = [], set()
    for doc, argv in _doc_commands():
        if tuple(_cheap(argv, tmp_path)) in seen:  # the same again leaves the same folders
            continue
        seen.add(tuple(_cheap(argv, tmp_path)))
        if argv[0] in expensive or argv[0] == "study" or {"--resume", "--help"} & set(argv):
            continue
        if argv[0] == "run" and len(argv) > 1 and not argv[1].startswith("-"):
            if not Path(argv[1]).is_file():
                continue  # "quadafc run FILE", "my_scenario.toml": a placeholder
        if argv[0] == "animate" and (argv[1:2] != ["results-run"] or "--frame" not in argv):
            continue  # a GIF of a study: seconds of drawing; the frame shows the rule
        got = main(_cheap(argv, tmp_path))
        err = capsys.readouterr().err
        if argv[0] == "tune" and got == 2 and "--resume" in err:
            continue  # the same folder again: refused, as documented, nothing lost
        if argv[0] == "sweep" and got == 2 and "--resume" in err:
            continue
        assert got == 0, (doc, argv, err)
        ran.append(argv[0])
    assert {"run", "tune", "sweep", "sweep-report", "benchmark", "animate"} <= set(ran), ran
    # tuning.md's "--resume   # more generations": a raised maxiter
    (tmp_path / "tune.toml").write_text(TUNE.format(maxiter=2))
    argv = ["tune", str(tmp_path / "tune.toml"), "--out", "results-tune-ilafc", "--resume", "-q"]
    assert main(argv) == 0, capsys.readouterr().err
    before = _snapshot(cwd)
    assert main(demo) == 0, capsys.readouterr().err  # make demo again: no --force needed
    assert _snapshot(cwd) == before  # nothing beside results/ changed or went
    for folder in cwd.iterdir():
        if folder.is_dir() and read_manifest(folder) is not None:
            assert verify(folder) == [], folder
    for name in ("results-realistic", "results-tune-ilafc", "results-sweep", "results-run"):
        assert owner(cwd / name) is not None, name


@pytest.mark.parametrize("command", ["run", "analyze-loops", "tune", "sweep", "animate"])
def test_no_command_writes_inside_another_commands_results(tmp_path, capsys, command):
    results = tmp_path / "results"
    results.mkdir()
    (results / "report.md").write_text("the study\n")
    write_manifest(results, "study", ["study"])
    spec = tmp_path / "spec.toml"
    spec.write_text(TUNE.format(maxiter=1) if command == "tune" else SWEEP)
    inside = str(results / "mine")
    argv = {
        "run": ["run", "--duration", "0.01", "--no-plot", "--out", inside],
        "analyze-loops": ["analyze-loops", "--out", inside],
        "tune": ["tune", str(spec), "--out", inside],
        "sweep": ["sweep", str(spec), "--out", inside],
        "animate": ["animate", str(tmp_path), "--out", inside + ".gif"],
    }[command]
    if command == "animate":
        assert main(["run", "--duration", "0.05", "--no-plot", "--out", str(tmp_path / "r")]) == 0
        argv[1] = str(tmp_path / "r")
    capsys.readouterr()
    assert main([*argv, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--out" in err and "quadafc study" in err, err
    assert sorted(p.name for p in results.iterdir()) == ["manifest.json", "report.md"]
    assert verify(results) == []


@pytest.mark.parametrize("kind", ["tune", "sweep", "analyze-loops", "legacy-tune"])
def test_a_results_folder_of_any_kind_nested_in_a_study_is_kept(tmp_path, capsys, kind):
    """`make demo` after any command whose results sit inside results/ (as the docs said
    before): refused at once, one line naming the nested folder and --force."""
    results = tmp_path / "results"
    results.mkdir()
    write_manifest(results, "study", ["study"])
    nested = results / "deep" / "nested"
    nested.mkdir(parents=True)
    (nested / "population.npz").write_bytes(b"saved search")
    if kind == "sweep":
        (nested / "manifest.json").write_text('{"format": 2, "spec_sha256": "00"}\n')
    elif kind != "legacy-tune":
        write_manifest(nested, kind, [kind])
    assert main(["study", "--out", str(results), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(nested) in err and "--force" in err, err
    expected = "tune" if kind == "legacy-tune" else kind
    assert f"'quadafc {expected}'" in err, err
    assert (nested / "population.npz").read_bytes() == b"saved search"


def test_a_sweep_never_shares_a_folder(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SWEEP)
    run_dir = tmp_path / "r"
    assert main(["run", "--duration", "0.01", "--no-plot", "--out", str(run_dir), "-q"]) == 0
    before = sorted(p.name for p in run_dir.iterdir())
    for flag in ("--out", "--resume"):
        assert main(["sweep", str(spec), flag, str(run_dir), "-q"]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and flag in err, err
        assert sorted(p.name for p in run_dir.iterdir()) == before  # no .lock left in it
    assert verify(run_dir) == []
