"""3-D animations of recorded runs: the vehicle at its attitude, its trail and the reference.

The vehicle is drawn in the paper's plus configuration (the mixer of eq. 21): rotors 1 and
2 on the body x axis (1 at +x, in red: the front), 3 and 4 on the body y axis (3 at +y),
each a disc of radius ``arm_length / 3`` in the rotor plane, and the thrust vector along
the body z axis, ``arm_length`` long at hover (U1 = m g) and in proportion to U1. The
attitude is ZYX Euler (psi, theta, phi) as in eqs. (10)-(12). Grey dashed: the whole
reference path; a cross: the set-point of the moment; blue: the trail flown so far.

Frames are taken at a fixed rate of simulated time (``fps`` frames per second of video,
``speed`` simulated seconds per video second), or every ``every``-th recorded sample. The
file is written atomically: MP4 through ffmpeg (``matplotlib.animation.FFMpegWriter``, H.264)
or GIF through Pillow, rendered into a temporary file beside the target and renamed onto it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadafc.errors import ConfigError
from quadafc.io import atomic_write, checkpoint, read_text
from quadafc.results_folder import clean_leftovers
from quadafc.vocabulary import DOF

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Track",
    "animate",
    "ffmpeg_available",
    "frame_indices",
    "read_run",
    "read_study",
    "render_frame",
]

#: Columns an animation needs; the reference and U1 are drawn when present.
REQUIRED = ("t", *DOF)
#: Columns drawn when present: checked finite with the required ones.
_OPTIONAL = ("x_ref", "y_ref", "z_ref", "U1")
#: Most frames a movie may have: a GIF holds every frame in memory (about 0.2 MB each).
MAX_FRAMES = 20_000
#: Formats written: suffix -> writer.
FORMATS = ("mp4", "gif")
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


@dataclass
class Track:
    """One run to draw: its name, its recorded columns and the vehicle's size."""

    name: str
    frame: pd.DataFrame
    arm_length: float
    hover_thrust: float  # m g, N


def ffmpeg_available() -> bool:
    """Whether matplotlib finds an ffmpeg to write MP4 with."""
    from matplotlib import animation

    return bool(animation.FFMpegWriter.isAvailable())


def _read_csv(path: Path, field: str) -> pd.DataFrame:
    import pandas as pd

    if not path.is_file():  # a FIFO or a device would block the reader or never end
        raise ConfigError(field, str(path), "a timeseries CSV: a regular file")
    try:
        if path.suffix == ".parquet":  # quadafc run --format parquet
            df = pd.read_parquet(path)
        else:
            df = pd.read_csv(path, engine="pyarrow")
    except OSError as e:
        raise ConfigError(field, str(path), f"a readable timeseries CSV ({e.strerror})") from None
    except Exception:  # an unparseable file: name it, never quote it
        raise ConfigError(field, str(path), "a timeseries CSV written by quadafc") from None
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise ConfigError(field, str(path), "a timeseries CSV with the columns "
                          f"{', '.join(REQUIRED)} (missing: {', '.join(missing)})")  # fmt: skip
    if len(df) == 0:
        raise ConfigError(field, str(path), "a timeseries CSV with at least one sample")
    drawn = [c for c in (*REQUIRED, *_OPTIONAL) if c in df.columns]
    try:
        values = df[drawn].to_numpy(dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, str(path), f"a timeseries CSV of numbers in {', '.join(drawn)}"
                          ) from None  # fmt: skip
    bad = ~np.isfinite(values)
    if bad.any():  # quadafc writes only finite rows, even of a diverged run
        row, col = map(int, np.argwhere(bad)[0])
        raise ConfigError(field, str(path), f"a timeseries CSV of finite values (row {row + 1} "
                          f"of column {drawn[col]} is not finite)")  # fmt: skip
    if (np.diff(values[:, 0]) <= 0).any():
        raise ConfigError(field, str(path), "a timeseries CSV with t increasing")
    return df


def _vehicle(metrics_path: Path, field: str) -> tuple[float, float]:
    """Arm length [m] and hover thrust m g [N] from a run's metrics.json (its resolved
    scenario); the defaults (Table 3) only when there is no metrics.json. A metrics.json
    that does not hold them is refused, not replaced by the paper's vehicle."""
    import json

    from quadafc.model.params import VehicleParams

    v = VehicleParams()
    if not metrics_path.exists():
        return v.arm_length, v.mass * v.gravity
    text = read_text(metrics_path, field, "metrics.json written by quadafc run")
    try:
        veh = json.loads(text)["scenario"]["vehicle"]
        arm, mass, g = float(veh["arm_length"]), float(veh["mass"]), float(veh["gravity"])
    except (ValueError, KeyError, TypeError, IndexError):
        why = "a metrics.json written by quadafc run (scenario.vehicle: arm_length, mass, gravity)"
        raise ConfigError(field, str(metrics_path), why) from None
    if not all(math.isfinite(x) and x > 0 for x in (arm, mass, g)):
        raise ConfigError(field, str(metrics_path), "a metrics.json whose vehicle has a finite "
                          "arm_length, mass and gravity > 0")  # fmt: skip
    return arm, mass * g


def read_run(folder: str | Path, field: str = "DIR") -> Track:
    """A ``quadafc run`` folder's timeseries.csv (or timeseries.parquet) and vehicle
    (metrics.json)."""
    folder = Path(folder)
    csv = folder / "timeseries.csv"
    if not csv.is_file() and (folder / "timeseries.parquet").is_file():
        csv = folder / "timeseries.parquet"
    if not csv.is_file():
        raise ConfigError(field, str(folder), f"a run folder with timeseries.csv ({csv} is "
                          "missing), or a study folder with timeseries/*.csv")  # fmt: skip
    arm, hover = _vehicle(folder / "metrics.json", field)
    return Track(folder.name, _read_csv(csv, field), arm, hover)


def _key(name: str) -> str:
    return name.replace("-", "_").lower()


def study_cases(folder: str | Path) -> list[str]:
    """The case names of a study folder (its timeseries/*.csv), sorted."""
    return sorted(p.stem for p in (Path(folder) / "timeseries").glob("*.csv"))


def read_study(folder: str | Path, cases: Sequence[str], field: str = "--cases") -> list[Track]:
    """The named cases of a ``quadafc study`` folder (timeseries/NAME.csv); a name matches
    with ``-`` and ``_`` alike (``pid-afc-sine`` is ``pid-afc_sine``)."""
    from quadafc.model.params import VehicleParams

    folder = Path(folder)
    names = study_cases(folder)
    by_key: dict[str, list[str]] = {}
    for n in names:
        by_key.setdefault(_key(n), []).append(n)
    v = VehicleParams()  # the paper's study flies the default vehicle
    tracks = []
    for case in cases:
        found = [case] if case in names else by_key.get(_key(case), [])
        if len(found) != 1:
            raise ConfigError(field, case, "cases of this study: " + ", ".join(names))
        frame = _read_csv(folder / "timeseries" / f"{found[0]}.csv", field)
        tracks.append(Track(found[0], frame, v.arm_length, v.mass * v.gravity))
    return tracks


def frame_indices(
    t: np.ndarray, fps: float, speed: float = 1.0, every: int | None = None
) -> np.ndarray:
    """Sample indices of the frames: every ``every``-th sample, or the sample at or just
    before each frame time 0, speed/fps, 2 speed/fps, ... up to the last sample."""
    if every is not None:
        n = -(-t.size // every)
        if n > MAX_FRAMES:
            raise ConfigError("--every", every, f"at most {MAX_FRAMES:,} frames (every {every} "
                              f"of {t.size:,} samples makes {n:,}): a larger K")  # fmt: skip
        return np.arange(0, t.size, every)
    step = speed / fps
    n = math.floor((t[-1] - t[0]) / step * (1 + 1e-12) + 1e-9) + 1
    if n > MAX_FRAMES:  # checked before the frame times are allocated
        flag, value = ("--speed", speed) if speed < 1 else ("--fps", fps)
        raise ConfigError(flag, value, f"at most {MAX_FRAMES:,} frames ({t[-1] - t[0]:g} s "
                          f"at --fps {fps:g} and --speed {speed:g} make {n:,}): a lower --fps, "
                          "a higher --speed, or --every K")  # fmt: skip
    times = t[0] + np.arange(n) * step
    idx = np.searchsorted(t, times + 1e-9 * step, side="right") - 1
    return np.clip(idx, 0, t.size - 1)


def _rotation(phi, theta, psi) -> np.ndarray:
    """Body-to-world rotation matrices (n, 3, 3), ZYX Euler angles."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    r = np.empty((np.size(phi), 3, 3))
    r[:, 0, 0] = ct * cp
    r[:, 0, 1] = sf * st * cp - cf * sp
    r[:, 0, 2] = cf * st * cp + sf * sp
    r[:, 1, 0] = ct * sp
    r[:, 1, 1] = sf * st * sp + cf * cp
    r[:, 1, 2] = cf * st * sp - sf * cp
    r[:, 2, 0] = -st
    r[:, 2, 1] = sf * ct
    r[:, 2, 2] = cf * ct
    return r


_DISC = 16  # points on a rotor disc


def _geometry(track: Track, idx: np.ndarray) -> dict[str, np.ndarray]:
    """World coordinates, per frame, of the arms (n, 2 arms, 2 ends, 3), the rotor centres
    (n, 4, 3), the rotor discs (n, 4, _DISC + 1, 3) and the thrust tip (n, 3)."""
    df = track.frame
    p = df[["x", "y", "z"]].to_numpy(float)[idx]
    r = _rotation(*(df[c].to_numpy(float)[idx] for c in ("phi", "theta", "psi")))
    arm = track.arm_length
    body_rotors = np.array([[arm, 0, 0], [-arm, 0, 0], [0, arm, 0], [0, -arm, 0]])
    rotors = p[:, None, :] + np.einsum("nij,kj->nki", r, body_rotors)
    a = np.linspace(0, 2 * np.pi, _DISC + 1)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1) * (arm / 3)
    discs = rotors[:, :, None, :] + np.einsum("nij,mj->nmi", r, ring)[:, None]
    u1 = df["U1"].to_numpy(float)[idx] if "U1" in df else np.full(idx.size, track.hover_thrust)
    length = arm * np.clip(u1 / track.hover_thrust, 0.0, 3.0)
    tip = p + r[:, :, 2] * length[:, None]
    arms = np.stack([rotors[:, [0, 1]], rotors[:, [2, 3]]], axis=1)
    return {"p": p, "arms": arms, "rotors": rotors, "discs": discs, "tip": tip}


def _limits(tracks: Sequence[Track]) -> tuple[np.ndarray, np.ndarray]:
    """A cube around every position and reference, padded by the arm length."""
    pts = []
    for tr in tracks:
        for cols in (["x", "y", "z"], ["x_ref", "y_ref", "z_ref"]):
            if set(cols) <= set(tr.frame.columns):
                v = tr.frame[cols].to_numpy(float)
                pts.append(v[np.isfinite(v).all(axis=1)])
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 1.5 * max(t.arm_length for t in tracks)
    centre, half = (lo + hi) / 2, max((hi - lo).max() / 2, 0.0) + pad
    return centre - half, centre + half


class _Scene:
    """The artists of one 3-D axes and how to move them to frame ``k``."""

    def __init__(self, ax, tracks: Sequence[Track], idx: Sequence[np.ndarray], title: str,
                 limits: tuple[np.ndarray, np.ndarray]):  # fmt: skip
        self.ax, self.tracks, self.idx = ax, tracks, idx
        self.geo = [_geometry(tr, i) for tr, i in zip(tracks, idx, strict=True)]
        lo, hi = limits
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(title, fontsize=10)
        ax.view_init(elev=22, azim=-55)
        self.art = []
        for n, tr in enumerate(tracks):
            c = _COLOURS[n % len(_COLOURS)] if len(tracks) > 1 else "tab:blue"
            df = tr.frame
            a: dict = {}
            if {"x_ref", "y_ref", "z_ref"} <= set(df.columns):
                ref = df[["x_ref", "y_ref", "z_ref"]].to_numpy(float)
                if n == 0:
                    ax.plot(*ref.T, ls="--", color="0.55", lw=1, label="reference")
                a["ref"] = ax.plot([], [], [], "x", color="0.3", ms=7)[0]
                a["refxyz"] = ref[self.idx[n]]
            a["trail"] = ax.plot([], [], [], color=c, lw=1.2, alpha=0.8,
                                 label=tr.name if len(tracks) > 1 else "trail")[0]  # fmt: skip
            a["arms"] = [ax.plot([], [], [], color="k", lw=2)[0] for _ in range(2)]
            a["discs"] = [ax.plot([], [], [], color="tab:red" if i == 0 else c, lw=1)[0]
                          for i in range(4)]  # fmt: skip
            a["hubs"] = ax.plot([], [], [], "o", color="k", ms=2.5)[0]
            a["thrust"] = ax.plot([], [], [], color="tab:green", lw=2)[0]
            a["xyz"] = df[["x", "y", "z"]].to_numpy(float)
            self.art.append(a)
        ax.legend(loc="upper left", fontsize=7)

    def update(self, k: int) -> list:
        out = []
        for a, g, idx in zip(self.art, self.geo, self.idx, strict=True):
            i = idx[k]
            trail = a["xyz"][: i + 1]
            a["trail"].set_data_3d(trail[:, 0], trail[:, 1], trail[:, 2])
            for j, line in enumerate(a["arms"]):
                e = g["arms"][k, j]
                line.set_data_3d(e[:, 0], e[:, 1], e[:, 2])
            for j, line in enumerate(a["discs"]):
                d = g["discs"][k, j]
                line.set_data_3d(d[:, 0], d[:, 1], d[:, 2])
            h = g["rotors"][k]
            a["hubs"].set_data_3d(h[:, 0], h[:, 1], h[:, 2])
            p, tip = g["p"][k], g["tip"][k]
            a["thrust"].set_data_3d([p[0], tip[0]], [p[1], tip[1]], [p[2], tip[2]])
            if "ref" in a:
                r = a["refxyz"][k]
                a["ref"].set_data_3d([r[0]], [r[1]], [r[2]])
            out += [a["trail"], *a["arms"], *a["discs"], a["hubs"], a["thrust"]]
            if "ref" in a:
                out.append(a["ref"])
        return out


def _figure(tracks: Sequence[Track], idx: list[np.ndarray], overlay: bool, size: float):
    from quadafc.plots import _pyplot

    plt = _pyplot()
    groups = [list(range(len(tracks)))] if overlay else [[i] for i in range(len(tracks))]
    cols = min(len(groups), 3)
    rows = math.ceil(len(groups) / cols)
    fig = plt.figure(figsize=(size * cols, size * rows * 0.9), dpi=100)
    scenes = []
    limits = _limits(tracks)  # one scale for every subplot, so they compare at a glance
    for n, g in enumerate(groups):
        ax = fig.add_subplot(rows, cols, n + 1, projection="3d")
        title = tracks[g[0]].name if len(g) == 1 else " vs ".join(tracks[i].name for i in g)
        scenes.append(_Scene(ax, [tracks[i] for i in g], [idx[i] for i in g], title, limits))
    clock = fig.text(0.01, 0.01, "", fontsize=9, family="monospace")
    fig.subplots_adjust(left=0.02, right=0.98, top=0.93, bottom=0.04, wspace=0.05)
    return fig, scenes, clock


def _frames(tracks: Sequence[Track], fps: float, speed: float, every: int | None):
    """Per track the sample index of each frame, on the time base of the first track (every
    case of a study shares it), and the frame times."""
    t = tracks[0].frame["t"].to_numpy(float)
    idx0 = frame_indices(t, fps, speed, every)
    times = t[idx0]
    idx = []
    for tr in tracks:
        ti = tr.frame["t"].to_numpy(float)
        j = np.clip(np.searchsorted(ti, times + 1e-12, side="right") - 1, 0, ti.size - 1)
        idx.append(j)
    return idx, times


def render_frame(tracks: Sequence[Track], path: str | Path, time: float,
                 overlay: bool = False, size: float = 5.0) -> Path:  # fmt: skip
    """One frame, at simulated ``time`` [s], as a PNG (to look at a frame without a movie)."""
    from quadafc.plots import _pyplot

    idx = []
    for tr in tracks:
        ti = tr.frame["t"].to_numpy(float)
        idx.append(np.array([max(int(np.searchsorted(ti, time, side="right")) - 1, 0)]))
    fig, scenes, clock = _figure(tracks, idx, overlay, size)
    for s in scenes:
        s.update(0)
    clock.set_text(f"t = {float(tracks[0].frame['t'].iloc[idx[0][0]]):6.2f} s")
    try:
        _write_atomically(Path(path), lambda p: fig.savefig(p, format="png"))
    finally:
        _pyplot().close(fig)
    return Path(path)


def _writer(fmt: str, fps: float):
    """A movie writer whose ``grab_frame`` takes the canvas as drawn (the blitted frame)
    instead of redrawing the whole figure through ``savefig``. GIF frames are kept
    palette-quantised: a third of the memory of RGB (500 frames of 500 x 450 pixels hold
    about 110 MB)."""
    from matplotlib import animation
    from PIL import Image

    if fmt == "mp4":

        class FFMpeg(animation.FFMpegWriter):
            def grab_frame(self, **savefig_kwargs):
                self._proc.stdin.write(self.fig.canvas.buffer_rgba())

        return FFMpeg(fps=fps, codec="h264"), "ffmpeg"

    class Pillow(animation.PillowWriter):
        def grab_frame(self, **savefig_kwargs):
            w, h = self.fig.canvas.get_width_height()
            im = Image.frombuffer("RGBA", (w, h), bytes(self.fig.canvas.buffer_rgba()), "raw",
                                  "RGBA", 0, 1).convert("RGB")  # fmt: skip
            self._frames.append(im.quantize(256, method=Image.Quantize.FASTOCTREE))

    return Pillow(fps=fps), "pillow"


def animate(
    tracks: Sequence[Track],
    out: str | Path,
    *,
    fps: float = 25.0,
    speed: float = 1.0,
    every: int | None = None,
    overlay: bool = False,
    size: float = 5.0,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Path, int, str]:
    """Render ``tracks`` (one subplot each, or all in one with ``overlay``) to ``out``: an
    ``.mp4`` (ffmpeg) or a ``.gif`` (Pillow) by its suffix. Returns the path, the number of
    frames and the writer used ("ffmpeg" or "pillow"). Written atomically: nothing is left at
    ``out`` (or beside it) if rendering fails.

    The scene that does not move (axes, panes, ticks, the reference path) is drawn once; each
    frame restores it and draws only the moving artists (blitting), about 20 times faster
    than redrawing a 3-D axes per frame as ``FuncAnimation.save`` does."""
    from quadafc.plots import _pyplot

    out = Path(out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError("--out", str(out), "a file name ending in .mp4 or .gif")
    if fmt == "mp4" and not ffmpeg_available():
        raise ConfigError("--out", str(out), "a .gif (no ffmpeg found for MP4: apt-get install "
                          "ffmpeg on Debian/Ubuntu)")  # fmt: skip
    idx, times = _frames(tracks, fps, speed, every)
    n = len(times)
    fig, scenes, clock = _figure(tracks, idx, overlay, size)
    writer, name = _writer(fmt, fps)

    def frame(k: int) -> None:
        moving = [(s.ax, s.update(k)) for s in scenes]
        clock.set_text(f"t = {times[k]:6.2f} s")
        fig.canvas.restore_region(background)
        for ax, artists in moving:
            for a in artists:
                ax.draw_artist(a)
        fig.draw_artist(clock)

    def write(p: Path) -> None:
        nonlocal background
        with writer.saving(fig, str(p), dpi=fig.dpi):  # may round the size to even pixels
            moving = [a for s in scenes for a in s.update(0)] + [clock]
            for a in moving:
                a.set_visible(False)
            fig.canvas.draw()
            background = fig.canvas.copy_from_bbox(fig.bbox)
            for a in moving:
                a.set_visible(True)
            for k in range(n):
                frame(k)
                writer.grab_frame()
                if progress is not None:
                    progress(k + 1, n)

    background = None
    try:
        _write_atomically(out, write)
    finally:
        _pyplot().close(fig)
    return out, n, name


def _write_atomically(out: Path, write: Callable[[Path], None]) -> None:
    """:func:`quadafc.io.atomic_write`, after removing what a killed render left beside
    ``out`` (its process gone: :func:`quadafc.results_folder.clean_leftovers`)."""
    clean_leftovers(out.parent)

    def rendered(p: Path) -> None:
        write(p)
        checkpoint(f"rendered {out.name}")  # the whole file written, not yet renamed

    atomic_write(out, rendered)
