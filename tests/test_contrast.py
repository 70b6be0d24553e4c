"""Tests of lqgfourier.contrast: the ideal coronagraph and the raw contrast curve."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from scipy.special import j0, j1

import lqgfourier as lf
from lqgfourier.evaluation import (
    ContrastCurve,
    azimuthal_average,
    contrast_curve,
    contrast_curves,
    coronagraph_image,
)


def _ripple(
    n: int,
    cycles: float,
    amplitude_nm: float,
    *,
    axis: str = "x",
    offset: int = 0,
    width: int | None = None,
) -> np.ndarray:
    """One frame ``a cos(2 pi f u / width)`` nm, u along x or y (pixels from ``offset``)."""
    u = np.arange(n) - offset
    wave = amplitude_nm * np.cos(2 * np.pi * cycles * u / (width or n))
    frame = np.broadcast_to(wave[None, :] if axis == "x" else wave[:, None], (n, n))
    return frame[None].astype(float)


def _smooth_random(n_frames: int, n: int, pupil: np.ndarray, seed: int) -> np.ndarray:
    """Smooth random screens with unit RMS over the pupil, per frame."""
    rng = np.random.default_rng(seed)
    r = gaussian_filter(rng.normal(size=(n_frames, n, n)), (0, 1.5, 1.5))
    return r / r[:, pupil].std(axis=1)[:, None, None]


def test_flat_wavefront_leaves_no_light_and_the_psf_peak_is_one():
    pupil = lf.circular_mask(32, 8.0, grid_diameter_m=8.0)
    flat = np.zeros((3, 32, 32))
    img = coronagraph_image(flat, pupil, wavelength_nm=500.0, direct=True)
    assert img.coronagraphic.max() == 0.0  # exactly: E - 1 is formed without cancellation
    assert img.direct[16 * 4, 16 * 4] == pytest.approx(1.0, abs=1e-6)  # single precision
    assert img.direct.max() == pytest.approx(1.0, abs=1e-6)
    assert img.strehl == pytest.approx(1.0, abs=1e-12)
    # A piston is a global phase: the coronagraph removes it to rounding.
    piston = coronagraph_image(flat + 137.0, pupil, wavelength_nm=500.0, precision="double")
    assert piston.coronagraphic.max() < 1e-28


def test_direct_image_of_a_circular_pupil_is_the_airy_pattern():
    # A 96-pixel circle; the tolerance covers the pixelated edge (area off by 0.1 %).
    pupil = lf.circular_mask(96, 8.0, grid_diameter_m=8.0)
    img = coronagraph_image(
        np.zeros((1, 96, 96)), pupil, wavelength_nm=500.0, direct=True, precision="double"
    )
    c = img.size // 2
    r = img.coordinates_lod()[c : c + 12]
    profile = img.direct[c, c : c + 12]
    with np.errstate(invalid="ignore", divide="ignore"):
        airy = np.where(r == 0, 1.0, (2 * j1(np.pi * r) / (np.pi * r)) ** 2)
    near_peak = slice(0, 5)  # 0 to 1 lambda/D
    first_ring = slice(6, 8)  # 1.5 and 1.75 lambda/D
    np.testing.assert_allclose(profile[near_peak], airy[near_peak], rtol=0.02)
    np.testing.assert_allclose(profile[first_ring], airy[first_ring], rtol=0.03)
    assert img.pixel_lod == 0.25


@pytest.mark.parametrize("wavelength_nm", [500.0, 1633.0])
@pytest.mark.parametrize(("cycles", "axis"), [(4, "x"), (8, "y"), (15, "x")])
def test_a_ripple_puts_speckles_at_f_lambda_over_d_with_bessel_contrast(
    wavelength_nm, cycles, axis
):
    # Square pupil filling the grid: E = sum_m i^m J_m(b) exp(i m 2 pi f x / n) exactly,
    # each order a sinc centred on m f lambda/D whose zeros fall on the other orders, so
    # the speckle pixel holds J1(b)^2 and the coronagraph removes J0(b) P. The aliased
    # order +-5 adds ~(b/2)^4 / 60 relative, < 1e-9 here.
    n, q, a = 48, 4, 1.0
    b = 2 * np.pi * a / wavelength_nm
    img = coronagraph_image(
        _ripple(n, cycles, a, axis=axis),
        np.ones((n, n), bool),
        wavelength_nm=wavelength_nm,
        direct=True,
        precision="double",
    )
    c = img.size // 2
    for sign in (+1, -1):
        pixel = (c, c + sign * cycles * q) if axis == "x" else (c + sign * cycles * q, c)
        assert img.coronagraphic[pixel] == pytest.approx(j1(b) ** 2, rel=1e-8)
    assert img.direct[c, c] == pytest.approx(j0(b) ** 2, rel=1e-10)
    assert img.strehl == pytest.approx(j0(b) ** 2, rel=1e-10)
    assert img.coronagraphic[c, c] < 1e-30


def test_small_phase_speckle_contrast_is_pi_a_over_lambda_squared():
    # J1(b)^2 = (b/2)^2 (1 - b^2/8 + ...)^2: relative error b^2/4 = 1e-3 for a = 5 nm at
    # 500 nm, so a 2e-3 tolerance checks the factor pi (not 2 pi, not pi / 2).
    n, a, lam = 48, 5.0, 500.0
    img = coronagraph_image(_ripple(n, 8, a), np.ones((n, n), bool), wavelength_nm=lam)
    c = img.size // 2
    expected = (np.pi * a / lam) ** 2
    assert img.coronagraphic[c, c + 32] == pytest.approx(expected, rel=2e-3)
    assert img.coronagraphic[c, c - 32] == pytest.approx(expected, rel=2e-3)


def test_ripple_on_a_circular_pupil_and_the_curve_peaks_at_its_frequency():
    # The Airy wings of the orders overlap on a circular pupil: measured -0.6 % at 8 cycles.
    n, a, lam = 48, 2.0, 500.0
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    ripple = _ripple(n, 8, a)
    img = coronagraph_image(ripple, pupil, wavelength_nm=lam, precision="double")
    c = img.size // 2
    assert img.coronagraphic[c, c + 32] == pytest.approx((np.pi * a / lam) ** 2, rel=0.02)
    curve = contrast_curve(ripple, pupil, wavelength_nm=lam)
    assert curve.separation_lod[np.argmax(curve.contrast)] == 8.0
    np.testing.assert_allclose(curve.separation_lod, np.arange(1.0, 20.01, 0.5))


def test_lambda_over_d_uses_the_pupil_width_not_the_grid():
    # A 40-pixel square pupil on a 48-pixel grid: 6 cycles per pupil -> 6 lambda/D.
    pupil = np.zeros((48, 48), bool)
    pupil[4:44, 4:44] = True
    ripple = _ripple(48, 6, 2.0, offset=4, width=40)
    img = coronagraph_image(ripple, pupil, wavelength_nm=500.0, precision="double")
    assert img.pupil_diameter_px == 40.0
    assert img.size == 160 and img.pixel_lod == 0.25
    c = img.size // 2
    assert img.coronagraphic[c, c + 24] == pytest.approx(j1(2 * np.pi * 2 / 500) ** 2, rel=1e-6)
    # Declaring D = 48 pixels makes the same ripple 6 * 48 / 40 = 7.2 cycles per "D": the
    # FFT grows to 192 pixels and the speckle moves to 7.2 / 0.25 = 28.8 -> pixel 29.
    other = coronagraph_image(ripple, pupil, wavelength_nm=500.0, pupil_diameter_px=48)
    assert other.size == 192 and other.pixel_lod == 0.25
    c = other.size // 2
    assert int(np.argmax(other.coronagraphic[c, c:])) == 29


def test_contrast_scales_with_the_residual_variance_in_the_marechal_regime():
    n = 32
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    r = _smooth_random(6, n, pupil, seed=3)
    options = {"wavelength_nm": 500.0, "separation_range_lod": (1.0, 15.0)}
    c1 = contrast_curve(1.0 * r, pupil, **options)
    c2 = contrast_curve(2.0 * r, pupil, **options)
    # Exactly 4 to first order; the next term is relative O(sigma^2) (the odd one cancels
    # between u and -u in each annulus). sigma = 2 pi 2 / 500 rad -> 6.3e-4; measured
    # 1.7e-3.
    sigma2 = (2 * np.pi * 2.0 / 500.0) ** 2
    np.testing.assert_allclose(c2.contrast / c1.contrast, 4.0, rtol=10 * sigma2)


@pytest.mark.parametrize("precision", ["single", "double"])
def test_coronagraphic_energy_is_the_light_outside_the_coherent_peak(precision):
    # Parseval: sum over the focal plane of |FFT(E_c)|^2 = M^2 sum |E_c|^2 and
    # sum |E_c|^2 = N_p (1 - |<E>|^2), so sum(image) N_p / M^2 = mean(1 - |<E>|^2),
    # which is ~ the pupil phase variance (Marechal) for small phases.
    n = 32
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    r = 5.0 * _smooth_random(4, n, pupil, seed=5)
    img = coronagraph_image(r, pupil, wavelength_nm=500.0, precision=precision)
    field = np.exp(2j * np.pi * r / 500.0)[:, pupil]
    expected = np.mean(1 - np.abs(field.mean(axis=1)) ** 2)
    total = img.coronagraphic.sum() * pupil.sum() / img.size**2
    assert total == pytest.approx(expected, rel=1e-6 if precision == "single" else 1e-12)
    theta = 2 * np.pi * r[:, pupil] / 500.0
    variance = np.mean(theta.var(axis=1))
    assert total == pytest.approx(variance, rel=0.01)  # measured 0.2 %
    assert img.strehl == pytest.approx(1 - expected, rel=1e-6)


def test_agrees_with_hcipy_perfect_coronagraph():
    hcipy = pytest.importorskip("hcipy")
    n, q, lam = 32, 4, 500.0
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    rng = np.random.default_rng(1)
    # Random phase plus a tilt: an image that is not centro-symmetric checks orientation.
    phase = 20 * rng.normal(size=(3, n, n)) + 30 * np.arange(n)[None, None, :] / n
    ours = coronagraph_image(phase, pupil, wavelength_nm=lam, direct=True, precision="double")

    grid = hcipy.make_pupil_grid(n, 1.0)
    aperture = hcipy.Field(pupil.ravel().astype(float), grid)
    m = ours.size
    focal = hcipy.make_uniform_grid([m, m], m / q, has_center=True)  # (k - m/2) / q
    propagator = hcipy.FraunhoferPropagator(grid, focal)
    coronagraph = hcipy.PerfectCoronagraph(aperture, order=2)
    peak = propagator(hcipy.Wavefront(aperture, 1.0)).power.max()
    coro = np.zeros((m, m))
    direct = np.zeros((m, m))
    for frame in phase:
        wf = hcipy.Wavefront(aperture * np.exp(2j * np.pi * frame.ravel() / lam), 1.0)
        coro += propagator(coronagraph(wf)).power.shaped / peak / len(phase)
        direct += propagator(wf).power.shaped / peak / len(phase)
    np.testing.assert_allclose(ours.coronagraphic, coro, rtol=0, atol=1e-12 * coro.max())
    np.testing.assert_allclose(ours.direct, direct, rtol=0, atol=1e-12)
    # The single-precision default agrees to float32 rounding.
    single = coronagraph_image(phase, pupil, wavelength_nm=lam)
    np.testing.assert_allclose(single.coronagraphic, coro, rtol=0, atol=1e-5 * coro.max())


def test_warm_up_frames_are_skipped_and_frames_subsampled():
    n = 24
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    r = 10.0 * _smooth_random(11, n, pupil, seed=2)
    r[:2] = np.nan  # a predictor's warm-up
    r[5, 0, 0] = np.nan  # outside the pupil: ignored
    options = {"wavelength_nm": 500.0, "precision": "double"}
    every = coronagraph_image(r, pupil, frame_step=1, **options)
    assert every.n_frames_used == 9 and every.frame_step == 1
    singles = [coronagraph_image(r[t], pupil, **options).coronagraphic for t in range(2, 11)]
    np.testing.assert_allclose(every.coronagraphic, np.mean(singles, axis=0), rtol=1e-12)
    # Default step: ceil(11 / 4) = 3 -> frames 0, 3, 6, 9, of which 3, 6, 9 are finite.
    sub = coronagraph_image(r, pupil, max_frames=4, **options)
    assert sub.frame_step == 3 and sub.n_frames_used == 3
    picked = [coronagraph_image(r[t], pupil, **options).coronagraphic for t in (3, 6, 9)]
    np.testing.assert_allclose(sub.coronagraphic, np.mean(picked, axis=0), rtol=1e-12)


def test_chunk_size_does_not_change_the_result():
    n = 24
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    r = 10.0 * _smooth_random(7, n, pupil, seed=4)
    a = coronagraph_image(r, pupil, wavelength_nm=500.0, chunk_frames=1, precision="double")
    b = coronagraph_image(r, pupil, wavelength_nm=500.0, chunk_frames=32, precision="double")
    np.testing.assert_allclose(a.coronagraphic, b.coronagraphic, rtol=1e-12)


def test_azimuthal_average_of_a_known_image():
    # An image equal to each pixel's separation r: the mean of r over the annulus
    # [a, b) is 2 (b^3 - a^3) / (3 (b^2 - a^2)); the pixelated annuli at 1/8 lambda/D
    # per pixel deviate by 2.2 % at 1 lambda/D and less further out.
    img = coronagraph_image(
        np.zeros((1, 16, 16)), np.ones((16, 16), bool), wavelength_nm=500.0, oversampling=8
    )
    ramp = dataclasses.replace(img, coronagraphic=img.separation_lod())
    curve = azimuthal_average(ramp, separation_range_lod=(1.0, 7.0), bin_width_lod=1.0)
    assert isinstance(curve, ContrastCurve) and curve.psf is None
    np.testing.assert_allclose(curve.separation_lod, np.arange(1.0, 8.0))
    a, b = curve.separation_lod - 0.5, curve.separation_lod + 0.5
    expected = 2 * (b**3 - a**3) / (3 * (b**2 - a**2))
    np.testing.assert_allclose(curve.contrast, expected, rtol=0.03)
    assert curve.at(3.2) == curve.contrast[2]


def test_contrast_curves_by_predictor_name():
    n = 24
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    r = _smooth_random(3, n, pupil, seed=6)
    curves = contrast_curves(
        {"integrator": 4.0 * r, "eof": 1.0 * r},
        pupil,
        wavelength_nm=500.0,
        separation_range_lod=(1.0, 10.0),
        direct=True,
    )
    assert list(curves) == ["integrator", "eof"]
    assert curves["eof"].name == "eof" and curves["eof"].psf is not None
    assert np.all(curves["eof"].contrast < curves["integrator"].contrast)
    assert curves["integrator"].strehl < curves["eof"].strehl < 1.0


def test_a_replay_result_feeds_contrast_curves():
    rng = np.random.default_rng(0)
    n = 16
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    phase = np.cumsum(rng.normal(size=(40, n, n)), axis=0)
    screens = lf.Screens(phase, dt=5e-4, diameter=8.0, pupil=pupil)
    integrator = lf.Integrator(lag=2).fit(screens)
    result = lf.replay({"integrator": integrator}, screens, keep_residuals=True)
    curves = lf.contrast_curves(
        result.residuals, screens.pupil, wavelength_nm=500.0, separation_range_lod=(1.0, 7.0)
    )
    assert curves["integrator"].n_frames_used == 38  # two warm-up frames skipped
    assert np.all(np.isfinite(curves["integrator"].contrast))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda r, p: coronagraph_image(r, p[:-1], wavelength_nm=500.0), "pupil must have"),
        (lambda r, p: coronagraph_image(r, p & False, wavelength_nm=500.0), "pupil is empty"),
        (lambda r, p: coronagraph_image(r[0, 0], p, wavelength_nm=500.0), "residuals_nm"),
        (lambda r, p: coronagraph_image(r, p, wavelength_nm=0.0), "wavelength_nm"),
        (
            lambda r, p: coronagraph_image(r, p, wavelength_nm=5e2, oversampling=0.5),
            "oversampling",
        ),
        (lambda r, p: coronagraph_image(r, p, wavelength_nm=5e2, frame_step=0), "frame_step"),
        (lambda r, p: coronagraph_image(r, p, wavelength_nm=5e2, precision="half"), "precision"),
        (lambda r, p: coronagraph_image(r * np.nan, p, wavelength_nm=500.0), "no frame"),
        (
            lambda r, p: contrast_curve(r, p, wavelength_nm=5e2, separation_range_lod=(1, 9)),
            "image ends",
        ),
        (
            lambda r, p: contrast_curve(r, p, wavelength_nm=5e2, separation_range_lod=(3, 1)),
            "separation_range_lod",
        ),
        (
            lambda r, p: contrast_curve(
                r, p, wavelength_nm=5e2, separation_range_lod=(1, 5), bin_width_lod=0.01
            ),
            "finer than",
        ),
        (lambda r, p: contrast_curves(None, p, wavelength_nm=500.0), "mapping"),
        (lambda r, p: contrast_curves({}, p, wavelength_nm=500.0), "empty"),
    ],
)
def test_bad_inputs_raise_a_clear_value_error(call, match):
    pupil = lf.circular_mask(16, 8.0, grid_diameter_m=8.0)
    with pytest.raises(ValueError, match=match):
        call(np.ones((2, 16, 16)), pupil)
