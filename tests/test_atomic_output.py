"""Results folders are replaced as a whole: a `quadafc run` or `study` SIGKILLed at any point
of its writing leaves the old complete folder (or none) or the new complete one, never a mix;
the next run removes what the killed one left; a folder quadafc did not write for that
command is refused without --force.

The writer is stopped deterministically, without sleeps: with QUADAFC_TEST_HOOK_FD set, the
subprocess reports each checkpoint (``quadafc.io.checkpoint``) on a socket and waits for a
byte back; the test kills it while it waits.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from quadafc.cli import main
from quadafc.results_folder import (
    MANIFEST,
    _host,
    clean_leftovers,
    read_manifest,
    verify,
    write_manifest,
)

#: A short run that still writes every file, the figure included.
OLD = ["run", "--duration", "0.05"]
NEW = ["run", "--duration", "0.06", "--disturbance", "sine"]
#: The checkpoints of `quadafc run`, in order: every file, then the manifest, then the swap.
RUN_POINTS = ["begin", "wrote timeseries.csv", "wrote metrics.json", "wrote response.png",
              "manifest", "swap", "swapped"]  # fmt: skip


class Writer:
    """A ``quadafc`` subprocess that stops at each checkpoint until told to go on."""

    def __init__(self, argv: list[str], log: Path, code: str | None = None) -> None:
        self.sock, child = socket.socketpair()
        env = {**os.environ, "QUADAFC_TEST_HOOK_FD": str(child.fileno())}
        head = ["-c", code] if code else ["-m", "quadafc.cli"]
        with log.open("w") as err:
            self.proc = subprocess.Popen([sys.executable, *head, *argv], env=env,
                                         pass_fds=[child.fileno()], stdout=subprocess.DEVNULL,
                                         stderr=err)  # fmt: skip
        child.close()
        self.lines = self.sock.makefile("rb")
        self.log = log
        self.stopped = False  # at a checkpoint, waiting for the byte that lets it go on

    def next(self) -> str | None:
        """Let the process go on to its next checkpoint and return that checkpoint's name,
        or None once the process has ended."""
        if self.stopped:
            self.sock.sendall(b"g")
        point = self.lines.readline().decode().strip() or None
        self.stopped = point is not None
        return point

    def run_to(self, point: str) -> None:
        seen = []
        while (p := self.next()) != point:
            assert p is not None, f"ended before {point!r} after {seen}: {self.log.read_text()}"
            seen.append(p)

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        assert self.proc.wait() == -signal.SIGKILL
        self.sock.close()

    def finish(self) -> tuple[int, list[str]]:
        points = []
        while (p := self.next()) is not None:
            points.append(p)
        self.sock.close()
        return self.proc.wait(), points


def _files(folder: Path) -> dict[str, bytes]:
    """Every file's bytes but the manifest's (which records the time it was written)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != MANIFEST}  # fmt: skip


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def test_a_killed_run_leaves_the_old_complete_folder_or_the_new(tmp_path, capsys):
    out, log = tmp_path / "r", tmp_path / "stderr.txt"
    assert main([*OLD, "--out", str(out)]) == 0
    old = _files(out)
    assert verify(out) == [] and set(old) == {"timeseries.csv", "metrics.json", "response.png"}
    before = []  # what the previous killed run left
    for point in ["wrote timeseries.csv", "swap", "swapped"]:
        w = Writer([*NEW, "--out", str(out)], log)
        w.run_to("begin")
        mine = _leftovers(tmp_path)
        assert len(mine) == 1 and mine[0].startswith(".r.tmp-")  # the last one's is gone
        assert before == [] or before[0] not in mine
        w.run_to(point)
        w.kill()
        before = _leftovers(tmp_path)
        assert len(before) == 1, before  # the temporary folder, or the old one under its name
        assert verify(out) == [], point
        if point != "swapped":  # not yet in place: the old folder, byte for byte
            assert _files(out) == old, point
    new = _files(out)  # killed after the swap: the new folder complete, the old one beside it
    assert new != old and set(new) == set(old)
    assert json.loads(new["metrics.json"])["scenario"]["duration"] == 0.06
    code, points = Writer([*NEW, "--out", str(out)], log).finish()
    assert code == 0 and points == RUN_POINTS
    assert _leftovers(tmp_path) == []  # the leftover is cleaned
    assert verify(out) == [] and _files(out) == new
    m = read_manifest(out)
    assert m["command"] == "run" and m["argv"] == ["quadafc", *NEW, "--out", str(out)]


def test_a_run_killed_between_the_two_renames_of_the_fallback_keeps_the_old(tmp_path, capsys):
    """Where renameat2 cannot exchange, DIR is missing for an instant; a kill there leaves
    both complete folders beside it and the next run puts the old one back."""
    out = tmp_path / "r"
    assert main([*OLD, "--out", str(out)]) == 0
    old = _files(out)
    code = ("import sys, quadafc.results_folder as r; r._exchange = lambda a, b: False; "
            "from quadafc.cli import main; sys.exit(main(sys.argv[1:]))")  # fmt: skip
    w = Writer([*NEW, "--out", str(out)], tmp_path / "stderr.txt", code)
    w.run_to("between renames")
    w.kill()
    assert not out.exists()
    left = _leftovers(tmp_path)
    assert [n.split("-")[0] for n in left] == [".r.old", ".r.tmp"]
    assert all(verify(tmp_path / n) == [] for n in left)  # each complete
    assert len(clean_leftovers(tmp_path)) == 2
    assert _leftovers(tmp_path) == [] and verify(out) == [] and _files(out) == old


def test_a_killed_study_leaves_the_old_report_with_its_own_time_series(tmp_path, capsys):
    """The study writes ~30 files; killed after its new report.md, the old folder (with its
    extra file, which only --force lets it replace) is untouched, and the next run into the
    parent removes the leftover."""
    out, log = tmp_path / "s", tmp_path / "stderr.txt"
    (out / "timeseries").mkdir(parents=True)
    (out / "timeseries" / "pid_sine.csv").write_text("t,z\n0,0\n")
    (out / "report.md").write_text("# the old study\n")
    write_manifest(out, "study", ["study", "--out", str(out)])
    (out / "notes.txt").write_text("a file the old study did not write\n")
    old = _files(out)
    w = Writer(["study", "--out", str(out), "--force"], log)
    w.run_to("wrote report.md")
    (tmp,) = _leftovers(tmp_path)
    assert (tmp_path / tmp / "timeseries" / "pid_sine.csv").stat().st_size > 1000
    w.kill()
    assert _files(out) == old and verify(out) == ["notes.txt: not in the manifest"]
    assert _leftovers(tmp_path) == [tmp]
    assert main([*OLD, "--no-plot", "--out", str(tmp_path / "r")]) == 0
    assert _leftovers(tmp_path) == [] and _files(out) == old


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


def test_a_folder_quadafc_did_not_write_is_refused_without_force(tmp_path, capsys):
    home = tmp_path / "home"
    (home / "thesis").mkdir(parents=True)
    (home / "thesis" / "chapter1.tex").write_text("precious\n")
    argv = [*OLD, "--no-plot", "--out", str(home)]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert "--out" in line and "--force" in line and MANIFEST in line
    assert (home / "thesis" / "chapter1.tex").read_text() == "precious\n"
    assert _leftovers(tmp_path) == []
    assert main([*argv, "--force"]) == 0
    assert not (home / "thesis").exists() and verify(home) == []


def test_a_folder_of_the_same_command_is_replaced_whole(tmp_path, capsys):
    out = tmp_path / "r"
    assert main([*OLD, "--out", str(out)]) == 0
    assert main([*OLD, "--no-plot", "--out", str(out)]) == 0  # no figure this time
    assert sorted(_files(out)) == ["metrics.json", "timeseries.csv"] and verify(out) == []
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("extra", ["notes.txt", "sub/more.txt", "deep/er/x.csv"])
def test_a_file_the_manifest_does_not_list_is_refused_without_force(tmp_path, capsys, extra):
    """The user's own file inside a results folder, at any depth, is not deleted silently."""
    out = tmp_path / "r"
    assert main([*OLD, "--no-plot", "--out", str(out)]) == 0
    (out / extra).parent.mkdir(parents=True, exist_ok=True)
    (out / extra).write_text("mine\n")
    capsys.readouterr()
    assert main([*OLD, "--no-plot", "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert "--out" in line and extra in line and "--force" in line
    assert (out / extra).read_text() == "mine\n" and _leftovers(tmp_path) == []
    assert main([*OLD, "--no-plot", "--out", str(out), "--force"]) == 0
    assert not (out / extra).exists() and verify(out) == []


@pytest.mark.parametrize("case", ["other-command", "holds-results", "sweep", "old-quadafc"])
def test_other_results_are_refused_without_force(tmp_path, capsys, case):
    out = tmp_path / "o"
    out.mkdir()
    (out / "report.md").write_text("old\n")
    if case == "other-command":  # `quadafc run` into a study folder
        write_manifest(out, "study", ["study"])
    elif case == "holds-results":  # `quadafc run` into a run folder that holds another run
        write_manifest(out, "run", ["run"])
        (out / "nested").mkdir()
        write_manifest(out / "nested", "run", ["run"])
    elif case == "sweep":  # a sweep folder has a manifest.json of its own kind
        (out / MANIFEST).write_text('{"format": 2, "name": "robustness"}\n')
    before = _files(out)
    assert main([*OLD, "--no-plot", "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert "--out" in line and "--force" in line
    assert _files(out) == before
    assert main([*OLD, "--no-plot", "--out", str(out), "--force"]) == 0
    assert sorted(_files(out)) == ["metrics.json", "timeseries.csv"]


def test_a_study_into_the_shared_results_folder_is_refused_before_running(tmp_path, capsys):
    """`quadafc study --out results` after `quadafc run --out results/run`: the study would
    delete the run, so it refuses (at once, before the study's 20 s)."""
    out = tmp_path / "results"
    out.mkdir()
    write_manifest(out, "study", ["study"])
    (out / "run").mkdir()
    write_manifest(out / "run", "run", ["run"])
    assert main(["study", "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert "--out" in line and "run" in line and "--force" in line
    assert read_manifest(out / "run")["command"] == "run"


def test_an_empty_folder_is_used_and_the_current_folder_refused(tmp_path, capsys, monkeypatch):
    out = tmp_path / "empty"
    out.mkdir()
    assert main([*OLD, "--no-plot", "--out", str(out)]) == 0 and verify(out) == []
    capsys.readouterr()
    monkeypatch.chdir(out)
    for target in (".", ".."):
        assert main([*OLD, "--no-plot", "--out", target, "--force"]) == 2
        assert "--out" in _one_line(capsys)
    assert verify(out) == []


def test_only_leftovers_of_dead_processes_on_this_host_are_cleaned(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid, host = int(dead.stdout), _host()
    names = {
        f".r.tmp-{host}-{pid}-0123abcd": False,  # dead: removed
        f".r.tmp-{host}-{os.getpid()}-0123abcd": True,  # alive (this test): kept
        f".r.tmp-otherhost-{pid}-0123abcd": True,  # another host's: kept
        f".r.tmp-{host}-{pid}-notatoken": True,  # not our pattern: kept
        f"r.tmp-{host}-{pid}-0123abcd": True,  # not hidden: not ours
    }
    for n in names:
        (tmp_path / n).mkdir()
        (tmp_path / n / "f").write_text("x")
    (tmp_path / f".q.tmp-{host}-{pid}-0123abcd").write_text("a file, not a folder: kept")
    removed = clean_leftovers(tmp_path)
    assert [p.name for p in removed] == [n for n, keep in names.items() if not keep]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [n for n, keep in names.items() if keep] + [f".q.tmp-{host}-{pid}-0123abcd"]
    )


def test_a_failed_write_leaves_the_old_folder_and_no_temporary(tmp_path, capsys, monkeypatch):
    import quadafc.plots

    def broken(*args, **kwargs):
        raise OSError(28, os.strerror(28))

    out = tmp_path / "r"
    assert main([*OLD, "--out", str(out)]) == 0
    old = _files(out)
    capsys.readouterr()
    monkeypatch.setattr(quadafc.plots, "save_figure", broken)
    assert main([*NEW, "--out", str(out)]) == 2
    assert "--out" in _one_line(capsys)
    assert _files(out) == old and verify(out) == [] and _leftovers(tmp_path) == []


def test_verify_names_a_file_changed_without_changing_its_size(tmp_path):
    """The SHA-256 comparison is what catches it: the size is the same."""
    out = tmp_path / "r"
    (out / "sub").mkdir(parents=True)
    (out / "metrics.json").write_text('{"outcome": "completed"}\n')
    (out / "sub" / "data.bin").write_bytes(bytes(range(256)) * 4)
    write_manifest(out, "run", ["run"])
    assert verify(out) == []
    data = bytearray((out / "sub" / "data.bin").read_bytes())
    data[513] ^= 0x01  # one bit of one byte
    (out / "sub" / "data.bin").write_bytes(bytes(data))
    assert (out / "sub" / "data.bin").stat().st_size == 1024
    assert verify(out) == ["sub/data.bin: not the file the manifest lists"]
    (out / "metrics.json").write_text('{"outcome": "diverged!"}\n')  # same length again
    assert verify(out) == [
        "metrics.json: not the file the manifest lists",
        "sub/data.bin: not the file the manifest lists",
    ]


def test_partial_files_of_dead_processes_and_unheld_locks_are_cleaned(tmp_path):
    from quadafc.results_folder import locked

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid, host = int(dead.stdout), _host()
    names = {
        f".a.gif.part-{host}-{pid}-0123abcd.gif": False,  # a killed render's: removed
        f".summary.csv.part-{host}-{pid}-89abcdef.csv": False,  # a killed sweep-report's
        f".a.gif.part-{host}-{os.getpid()}-0123abcd.gif": True,  # this live process's
        f".a.gif.part-otherhost-{pid}-0123abcd.gif": True,  # another host's
        ".a.gif.part-nothing-like-ours": True,
        ".stale.quadafc-lock": False,  # its holder died: no flock on it
    }
    for n in names:
        (tmp_path / n).write_text("x")
    with locked(tmp_path / "busy"):  # held: kept
        removed = sorted(p.name for p in clean_leftovers(tmp_path))
        assert (tmp_path / ".busy.quadafc-lock").exists()
    assert removed == sorted(n for n, keep in names.items() if not keep)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        n for n, keep in names.items() if keep
    )  # and the held lock, removed on release
