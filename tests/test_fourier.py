"""Fourier modes: sign and index convention, round trip, Hermitian symmetry, wind frequency."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lqgfourier as lf


def test_mode_index_and_positions() -> None:
    assert lf.transforms.mode_index(6).tolist() == [0, 1, 2, -3, -2, -1]
    assert lf.transforms.fft_position(-3, 2, 6) == (2, 3)
    k, l = lf.transforms.mode_grid(6)
    assert k[2, 3] == -3 and l[2, 3] == 2
    with pytest.raises(ValueError, match=r"k=3 must lie in \[-3, 3\)"):
        lf.transforms.fft_position(3, 0, 6)


def test_coefficient_matches_definition() -> None:
    # c[k, l] = sum phi(x, y) exp(-2 pi i (k x + l y) / N), summed directly.
    rng = np.random.default_rng(1)
    n = 8
    phi = rng.normal(size=(n, n))
    y, x = np.indices((n, n))
    coeffs = lf.transforms.decompose(phi)
    for k, l in [(1, 0), (0, 1), (-3, 2), (2, -4), (-4, -4)]:
        direct = np.sum(phi * np.exp(-2j * np.pi * (k * x + l * y) / n))
        row, col = lf.transforms.fft_position(k, l, n)
        assert abs(coeffs[row, col] - direct) < 1e-12 * np.abs(phi).sum()


def test_masked_round_trip_is_exact() -> None:
    # The reference study's claim: decomposition and reconstruction on the masked grid
    # agree to <= 1e-12 relative error.
    screens = lf.atmosphere.simulate(
        "single-14", n_frames=8, seed=3, cache=False, progress=False, dtype=np.float64
    )
    masked = screens.phase * screens.pupil
    back = lf.transforms.reconstruct(
        lf.transforms.decompose(screens.phase, screens.pupil), screens.pupil
    )
    assert np.linalg.norm(back - masked) / np.linalg.norm(masked) <= 1e-12


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 17), seed=st.integers(0, 2**32 - 1))
def test_hermitian_symmetry(n: int, seed: int) -> None:
    phi = np.random.default_rng(seed).normal(size=(n, n))
    coeffs = lf.transforms.decompose(phi)
    index = lf.transforms.mode_index(n)
    for k in index:
        for l in index:
            kc, lc = lf.transforms.conjugate_mode(int(k), int(l), n)
            a = coeffs[lf.transforms.fft_position(int(k), int(l), n)]
            b = coeffs[lf.transforms.fft_position(kc, lc, n)]
            assert abs(a - np.conj(b)) <= 1e-9 * (1 + abs(a))
    half = lf.transforms.hermitian_half(n)
    # One cell from each conjugate pair: self-conjugate cells are those where
    # (-row) % n == row and (-col) % n == col, i.e. 1 or 2 values per axis.
    n_self = (1 + (n % 2 == 0)) ** 2
    assert half.sum() == (n * n - n_self) // 2 + n_self
    rows, cols = np.nonzero(half)
    partners = set(zip((-rows) % n, (-cols) % n, strict=True))
    own = set(zip(rows, cols, strict=True))
    assert len(own & partners) == n_self


def test_wind_frequency_sign_matches_frozen_flow() -> None:
    # A screen moving at (vx, vy) m/s: phi(x, y, t) = phi0(x - vx t, y - vy t). Build it by
    # exact Fourier shifts and check that mode (k, l) rotates at nu = -(k vx + l vy)/D.
    n, diameter, dt = 16, 4.0, 1e-3
    vx, vy = 3.0, -5.0
    rng = np.random.default_rng(2)
    phi0 = lf.transforms.decompose(rng.normal(size=(n, n)))
    k, l = lf.transforms.mode_grid(n)
    times = np.arange(64) * dt
    # shift by (vx t, vy t) metres = (vx t, vy t) * n / D pixels
    shift = np.exp(-2j * np.pi * (k * vx + l * vy)[None] * times[:, None, None] / diameter)
    coeffs = phi0[None] * shift
    for kk, ll in [(1, 0), (0, 2), (-3, 1), (5, -7)]:
        row, col = lf.transforms.fft_position(kk, ll, n)
        phase = np.unwrap(np.angle(coeffs[:, row, col]))
        measured = np.polyfit(times, phase, 1)[0] / (2 * np.pi)
        expected = lf.transforms.wind_frequency_hz(kk, ll, vx, vy, diameter)
        assert measured == pytest.approx(float(expected), abs=1e-9)


def test_fourier_modes_extracts_columns() -> None:
    rng = np.random.default_rng(4)
    s = lf.Screens(rng.normal(size=(5, 8, 8)), dt=1e-3, diameter=2.0)
    m = lf.transforms.fourier_modes(s, [(1, 2), (-4, 0)])
    full = lf.transforms.decompose(s.phase, s.pupil)
    np.testing.assert_allclose(m.values[:, 0], full[:, 2, 1], rtol=1e-14)
    np.testing.assert_allclose(m.values[:, 1], full[:, 0, 4], rtol=1e-14)
    assert m.names == ("(1, 2)", "(-4, 0)") and m.dt == 1e-3
    with pytest.raises(ValueError, match="modes is empty"):
        lf.transforms.fourier_modes(s, [])
