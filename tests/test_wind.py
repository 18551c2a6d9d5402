"""The wind model (quadafc.signals.wind): Dryden spectra and variances of the generated
turbulence against MIL-F-8785C's formulas, the MIL-HDBK-1797 presets, the 1-cosine gust
shape, determinism of the counter-based noise and the refusal of bad settings."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import signal

from quadafc._random import key_halves
from quadafc.errors import ConfigError
from quadafc.signals.wind import (
    F_AD,
    F_C,
    F_LQ,
    N_FILTER,
    N_WS,
    WP_FILTER,
    WS_WIND,
    WS_X,
    Gust,
    WindConfig,
    init_state,
    pack,
    wind_series,
    wind_steps,
    wind_update,
)

# Short time constants T = L / V (0.25, 0.2, 0.15 s) so that a 2621 s series holds
# ~10^4 correlation times: tight statistics in well under a second of generation.
CUSTOM = WindConfig(
    turbulence="custom", sigma=(1.0, 2.0, 0.5), length=(2.5, 2.0, 1.5), airspeed=10.0
)
DT = 0.01
N = 2**18


@pytest.fixture(scope="module")
def series() -> np.ndarray:
    return wind_series(CUSTOM, DT, N, seed=3)


def dryden_psd_hz(component: int, f: np.ndarray, sigma: float, L: float, V: float):
    """MIL-F-8785C one-sided PSD per rad/s, Phi(omega), as a one-sided density per Hz."""
    w = 2 * np.pi * f
    x = L * w / V
    if component == 0:
        phi = sigma**2 * 2 * L / (np.pi * V) / (1 + x**2)
    else:
        phi = sigma**2 * L / (np.pi * V) * (1 + 3 * x**2) / (1 + x**2) ** 2
    return 2 * np.pi * phi


def folded_psd_hz(component: int, f: np.ndarray, fs: float) -> np.ndarray:
    """The PSD of the series sampled at fs from the continuous process (exactly, as the
    discretisation claims): the analytic one folded about Nyquist, sum over m of P(f + m fs)."""
    sigma, length = CUSTOM.turbulence_parameters()
    m = np.arange(-200, 201)[:, None]  # the tail beyond is < 1e-4 of the sum
    p = dryden_psd_hz(
        component, np.abs(f[None, :] + m * fs), sigma[component], length[component], CUSTOM.airspeed
    )
    return p.sum(axis=0)


def test_welch_psd_matches_dryden(series: np.ndarray) -> None:
    """Welch estimate (Hann, 4096-sample segments, 50 % overlap) averaged in 5 log bands
    over 0.1-10 Hz: two decades around the corners 1 / (2 pi T) = 0.64, 0.80, 1.06 Hz, far
    below Nyquist (50 Hz), where folding raises the analytic PSD by under 2 % (checked).
    A band mean of bandwidth B has relative standard error 1 / sqrt(T_total B) (measured
    over 40 seeds: z-scores of mean 0 and spread 0.8-1.3); tolerance 4 of those: 20 % in
    the lowest band, 3.2 % in the highest. Measured for this seed: worst band 2.0 sigma
    (8 %, w, lowest band)."""
    fs = 1 / DT
    f, p = signal.welch(series, fs=fs, nperseg=4096, axis=0)
    edges = np.geomspace(0.1, 10.0, 6)
    sigma, length = CUSTOM.turbulence_parameters()
    for c in range(3):
        analytic = dryden_psd_hz(c, f, sigma[c], length[c], CUSTOM.airspeed)
        sampled = folded_psd_hz(c, f, fs)
        for lo, hi in itertools.pairwise(edges):
            band = (f >= lo) & (f < hi)
            assert band.sum() >= 5
            assert abs(sampled[band].mean() / analytic[band].mean() - 1) < 0.02
            ratio = p[band, c].mean() / sampled[band].mean()
            tol = 4 / math.sqrt(N * DT * (hi - lo))
            assert abs(ratio - 1) < tol, (c, lo, hi, ratio, tol)


def test_variance_is_sigma_squared(series: np.ndarray) -> None:
    """Sample variance of a Gaussian process over T_total: relative standard error
    sqrt(2 / T_total * int rho(tau)^2 dtau) (two-sided integral), with the Dryden
    correlations rho_u = exp(-|tau| / T) and rho_v = (1 - |tau| / 2T) exp(-|tau| / T):
    int rho^2 = T for u and 5 T / 8 for v, w. Here 1.4 %, 1.0 %, 0.8 %; tolerance 4 of
    those. The mean is zero within 4 of its standard error sigma sqrt(2 int rho / T_total)
    (int rho = 2T for u and T for v, w)."""
    sigma, length = CUSTOM.turbulence_parameters()
    total = N * DT
    for c in range(3):
        T = length[c] / CUSTOM.airspeed
        int_rho2 = T if c == 0 else 5 * T / 8
        int_rho = 2 * T if c == 0 else T
        se_var = math.sqrt(2 * int_rho2 / total)
        se_mean = math.sqrt(int_rho / total)
        assert abs(series[:, c].var() / sigma[c] ** 2 - 1) < 4 * se_var
        assert abs(series[:, c].mean() / sigma[c]) < 4 * se_mean
    corr = np.corrcoef(series.T)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 0.05)  # independent: SE ~ 1 %


def test_stationary_from_t0() -> None:
    """The wind at t = 0 over 2000 seeds: variance sigma^2 within 4 standard errors
    (sqrt(2 / 2000) = 3.2 %): no spin-up from a zero state."""
    x0 = np.array([wind_series(CUSTOM, DT, 1, seed=s)[0] for s in range(2000)])
    sigma = np.array(CUSTOM.turbulence_parameters()[0])
    assert np.all(np.abs(x0.var(0) / sigma**2 - 1) < 4 * math.sqrt(2 / 2000))


def test_discretisation_is_exact() -> None:
    """Ad and Qd equal the closed forms of the exact sampling: u (Ornstein-Uhlenbeck,
    normalised) Ad = exp(-h), Qd = 1 - exp(-2h); v, w (double pole, A' = [[0,1],[-1,-2]])
    Ad = exp(-h) [[1 + h, h], [-h, 1 - h]], Qd = I - Ad Ad^T (stationary covariance I),
    with h = dt / T."""
    dt = 0.001
    wp = pack(CUSTOM, dt, key_halves(0))
    sigma, length = CUSTOM.turbulence_parameters()
    for c in range(3):
        b = WP_FILTER + c * N_FILTER
        ad = wp[b + F_AD : b + F_AD + 4].reshape(2, 2)
        l00, l10, l11 = wp[b + F_LQ : b + F_LQ + 3]
        lq = np.array([[l00, 0.0], [l10, l11]])
        qd = lq @ lq.T
        h = dt / (length[c] / CUSTOM.airspeed)
        if c == 0:
            np.testing.assert_allclose(ad, [[math.exp(-h), 0], [0, 0]], rtol=1e-14, atol=0)
            np.testing.assert_allclose(qd[0, 0], -math.expm1(-2 * h), rtol=1e-12)
            assert qd[1, 1] == 0 and wp[b + F_C + 1] == 0
            np.testing.assert_allclose(wp[b + F_C], sigma[0], rtol=1e-15)
        else:
            exact = math.exp(-h) * np.array([[1 + h, h], [-h, 1 - h]])
            np.testing.assert_allclose(ad, exact, rtol=1e-13, atol=1e-17)
            q = np.eye(2) - exact @ exact.T
            np.testing.assert_allclose(qd, q, rtol=1e-6, atol=1e-15)
            # output variance C C^T = sigma^2 with the identity stationary covariance
            c_row = wp[b + F_C : b + F_C + 2]
            np.testing.assert_allclose(c_row @ c_row, sigma[c] ** 2, rtol=1e-14)


@pytest.mark.parametrize("severity,w20", [("light", 15), ("moderate", 30), ("severe", 45)])
@pytest.mark.parametrize("altitude", [10.0, 100.0, 300.0])
def test_presets_are_mil_hdbk_1797(severity: str, w20: float, altitude: float) -> None:
    """Low-altitude model in its own units: h in ft, W20 in knots."""
    h = altitude / 0.3048
    base = 0.177 + 0.000823 * h
    l_w_ft, l_u_ft = h, h / base**1.2
    sig_w_kt = 0.1 * w20
    sig_u_kt = sig_w_kt / base**0.4
    kt = 0.514444444444
    sigma, length = WindConfig(turbulence=severity, altitude=altitude).turbulence_parameters()
    np.testing.assert_allclose(sigma, [sig_u_kt * kt, sig_u_kt * kt, sig_w_kt * kt], rtol=1e-9)
    np.testing.assert_allclose(length, [l_u_ft * 0.3048, l_u_ft * 0.3048, l_w_ft * 0.3048])


def test_preset_numbers_at_10_m() -> None:
    """The default altitude, 10 m: printed values (for the docs)."""
    sigma, length = WindConfig(turbulence="moderate").turbulence_parameters()
    np.testing.assert_allclose(sigma, [2.9148, 2.9148, 1.5433], atol=1e-4)
    np.testing.assert_allclose(length, [67.366, 67.366, 10.0], atol=1e-3)


def test_gust_shape() -> None:
    dt = 0.01
    g = Gust(amplitude=3.0, direction=(3.0, 0.0, 4.0), start_time=1.0, duration=2.0)
    assert g.direction == (0.6, 0.0, 0.8)
    w = wind_series(WindConfig(gusts=(g,)), dt, 401)
    k = np.arange(401)
    np.testing.assert_array_equal(w[k < 100], 0.0)
    np.testing.assert_array_equal(w[k > 300], 0.0)
    np.testing.assert_allclose(w[200], [1.8, 0.0, 2.4], rtol=1e-15)  # A at the middle
    np.testing.assert_allclose(w[150], [0.9, 0.0, 1.2], rtol=1e-14)  # A/2 at a quarter
    np.testing.assert_allclose(w[250], [0.9, 0.0, 1.2], rtol=1e-14)
    assert np.all(w[:, 1] == 0)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 3.0 * np.abs(w[:, 0]) / 1.8)
    np.testing.assert_allclose(w, g.at(k * dt), atol=1e-15)  # the Python reference
    # by length: swept at the airspeed; two gusts add
    by_len = Gust(amplitude=1.0, direction=(0, 0, -1), start_time=0.5, length=5.0)
    cfg = WindConfig(steady=(1.0, 0.0, 0.0), airspeed=10.0, gusts=(g, by_len))
    w2 = wind_series(cfg, dt, 401)
    np.testing.assert_allclose(w2[75], [1.0, 0.0, -1.0], rtol=1e-15)  # peak at 0.5 + 0.25 s
    np.testing.assert_allclose(
        w2 - w, np.array([1.0, 0.0, 0.0]) + by_len.at(k * dt, 10.0), atol=1e-15
    )


def test_same_seed_same_series_split_calls_equal_one_go() -> None:
    cfg = WindConfig(
        steady=(1.0, -2.0, 0.5), turbulence="moderate", gusts=(Gust(2.0, (0, 1, 0), 0.3, 0.4),)
    )
    n = 1000
    a = wind_series(cfg, DT, n, seed=7)
    np.testing.assert_array_equal(a, wind_series(cfg, DT, n, seed=7))
    assert not np.array_equal(a, wind_series(cfg, DT, n, seed=8))
    key = key_halves(7, (1,))
    wp, ws = pack(cfg, DT, key), init_state(cfg, DT, key)
    parts = [np.empty((m, 3)) for m in (1, n // 2 - 1, 137, n - n // 2 - 137)]
    k0 = 0
    for p in parts:
        wind_steps(wp, ws, k0, DT, p)
        k0 += p.shape[0]
    np.testing.assert_array_equal(np.concatenate(parts), a)
    np.testing.assert_array_equal(ws[WS_WIND : WS_WIND + 3], a[-1])
    # one step through the per-step kernel continues the same series
    ref = wind_series(cfg, DT, n + 1, seed=7)
    out = np.empty(3)
    wind_update(wp, ws, n, n * DT, out)
    np.testing.assert_array_equal(out, ref[n])
    np.testing.assert_array_equal(ws[WS_WIND : WS_WIND + 3], ref[n])


def test_steady_alone_and_disabled() -> None:
    w = wind_series(WindConfig(steady=(2.0, -1.0, 0.25)), DT, 500, seed=1)
    np.testing.assert_array_equal(w, np.broadcast_to([2.0, -1.0, 0.25], (500, 3)))
    off = WindConfig()
    assert not off.enabled
    assert WindConfig(steady=(0, 0, 1e-3)).enabled
    assert WindConfig(turbulence="light").enabled
    assert not WindConfig(turbulence="custom", sigma=(0, 0, 0), length=(1, 1, 1)).enabled
    assert not WindConfig(gusts=(Gust(0.0, duration=1.0),)).enabled
    wp, ws = pack(off, DT, key_halves(0)), init_state(off, DT, key_halves(0))
    assert wp.dtype == np.float64 and wp.ndim == 1 and np.all(np.isfinite(wp))
    assert ws.shape == (N_WS,) and np.all(ws == 0)
    np.testing.assert_array_equal(wind_series(off, DT, 10), 0.0)
    # a component with sigma 0 stays exactly zero, the others are not
    part = WindConfig(turbulence="custom", sigma=(0.0, 1.0, 0.0), length=(1.0, 1.0, 1.0))
    w = wind_series(part, DT, 100)
    assert np.all(w[:, [0, 2]] == 0) and np.all(w[:, 1] != 0)
    assert np.all(init_state(part, DT, key_halves(0))[WS_X : WS_X + 2] == 0)


def test_round_trip() -> None:
    cfg = WindConfig(
        steady=(1.5, 0.0, -0.2),
        turbulence="custom",
        sigma=(0.3, 0.2, 0.1),
        length=(50.0, 40.0, 10.0),
        airspeed=7.0,
        altitude=20.0,
        gusts=(
            Gust(2.0, (1.0, 1.0, 0.3), 1.0, duration=0.7),
            Gust(-1.0, (0.0, 0.3, 0.1), 2.5, length=12.0),
        ),
    )
    assert WindConfig.from_dict(cfg.to_dict()) == cfg
    assert WindConfig.from_dict(WindConfig().to_dict()) == WindConfig()
    preset = WindConfig(turbulence="severe", altitude=50.0)
    assert WindConfig.from_dict(preset.to_dict()) == preset
    toml = {
        "steady": [1, 0, 0],
        "turbulence": "light",
        "gust": [{"amplitude": 2, "direction": [0, 0, 1], "start_time": 1, "duration": 2}],
    }
    assert WindConfig.from_dict(toml).gusts[0] == Gust(2.0, (0.0, 0.0, 1.0), 1.0, 2.0)


@pytest.mark.parametrize(
    "data,field",
    [
        ({"sigma": [1, 1, 1]}, "wind.sigma"),  # only with custom
        ({"turbulence": "custom", "sigma": [1, -1, 1], "length": [1, 1, 1]}, "wind.sigma"),
        ({"turbulence": "custom", "sigma": [1, 1, 1], "length": [1, 0, 1]}, "wind.length"),
        ({"turbulence": "custom", "sigma": [1, 1, 1]}, "wind.length"),
        ({"turbulence": "custom", "sigma": [1, 1], "length": [1, 1, 1]}, "wind.sigma"),
        ({"steady": [1, 2, 3, 4]}, "wind.steady"),
        ({"steady": [1, "a", 3]}, "wind.steady"),
        ({"steady": [1, float("nan"), 3]}, "wind.steady"),
        ({"turbulence": "gale"}, "wind.turbulence"),
        ({"airspeed": 0}, "wind.airspeed"),
        ({"airspeed": -5}, "wind.airspeed"),
        ({"altitude": 0}, "wind.altitude"),
        ({"altitude": 400}, "wind.altitude"),  # above the low-altitude model
        ({"speed": 3}, "wind.speed"),
        ({"gust": [{"amplitude": 1, "duration": 0}]}, r"wind.gust\[0\].duration"),
        (
            {"gust": [{"amplitude": 1, "duration": 1}, {"amplitude": 1, "duration": -1}]},
            r"wind.gust\[1\].duration",
        ),
        ({"gust": [{"amplitude": 1}]}, r"wind.gust\[0\].duration"),
        ({"gust": [{"amplitude": 1, "duration": 1, "length": 2}]}, r"wind.gust\[0\].duration"),
        ({"gust": [{"amplitude": 1, "length": 0}]}, r"wind.gust\[0\].length"),
        (
            {"gust": [{"amplitude": 1, "duration": 1, "start_time": -1}]},
            r"wind.gust\[0\].start_time",
        ),
        (
            {"gust": [{"amplitude": 1, "duration": 1, "direction": [0, 0, 0]}]},
            r"wind.gust\[0\].direction",
        ),
        (
            {"gust": [{"amplitude": 1, "duration": 1, "direction": [1, 0]}]},
            r"wind.gust\[0\].direction",
        ),
        ({"gust": [{"duration": 1}]}, r"wind.gust\[0\].amplitude"),
        ({"gust": [{"amplitude": 1, "duration": 1, "shape": "ramp"}]}, r"wind.gust\[0\].shape"),
        ({"gust": 3}, "wind.gust"),
    ],
)
def test_bad_values_are_refused_naming_the_key(data: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{field}: "):
        WindConfig.from_dict(data)


def test_bad_pack_arguments() -> None:
    with pytest.raises(ConfigError, match=r"^dt: "):
        pack(CUSTOM, 0.0, key_halves(0))
    with pytest.raises(ConfigError, match=r"^key: "):
        pack(CUSTOM, DT, (0.5, 1.0))
