"""Body jerk, eq. (22): the time derivative of the model acceleration.

The paper does not say how it differentiated. Methods here:

- ``"backward"``: (a_k - a_{k-1}) / h, first sample 0 -- Simulink's Derivative block on a
  fixed-step signal (default: the authors worked in Simulink).
- ``"central"``: second-order central differences (``numpy.gradient``), one-sided at ends.
- ``"savgol"``: Savitzky-Golay derivative (``scipy.signal.savgol_filter``, cubic, window
  ``savgol_window`` samples) -- a smoothing differentiator.

An optional first-order low-pass at ``filter_hz`` applies after differentiation:
zero-phase (``filter_type="zero_phase"``, the default: ``scipy.signal.filtfilt``, offline) or
causal (``"causal"``: the same Butterworth section by ``scipy.signal.lfilter``, from rest, as
a discrete Transfer Fcn block in a Simulink model would filter it). With ``sample_time`` the
acceleration is first taken every ``sample_time`` seconds only (an integer multiple of the
sample spacing) and differentiated at that spacing, as if logged by a Simulink To Workspace
block with that sample time -- a hypothesis about how the paper's figures were made, not
something it states. ``decimation="pick"`` (default) keeps every m-th sample,
``"mean"`` the mean of each block of m samples ending at it (a logger that averages over its
interval; the first block is the first sample alone). The jerk is held between the logged
samples so it keeps the input's shape; its RMS is taken over the logged samples
(:func:`logged`). docs/paper-notes.md shows how each choice moves RMS jerk.
"""

from __future__ import annotations

import numpy as np

from quadafc.errors import ConfigError, require_choice

__all__ = ["DECIMATIONS", "FILTER_TYPES", "JERK_METHODS", "jerk", "logged", "rms"]

JERK_METHODS = ("backward", "central", "savgol")
FILTER_TYPES = ("zero_phase", "causal")
DECIMATIONS = ("pick", "mean")


def jerk(
    accel: np.ndarray,
    h: float,
    method: str = "backward",
    filter_hz: float | None = None,
    savgol_window: int = 21,
    sample_time: float | None = None,
    filter_type: str | None = None,
    decimation: str | None = None,
) -> np.ndarray:
    """Jerk from sampled acceleration along axis 0.

    Parameters
    ----------
    accel : array (n, ...)
        Acceleration samples [m/s^2 or rad/s^2], uniformly spaced by ``h``.
    h : float
        Sample spacing, s.
    method : {"backward", "central", "savgol"}
    filter_hz : float or None
        Cut-off of an optional zero-phase first-order low-pass, Hz.
    savgol_window : int
        Odd window length, samples, for ``"savgol"``.
    sample_time : float or None
        Differentiate the acceleration taken every ``sample_time`` seconds (a multiple of
        ``h``) instead of every sample; None (default) uses every sample.
    filter_type : {"zero_phase", "causal"} or None
        How the low-pass runs (module docstring); None is ``"zero_phase"``.
    decimation : {"pick", "mean"} or None
        How the logged samples are taken with ``sample_time`` (module docstring); None is
        ``"pick"``.

    Returns
    -------
    array, same shape as ``accel`` [m/s^3 or rad/s^3]. With ``sample_time``, logged sample
    i (row ``i * m``, m = sample_time / h) holds until the next one.
    """
    require_choice("metrics.jerk_method", method, JERK_METHODS)
    ftype = require_choice("metrics.jerk_filter_type", filter_type or "zero_phase", FILTER_TYPES)
    dec = require_choice("metrics.jerk_decimation", decimation or "pick", DECIMATIONS)
    m = _stride(h, sample_time)
    a = np.asarray(accel, dtype=np.float64)
    if m > 1:
        n = a.shape[0]
        j = jerk(_decimate(a, m, dec), h * m, method, filter_hz, savgol_window,
                 filter_type=ftype)  # fmt: skip
        return np.repeat(j, m, axis=0)[:n]
    n = a.shape[0]
    if n < 2:
        return np.zeros_like(a)
    if method == "backward":
        j = np.zeros_like(a)
        j[1:] = np.diff(a, axis=0) / h
    elif method == "central":
        j = np.gradient(a, h, axis=0, edge_order=2) if n >= 3 else np.gradient(a, h, axis=0)
    else:
        if savgol_window % 2 != 1 or savgol_window < 5:
            raise ConfigError("metrics.savgol_window", savgol_window, "an odd integer >= 5")
        from scipy import signal  # only where used: importing scipy.signal takes ~0.5 s

        w = min(savgol_window, n if n % 2 == 1 else n - 1)
        j = signal.savgol_filter(a, w, polyorder=min(3, w - 1), deriv=1, delta=h, axis=0)
    if filter_hz is not None:
        nyq = 0.5 / h
        if not 0 < filter_hz < nyq:
            raise ConfigError("metrics.jerk_filter_hz", filter_hz, f"a number in (0, {nyq:g}) Hz")
        from scipy import signal

        b, aa = signal.butter(1, filter_hz / nyq)
        if ftype == "causal":
            j = signal.lfilter(b, aa, j, axis=0)
        elif n > 3 * max(len(b), len(aa)):
            j = signal.filtfilt(b, aa, j, axis=0)
    return j


def _decimate(a: np.ndarray, m: int, how: str) -> np.ndarray:
    """Samples 0, m, 2m, ... of ``a`` (``"pick"``), or for ``"mean"`` the mean of the block
    of m samples ending at each (rows k m - m + 1 .. k m; the first is row 0 alone)."""
    if how == "pick":
        return a[::m]
    c = np.cumsum(a, axis=0)
    idx = np.arange(0, a.shape[0], m)
    out = np.empty((idx.size, *a.shape[1:]))
    out[0] = a[0]
    out[1:] = (c[idx[1:]] - c[idx[1:] - m]) / m
    return out


def _stride(h: float, sample_time: float | None) -> int:
    """Samples per logged sample: ``sample_time / h`` as an integer (1 for None)."""
    if sample_time is None:
        return 1
    m = round(sample_time / h) if h > 0 else 0
    if m < 1 or abs(m * h - sample_time) > 1e-9 * sample_time:
        raise ConfigError(
            "metrics.jerk_sample_time", sample_time, f"a multiple of the sample time {h:g} s"
        )
    return m


def logged(x: np.ndarray, h: float, sample_time: float | None) -> np.ndarray:
    """The rows of ``x`` (samples spaced ``h`` [s] along axis 0) that a log every
    ``sample_time`` seconds keeps: rows 0, m, 2m, ... (all rows for None). RMS jerk with a
    ``sample_time`` is ``rms(logged(jerk(...), h, sample_time))``."""
    return np.asarray(x)[:: _stride(h, sample_time)]


def rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Root mean square, eq. (36): sqrt(mean(x^2))."""
    x = np.asarray(x, dtype=np.float64)
    return np.sqrt(np.mean(x * x, axis=axis))
