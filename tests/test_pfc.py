"""lf.PFC: fitting, causal replay, online steps, transfer functions and error handling.

Expected numbers come from the Riccati solution of the true model (a seeded synthetic
mode), from the construction of the data (known peak frequency, known noise), from the
filter's own impulse response computed independently by replay, and from the reference
study's targets (slow test on ``simulate``).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import lqgfourier as lf
from lqgfourier.predictors.pfc import LAYER_CUTOFFS

DT = 5e-4


def _ar1_modes(
    n_frames: int, *, alpha: complex, sigma2: float, noise: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """A complex AR(1) series and its measurement with white noise of variance ``noise``."""
    rng = np.random.default_rng(seed)
    w = np.sqrt(sigma2 / 2) * (rng.normal(size=n_frames) + 1j * rng.normal(size=n_frames))
    x = scipy.signal.lfilter([1.0], [1.0, -alpha], w)
    v = np.sqrt(noise / 2) * (rng.normal(size=n_frames) + 1j * rng.normal(size=n_frames))
    return x, x + v


def _frozen_screens(
    n_frames: int,
    *,
    seed: int,
    n: int = 16,
    velocities: tuple[tuple[float, float], ...] = ((1.5, 4.0),),
    weights: tuple[float, ...] = (1.0,),
) -> lf.Screens:
    """Exactly shifted frozen flow (2 m grid; by default one layer at 1.5 and 4 m/s) on a
    circular pupil: layers of one von Karman spectrum, variances in ratio ``weights``."""
    big, diameter = 64, 2.0
    pixel = diameter / n
    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(big, d=pixel)
    fx, fy = np.meshgrid(f, f, indexing="xy")
    psd = (fx**2 + fy**2 + 1 / 10.0**2) ** (-11 / 6)
    psd[0, 0] = 0.0
    t = np.arange(n_frames)[:, None, None] * DT
    frames = np.zeros((n_frames, big, big))
    for (vx, vy), weight in zip(velocities, weights, strict=True):
        spectrum = (rng.normal(size=(big, big)) + 1j * rng.normal(size=(big, big))) * np.sqrt(
            weight * psd
        )
        frames += np.fft.ifft2(spectrum * np.exp(-2j * np.pi * (fx * vx + fy * vy) * t)).real
    phase = 20.0 * frames[:, :n, :n] / frames[:, :n, :n].std()
    return lf.Screens(
        phase,
        dt=DT,
        diameter=diameter,
        pupil=lf.circular_mask(n, diameter, grid_diameter_m=diameter),
    )


@pytest.fixture(scope="module")
def screens_fit() -> tuple[lf.PFC, lf.Screens, lf.Screens]:
    data = _frozen_screens(2600, seed=1)
    train, test = data.split(2200)
    return lf.PFC(lag=2, nperseg=256, progress=False).fit(train), train, test


# -- errors ---------------------------------------------------------------------------------
def test_unfitted_use_raises() -> None:
    p = lf.PFC()
    data = lf.Modes(np.zeros((10, 2)), dt=DT)
    with pytest.raises(lf.NotFittedError, match="not fitted"):
        p.predict(data)
    with pytest.raises(lf.NotFittedError, match="not fitted"):
        p.step(np.zeros(2))
    with pytest.raises(lf.NotFittedError, match="not fitted"):
        p.transfer_function(0)


def test_training_shorter_than_nperseg_raises() -> None:
    data = lf.Modes(np.random.default_rng(0).normal(size=(1000, 2)), dt=DT)
    with pytest.raises(ValueError, match="nperseg=1024 needs at least 1024 frames"):
        lf.PFC(nperseg=1024).fit(data)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"edge": "smooth"}, "edge must be one of"),
        ({"noise_var": "loud"}, "noise_var must be"),
        ({"noise_var": -1.0}, "noise_var must be"),
        ({"precision": "half"}, "precision must be"),
        ({"nperseg": 4}, "nperseg must be"),
        ({"lag": 0}, "lag must be"),
        ({"layer_cutoff": "best"}, "layer_cutoff must be"),
        ({"layer_cutoff": -0.5}, "layer_cutoff must be"),
        ({"layer_radius": 1.0}, "layer_radius must lie in"),
        ({"layer_radius": 0.0}, "layer_radius must be"),
    ],
)
def test_bad_options_raise(options: dict, match: str) -> None:
    data = lf.Modes(np.random.default_rng(0).normal(size=(600, 1)), dt=DT)
    with pytest.raises(ValueError, match=match):
        lf.PFC(progress=False, **{"nperseg": 256, **options}).fit(data)


def test_init_only_stores_parameters() -> None:
    p = lf.PFC(lag=3, nperseg=512, noise_var="auto", edge="masked")
    assert p.get_params()["lag"] == 3 and p.get_params()["edge"] == "masked"
    assert not hasattr(p, "bank_")


# -- Modes ----------------------------------------------------------------------------------
def test_modes_fit_finds_the_peak_and_predicts_optimally() -> None:
    # Noise-free complex AR(1) at +40 Hz: the fitted filter should reach the optimal
    # lag-2 error of the true model, s2 (1 + |a|^2) (Riccati, R = 0), within 3 %.
    alpha, sigma2 = 0.995 * np.exp(2j * np.pi * 40.0 * DT), 1.0
    x, y = _ar1_modes(40_000, alpha=alpha, sigma2=sigma2, noise=0.0, seed=3)
    data = lf.Modes(y[:, None], dt=DT)
    train, test = data.split(20_000)
    p = lf.PFC(lag=2, progress=False).fit(train)
    fitted = [q for q in p.peaks_ if q.kind == "fit"]
    resolution = 1 / (1024 * DT)
    assert min(abs(q.freq_hz - 40.0) for q in fitted) < resolution
    assert all(hasattr(q, attr) for q in p.peaks_ for attr in ("k", "l", "alpha", "sigma2"))
    pred = p.predict(test)[:, 0]
    error = np.mean(np.abs(x[20_000 + 1000 :] - pred[1000:]) ** 2)
    assert error == pytest.approx(sigma2 * (1 + abs(alpha) ** 2), rel=0.03)


def test_modes_noise_variance_improves_a_noisy_mode() -> None:
    # With white measurement noise r the filter that knows r reaches the Riccati optimum;
    # assuming r = 0 is measurably worse.
    alpha, sigma2, r = 0.995 * np.exp(2j * np.pi * 40.0 * DT), 1.0, 0.5
    x, y = _ar1_modes(40_000, alpha=alpha, sigma2=sigma2, noise=r, seed=4)
    train, test = lf.Modes(y[:, None], dt=DT).split(20_000)
    model = lf.kalman.reduced_model(
        lf.kalman.layer_model([alpha], [sigma2], noise_var=r, dt=DT), lag=2
    )
    optimum = lf.kalman.prediction_error_var(model, lf.kalman.model_gain(model))
    errors = {}
    for noise_var in (0.0, r):
        pred = lf.PFC(lag=2, noise_var=noise_var, progress=False).fit(train).predict(test)
        errors[noise_var] = np.mean(np.abs(x[21_000:] - pred[1000:, 0]) ** 2)
    assert errors[r] == pytest.approx(optimum, rel=0.03)
    assert errors[0.0] > 1.03 * optimum


def test_auto_noise_estimate() -> None:
    # A narrow weak peak over white noise of variance 0.5: the PSD floor gives r.
    _, y = _ar1_modes(
        20_000, alpha=0.999 * np.exp(2j * np.pi * 30 * DT), sigma2=0.05, noise=0.5, seed=5
    )
    p = lf.PFC(noise_var="auto", progress=False).fit(lf.Modes(y[:, None], dt=DT))
    assert p.noise_var_[0] == pytest.approx(0.5, rel=0.1)


def test_mode_without_peak_falls_back_to_dc() -> None:
    # Column 0: an AR(1) centred on 0 Hz (no peak away from DC); column 1: a peak at 60 Hz;
    # column 2: identically zero (no signal at all, e.g. a dead channel).
    _, slow = _ar1_modes(20_000, alpha=0.9, sigma2=1.0, noise=0.0, seed=6)
    _, peaked = _ar1_modes(
        20_000, alpha=0.995 * np.exp(2j * np.pi * 60 * DT), sigma2=1.0, noise=0.0, seed=7
    )
    values = np.stack([slow, peaked, np.zeros(20_000)], axis=1)
    p = lf.PFC(progress=False).fit(lf.Modes(values, dt=DT))
    assert p.peak_fit_.status == ("dc-only", "fit", "dc-only")
    assert p.fit_summary_.n_dc_only == 2
    assert [q.kind for q in p.peak_fit_.peaks[0]] == ["dc"]
    assert "2 DC only" in str(p.fit_summary_)
    pred = p.predict(lf.Modes(values[:500], dt=DT))
    np.testing.assert_array_equal(pred[2:, 2], 0.0)


def test_modes_step_equals_predict() -> None:
    _, y = _ar1_modes(6000, alpha=0.99 * np.exp(0.2j), sigma2=1.0, noise=0.1, seed=8)
    data = lf.Modes(np.stack([y, np.roll(y, 7)], axis=1), dt=DT)
    train, test = data.split(4000)
    p = lf.PFC(lag=3, progress=False).fit(train)
    pred = p.predict(test)
    assert np.all(np.isnan(pred[:3])) and not np.any(np.isnan(pred[3:]))
    stepped = np.array([p.step(frame) for frame in test.values])
    np.testing.assert_allclose(stepped[:-3], pred[3:], rtol=0, atol=1e-10)
    p.reset()
    np.testing.assert_allclose(p.step(test.values[0]), stepped[0], rtol=0, atol=1e-12)


def _impulse_response(p: lf.PFC, n_modes: int, mode: int, n: int, *, real: bool) -> np.ndarray:
    values = np.zeros((n + p.lag, n_modes), dtype=float if real else complex)
    values[0, mode] = 1.0
    return p.predict(lf.Modes(values, dt=DT))[p.lag :, mode]


def test_transfer_function_is_the_replayed_filter() -> None:
    # The steady-state filter from predict() (its impulse response, DFT'd) and the
    # transfer function agree: complex modes as the 2x2 real form, real data as SISO.
    # Tolerance 1e-5: the real-coefficient polynomial form doubles the poles near z = 1
    # (the DC term), which costs ~1e-6 relative at 0 Hz (kalman.mode_transfer_function).
    _, y = _ar1_modes(
        8000, alpha=0.99 * np.exp(2j * np.pi * 50 * DT), sigma2=1.0, noise=0.2, seed=9
    )
    freqs = np.array([-300.0, -40.0, 0.0, 25.0, 50.0, 400.0])
    z = np.exp(2j * np.pi * freqs * DT)
    n = 30_000  # the slowest pole is the DC term's 0.999: 0.999**30000 ~ 1e-13

    p = lf.PFC(progress=False).fit(lf.Modes(y[:, None], dt=DT))
    tf = p.transfer_function(0)
    assert (tf.ninputs, tf.noutputs) == (2, 2) and tf.dt == pytest.approx(DT)
    h = _impulse_response(p, 1, 0, n, real=False)
    expected = np.array([np.sum(h * zz ** -np.arange(n)) for zz in z])
    response = np.array([np.asarray(tf(zz)) for zz in z])
    got = response[:, 0, 0] + 1j * response[:, 1, 0]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5 * np.abs(expected).max())
    # lf.rejection recovers the complex H from the 2x2 form by cancelling the doubled
    # poles, which loses accuracy next to them (measured up to 2e-4 at 0 Hz and 3e-6 at
    # 25-50 Hz): an integration check away from the DC poles.
    away = np.abs(freqs) >= 25.0
    rejection = lf.rejection(p, freqs[away], mode=0)
    np.testing.assert_allclose(rejection, 1 - z[away] ** -2 * expected[away], rtol=0, atol=1e-4)

    # The state space is exact, also at 0 Hz (no polynomial coefficients); measured 3e-13.
    sys = p.state_space(0)
    assert (sys.ninputs, sys.noutputs) == (2, 2) and sys.dt == pytest.approx(DT)
    ss_response = np.array([np.asarray(sys(zz)) for zz in z])
    np.testing.assert_allclose(
        ss_response[:, 0, 0] + 1j * ss_response[:, 1, 0], expected, rtol=1e-10, atol=0
    )
    # The real form's rotation structure: [[Re H, -Im H], [Im H, Re H]].
    np.testing.assert_allclose(ss_response[:, 1, 1], ss_response[:, 0, 0], rtol=1e-12)
    np.testing.assert_allclose(ss_response[:, 0, 1], -ss_response[:, 1, 0], rtol=1e-12)

    p_real = lf.PFC(progress=False).fit(lf.Modes(y.real[:, None], dt=DT))
    tf_real = p_real.transfer_function(0)
    assert (tf_real.ninputs, tf_real.noutputs) == (1, 1)
    h_real = _impulse_response(p_real, 1, 0, n, real=True)
    expected_real = np.array([np.sum(h_real * zz ** -np.arange(n)) for zz in z])
    got_real = np.array([complex(np.asarray(tf_real(zz)).squeeze()) for zz in z])
    np.testing.assert_allclose(
        got_real, expected_real, rtol=0, atol=1e-5 * np.abs(expected_real).max()
    )
    sys_real = p_real.state_space(0)  # Re H: first input column, first output row
    assert (sys_real.ninputs, sys_real.noutputs) == (1, 1)
    got_real = np.array([complex(np.asarray(sys_real(zz)).squeeze()) for zz in z])
    np.testing.assert_allclose(got_real, expected_real, rtol=1e-10, atol=0)


def test_transfer_function_mode_checks() -> None:
    _, y = _ar1_modes(3000, alpha=0.99, sigma2=1.0, noise=0.0, seed=10)
    p = lf.PFC(nperseg=512, progress=False).fit(lf.Modes(y[:, None], dt=DT))
    for method in (p.transfer_function, p.state_space):
        with pytest.raises(ValueError, match="out of range"):
            method(1)
        with pytest.raises(ValueError, match="column index"):
            method((0, 0))
    with pytest.raises(lf.NotFittedError, match="not fitted"):
        lf.PFC().state_space(0)


# -- Screens --------------------------------------------------------------------------------
def test_screens_predict_shape_warmup_and_pupil(
    screens_fit: tuple[lf.PFC, lf.Screens, lf.Screens],
) -> None:
    p, _, test = screens_fit
    pred = p.predict(test)
    assert pred.shape == test.phase.shape and pred.dtype == np.float64
    assert np.all(np.isnan(pred[:2])) and not np.any(np.isnan(pred[2:]))
    assert np.all(pred[2:, ~test.pupil] == 0.0)
    assert p.transform_.size == 32 and p.fit_summary_.grid_size == 32
    # Fitted: one mode per conjugate pair of the 32 x 32 model grid, P^2 / 2 + 2; named to
    # the user: every mode of the 16 x 16 screen, partners included.
    assert len(p.model_modes_) == 32 * 32 // 2 + 2 == p.fit_summary_.n_modes
    assert p.modes_ == tuple(lf.transforms.ModeGrid.identity(16, 2.0).modes())
    assert p.mode_grid_ == lf.transforms.ModeGrid(
        n=16, diameter_m=2.0, size=32, grid_diameter_m=4.0
    )


def test_screens_modes_are_the_screens_own(
    screens_fit: tuple[lf.PFC, lf.Screens, lf.Screens],
) -> None:
    p, _, _ = screens_fit
    # Mode (3, -5) of the 16 x 16 screen is (6, -10) of the 32 x 32 model grid, the same
    # spatial and temporal frequency; its partner (-3, 5) carries the conjugate terms
    # (frequency negated, alpha conjugated, same sigma2).
    mine = p.mode_peaks((3, -5))
    model = p.mode_peaks((6, -10), grid="model")
    assert {(q.k, q.l) for q in model} == {(6, -10)}
    assert [(q.freq_hz, q.alpha, q.sigma2, q.kind) for q in mine] == [
        (q.freq_hz, q.alpha, q.sigma2, q.kind) for q in model
    ]
    assert {(q.k, q.l) for q in mine} == {(3, -5)}
    assert mine == tuple(q for q in p.peaks_ if (q.k, q.l) == (3, -5))
    partner = p.mode_peaks((-3, 5))
    assert [(q.freq_hz, q.alpha, q.sigma2) for q in partner] == [
        (-q.freq_hz, np.conj(q.alpha), q.sigma2) for q in mine
    ]
    assert {(q.k, q.l) for q in p.peaks_} == set(p.modes_)  # every screen mode, partners too
    # The one layer, (1.5, 4.0) m/s, puts the screen's mode at -(k vx + l vy) / D, D = 2 m.
    nu = -(3 * 1.5 - 5 * 4.0) / 2.0
    assert min(abs(q.freq_hz - nu) for q in mine if q.kind != "dc") < 1.0
    # One filter, named either way.
    z = np.exp(0.37j)
    screen = np.asarray(p.transfer_function((3, -5))(z))
    model = np.asarray(p.transfer_function((6, -10), grid="model")(z))
    np.testing.assert_array_equal(screen, model)
    with pytest.raises(ValueError, match="on the screen grid"):
        p.transfer_function((8, 0))
    with pytest.raises(ValueError, match="grid must be 'screen' or 'model'"):
        p.mode_peaks((0, 0), grid="padded")  # type: ignore[arg-type]


def test_screens_beat_the_integrator(screens_fit: tuple[lf.PFC, lf.Screens, lf.Screens]) -> None:
    p, train, test = screens_fit
    res = lf.replay({"integrator": lf.Integrator(lag=2).fit(train), "pfc": p}, test)
    # Exact frozen flow: the oracle of tests/test_edge.py reaches ~0.1x; PFC must at
    # least halve the integrator's residual.
    assert res["pfc"].ratio < 0.5
    assert len(p.layers_) >= 1
    assert np.hypot(p.layers_[0].vx - 1.5, p.layers_[0].vy - 4.0) < 0.5


def test_screens_step_equals_predict(screens_fit: tuple[lf.PFC, lf.Screens, lf.Screens]) -> None:
    # Default single precision: predict() computes the edge sources of 1024-frame blocks
    # with one float32 matrix product, step() with a matrix-vector product per frame, and
    # the two sum the pupil pixels in different orders (measured 7e-7 relative on these
    # predictions). Given the same sources, the FFTs and the filter recursion of the two
    # paths are bit-identical.
    p, _, test = screens_fit
    pred = p.predict(test[:150])
    p.reset()
    stepped = np.array([p.step(frame) for frame in np.asarray(test.phase[:150])])
    scale = np.abs(pred[2:]).max()
    np.testing.assert_allclose(stepped[:-2], pred[2:], rtol=0, atol=1e-5 * scale)


@pytest.mark.parametrize(
    ("edge", "precision"),
    [("harmonic", "double"), ("biharmonic", "double"), ("masked", "double"), ("masked", "single")],
)
def test_screens_step_equals_predict_to_1e10(edge: str, precision: str) -> None:
    # With precision="double" only the summation order of the edge sources differs:
    # measured 1.5e-15 relative (harmonic), 2e-13 (biharmonic, whose extension weights are
    # larger). The masked FFT has no edge sources, so even in single precision the two
    # paths agree (measured: exactly), unlike the extensions in single precision (6e-7
    # harmonic, 6e-5 biharmonic on these screens).
    train, test = _frozen_screens(900, seed=12).split(600)
    p = lf.PFC(lag=2, nperseg=256, edge=edge, precision=precision, progress=False).fit(train)
    pred = p.predict(test)
    p.reset()
    stepped = np.array([p.step(frame) for frame in np.asarray(test.phase)])
    scale = np.abs(pred[2:]).max()
    np.testing.assert_allclose(stepped[:-2], pred[2:], rtol=0, atol=1e-10 * scale)


def test_screens_filters_respect_hermitian_symmetry(
    screens_fit: tuple[lf.PFC, lf.Screens, lf.Screens],
) -> None:
    p, _, _ = screens_fit
    tr = p.transform_
    redundant = np.flatnonzero(~tr.unique_cells().ravel())
    partner = tr.partner_cells()[redundant]
    np.testing.assert_array_equal(p.bank_.alpha[redundant], np.conj(p.bank_.alpha[partner]))
    np.testing.assert_array_equal(p.bank_.gain[redundant], np.conj(p.bank_.gain[partner]))


def test_screens_transfer_function_forms(
    screens_fit: tuple[lf.PFC, lf.Screens, lf.Screens],
) -> None:
    p, _, _ = screens_fit
    complex_tf = p.transfer_function((3, -2))
    assert (complex_tf.ninputs, complex_tf.noutputs) == (2, 2)
    # The conjugate mode's filter is the conjugate: H_{-k,-l}(z) has conjugated coefficients.
    z = np.exp(0.37j)
    a = np.asarray(complex_tf(z))
    b = np.asarray(p.transfer_function((-3, 2))(z))
    np.testing.assert_allclose(b[0, 0] + 1j * b[1, 0], a[0, 0] - 1j * a[1, 0], rtol=1e-9)
    real_tf = p.transfer_function((0, 0))
    assert (real_tf.ninputs, real_tf.noutputs) == (1, 1)
    with pytest.raises(ValueError, match="on the model grid"):
        p.transfer_function((16, 0), grid="model")


def test_layer_model_replaces_the_low_modes_fits(
    screens_fit: tuple[lf.PFC, lf.Screens, lf.Screens],
) -> None:
    auto, train, _ = screens_fit
    size = auto.transform_.size
    radius = np.hypot(*np.array(auto.model_modes_, dtype=float).T)
    # "auto" records its choice and the score of every candidate cutoff.
    assert auto.layer_cutoff_ in LAYER_CUTOFFS
    assert sorted(auto.fit_summary_.cutoff_rms_nm) == sorted(LAYER_CUTOFFS)
    assert auto.fit_summary_.n_layer_model == int(np.sum(radius < auto.layer_cutoff_ * size / 2))
    fixed = lf.PFC(lag=2, nperseg=256, layer_cutoff=2 / 3, progress=False).fit(train)
    assert fixed.layer_cutoff_ == pytest.approx(2 / 3) and fixed.fit_summary_.cutoff_rms_nm == {}
    layer = fixed.layers_[0]
    below = radius < (2 / 3) * size / 2
    assert fixed.fit_summary_.n_layer_model == int(below.sum()) > 0
    assert fixed.layer_shares_[0] == pytest.approx(1.0)  # one layer: all of it
    diameter = fixed.transform_.grid_diameter_m
    for i in np.flatnonzero(below):
        (term,) = fixed.terms_[i]  # one layer, no DC term
        k, l = fixed.model_modes_[i]
        assert term.kind == "wind" and term.alpha_abs == pytest.approx(1 - 1e-5)
        assert term.freq_hz == pytest.approx(float(layer.frequency_hz(k, l, diameter)))
    for i in np.flatnonzero(~below):
        assert fixed.terms_[i] == fixed.peak_fit_.peaks[i]
    # The PSD fit stays available, and layer_cutoff=0 uses it everywhere.
    fits = lf.PFC(lag=2, nperseg=256, layer_cutoff=0.0, progress=False).fit(train)
    assert fits.terms_ == fits.peak_fit_.peaks == fixed.peak_fit_.peaks
    assert fits.fit_summary_.n_layer_model == 0 and fits.layer_cutoff_ == 0.0


@pytest.mark.slow
def test_layer_model_on_two_layers() -> None:
    # Two exactly frozen layers (0.7 and 0.3 of the variance): with the layers identified
    # from nperseg=512 PSDs, "auto" picks the layer-only model below 2/3 of Nyquist and
    # beats the PSD fits. Measured: 0.39x against 0.59x the quasi-integrator, cutoff 2/3,
    # shares (0.76, 0.24) of the true (0.7, 0.3).
    data = _frozen_screens(6000, seed=4, velocities=((1.5, 4.0), (-6.0, 2.0)), weights=(0.7, 0.3))
    train, test = data.split(2400)
    auto = lf.PFC(lag=2, nperseg=512, progress=False).fit(train)
    fits = lf.PFC(lag=2, nperseg=512, layer_cutoff=0.0, progress=False).fit(train)
    res = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train), "auto": auto, "fits": fits}, test
    )
    assert auto.layer_cutoff_ > 0
    assert res["auto"].ratio < 0.8 * res["fits"].ratio
    np.testing.assert_allclose(auto.layer_shares_, [0.7, 0.3], atol=0.1)


def test_noise_var_is_per_pixel_for_screens() -> None:
    # Masked FFT: white noise of variance s^2 on each of the |S| pupil pixels gives each
    # coefficient the variance |S| s^2 (sum of |exp(-2 pi i ...)|^2 over the pupil).
    data = _frozen_screens(600, seed=2)
    p = lf.PFC(nperseg=256, noise_var=2.0, edge="masked", progress=False).fit(data)
    np.testing.assert_allclose(p.noise_var_, 2.0 * data.pupil.sum(), rtol=1e-5)


def test_masked_and_double_precision_options() -> None:
    data = _frozen_screens(1400, seed=3)
    train, test = data.split(1100)
    single = lf.PFC(nperseg=256, edge="masked", progress=False).fit(train)
    double = lf.PFC(nperseg=256, edge="masked", precision="double", progress=False).fit(train)
    assert single.transform_.size == 16 and single.fit_summary_.edge == "masked"
    a, b = single.predict(test), double.predict(test)
    np.testing.assert_allclose(a[2:], b[2:], rtol=0, atol=1e-4 * np.abs(b[2:]).max())


@pytest.mark.slow
def test_target_single_14() -> None:
    # Issue 3's target: PFC <= 0.30x the quasi-integrator on simulate("single-14"),
    # 10 000 training frames, lag 2, inner 7 m (study: 0.50x).
    screens = lf.atmosphere.simulate("single-14", n_frames=14_000, seed=1, progress=False)
    train, test = screens[:10_000], screens[10_000:]
    p = lf.PFC(lag=2, progress=False).fit(train)
    res = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train), "pfc": p},
        test,
        eval_mask=test.inner_mask(7.0),
    )
    assert res["pfc"].ratio <= 0.30
    layer = p.layers_[0]
    assert np.hypot(layer.vx - 2.0, layer.vy - 13.5) < 0.2
