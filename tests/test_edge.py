"""Pupil-edge handling (lqgfourier.edge): exact extensions, layouts and the oracle effect.

References: an independent sparse direct solve of the discrete Dirichlet problem
(harmonic and biharmonic), numpy's ``rfft2`` of the masked screen, and the issue's oracle
experiment (rotating every coefficient by the exact wind phase: 0.45x the
quasi-integrator on the masked FFT, 0.22x with the padded harmonic extension, measured
with hcipy), reproduced here on exactly shifted synthetic frozen flow.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg

import lqgfourier as lf
from lqgfourier.transforms import edge_transform, extend


def _pupil(n: int) -> np.ndarray:
    return lf.circular_mask(n, 1.0, grid_diameter_m=1.0)


def _periodic_laplacian(size: int) -> scipy.sparse.csr_matrix:
    one = scipy.sparse.diags(
        [1.0, 1.0, -2.0, 1.0, 1.0], [-(size - 1), -1, 0, 1, size - 1], shape=(size, size)
    )
    eye = scipy.sparse.identity(size)
    return (scipy.sparse.kron(eye, one) + scipy.sparse.kron(one, eye)).tocsr()


@pytest.mark.parametrize("method", ["harmonic", "biharmonic"])
def test_extension_matches_a_sparse_direct_solve(method: str) -> None:
    n = 16
    pupil = _pupil(n)
    tr = edge_transform(pupil, diameter=2.0, method=method)
    size = tr.size
    phase = np.random.default_rng(0).normal(size=(n, n))
    inside = np.zeros((size, size), dtype=bool)
    inside[:n, :n] = pupil
    lap = _periodic_laplacian(size)
    op = lap if method == "harmonic" else (lap @ lap).tocsr()
    s, o = np.flatnonzero(inside), np.flatnonzero(~inside)
    values = phase[pupil]
    outside = scipy.sparse.linalg.spsolve(op[o][:, o].tocsc(), -(op[o][:, s] @ values))
    expected = np.zeros(size * size)
    expected[s], expected[o] = values, outside
    np.testing.assert_allclose(
        extend(phase, tr).ravel(), expected, rtol=0, atol=1e-9 * np.abs(values).max()
    )


@pytest.mark.parametrize("method", ["harmonic", "biharmonic", "masked"])
def test_round_trip_on_the_pupil(method: str) -> None:
    pupil = _pupil(24)
    tr = edge_transform(pupil, diameter=4.0, method=method)
    phase = np.random.default_rng(1).normal(size=(3, 24, 24))
    back = tr.inverse(tr.forward(phase))
    np.testing.assert_allclose(back, phase * pupil, rtol=0, atol=1e-9)
    unmasked = tr.inverse(tr.forward(phase), masked=False)
    np.testing.assert_allclose(unmasked[:, pupil], phase[:, pupil], rtol=0, atol=1e-9)


def test_masked_method_is_the_masked_fft() -> None:
    pupil = _pupil(16)
    tr = edge_transform(pupil, diameter=2.0, method="masked")
    phase = np.random.default_rng(2).normal(size=(2, 16, 16))
    np.testing.assert_allclose(tr.forward(phase), np.fft.rfft2(phase * pupil), rtol=0, atol=1e-10)
    full = lf.transforms.decompose(phase, pupil)
    np.testing.assert_allclose(tr.forward(phase), full[..., : 16 // 2 + 1], rtol=0, atol=1e-10)
    assert tr.size == 16 and tr.grid_diameter_m == pytest.approx(2.0)


def test_padded_grid_geometry() -> None:
    tr = edge_transform(_pupil(48), diameter=8.0, pad_factor=2.0)
    assert (tr.size, tr.grid_diameter_m, tr.coeff_shape) == (96, 16.0, (96, 49))
    k, l = tr.mode_indices()
    assert (int(k.min()), int(k.max()), int(l.min()), int(l.max())) == (0, 48, -48, 47)
    assert edge_transform(_pupil(48), diameter=8.0, pad_factor=1.5).size == 72


def test_unique_cells_and_conjugate_partners() -> None:
    n = 12
    tr = edge_transform(_pupil(n), diameter=2.0)
    # One mode of each conjugate pair: P^2 / 2 + 2 for an even side P (fourier.hermitian_half).
    assert int(tr.unique_cells().sum()) == int(lf.transforms.hermitian_half(tr.size).sum())
    coeffs = tr.forward(np.random.default_rng(3).normal(size=(n, n))).ravel()
    partner = tr.partner_cells()
    redundant = ~tr.unique_cells().ravel()
    np.testing.assert_allclose(
        coeffs[redundant], np.conj(coeffs[partner[redundant]]), rtol=0, atol=1e-10
    )


def test_unscaled_forward_times_scale() -> None:
    tr = edge_transform(_pupil(16), diameter=2.0)
    phase = np.random.default_rng(4).normal(size=(2, 16, 16))
    np.testing.assert_allclose(
        tr.forward(phase, scaled=False) * tr.scale, tr.forward(phase), rtol=1e-12, atol=1e-12
    )


def test_single_precision_is_close() -> None:
    pupil = _pupil(24)
    phase = np.random.default_rng(5).normal(size=(4, 24, 24)) * 100.0
    double = edge_transform(pupil, diameter=4.0).forward(phase)
    tr32 = edge_transform(pupil, diameter=4.0, dtype=np.float32)
    single = tr32.forward(phase)
    assert single.dtype == np.complex64
    np.testing.assert_allclose(single, double, rtol=0, atol=1e-5 * np.abs(double).max())
    assert tr32.inverse(single).dtype == np.float32


def test_bad_input() -> None:
    pupil = _pupil(16)
    with pytest.raises(ValueError, match="method"):
        edge_transform(pupil, diameter=2.0, method="smooth")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="empty"):
        edge_transform(np.zeros((16, 16), dtype=bool), diameter=2.0)
    with pytest.raises(ValueError, match="square"):
        edge_transform(np.ones((4, 5), dtype=bool), diameter=2.0)
    with pytest.raises(ValueError, match="pad_factor"):
        edge_transform(pupil, diameter=2.0, pad_factor=1.0)
    with pytest.raises(ValueError, match="dtype"):
        edge_transform(pupil, diameter=2.0, dtype=np.int32)
    tr = edge_transform(pupil, diameter=2.0)
    with pytest.raises(ValueError, match="phase frames"):
        tr.forward(np.zeros((2, 8, 8)))
    with pytest.raises(ValueError, match="coeffs must end"):
        tr.inverse(np.zeros((2, 8, 5), dtype=complex))


def _frozen_flow(n_frames: int, *, vx: float, vy: float, seed: int) -> np.ndarray:
    """Exact frozen flow: a periodic von Karman screen shifted by the Fourier theorem."""
    n, pixel, big, dt = 48, 8.0 / 48, 256, 5e-4
    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(big, d=pixel)
    fx, fy = np.meshgrid(f, f, indexing="xy")
    psd = (fx**2 + fy**2 + 1 / 25.0**2) ** (-11 / 6)
    psd[0, 0] = 0.0
    spectrum = (rng.normal(size=(big, big)) + 1j * rng.normal(size=(big, big))) * np.sqrt(psd)
    out = np.empty((n_frames, n, n))
    for t in range(n_frames):
        shift = np.exp(-2j * np.pi * (fx * vx + fy * vy) * t * dt)
        out[t] = np.fft.ifft2(spectrum * shift).real[:n, :n]
    return out


def test_oracle_prediction_improves_with_edge_handling() -> None:
    # The oracle: rotate every coefficient by the exact wind phase over lag 2 and
    # compare with the quasi-integrator over the inner 7 m. The masked FFT limits it
    # (issue, hcipy: 0.45x); the padded harmonic extension halves the ratio (0.22x).
    vx, vy, lag, dt = 2.0, 13.5, 2, 5e-4
    phase = _frozen_flow(120, vx=vx, vy=vy, seed=6)
    pupil = lf.circular_mask(48, 8.0, grid_diameter_m=8.0)
    inner = lf.circular_mask(48, 7.0, grid_diameter_m=8.0)
    truth = phase[lag:]
    baseline = lf.residual_rms(truth - phase[:-lag], inner).mean()
    ratios = {}
    for method in ("masked", "harmonic"):
        tr = edge_transform(pupil, diameter=8.0, method=method)
        k, l = tr.mode_indices()
        rotation = np.exp(-2j * np.pi * (k * vx + l * vy) * lag * dt / tr.grid_diameter_m)
        pred = tr.inverse(tr.forward(phase[:-lag]) * rotation)
        ratios[method] = lf.residual_rms(truth - pred, inner).mean() / baseline
    # Synthetic seeds give 0.30-0.60 for the masked FFT and 0.09-0.12 with the extension.
    assert 0.25 < ratios["masked"] < 0.8
    assert ratios["harmonic"] < 0.5 * ratios["masked"]


def _dense_weights(pupil: np.ndarray, size: int, method: str) -> np.ndarray:
    """The extension's map ``phi_S -> (rho_B, c)`` as the dense matrix of its definition.

    The system of the theory page, assembled on every pupil column with numpy alone: the
    periodic Green's function from the stencil's symbol, the boundary conditions
    ``u_B = phi_B`` and the zero-sum sources, solved once for all columns.
    """
    n = pupil.shape[0]
    lap = [(0, 0, -4.0), (1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0)]
    stencil: dict[tuple[int, int], float] = {}
    if method == "harmonic":
        stencil = {(dy, dx): w for dy, dx, w in lap}
    else:
        for y1, x1, w1 in lap:
            for y2, x2, w2 in lap:
                stencil[(y1 + y2, x1 + x2)] = stencil.get((y1 + y2, x1 + x2), 0.0) + w1 * w2
    ky = 2 * np.pi * np.fft.fftfreq(size)[:, None]
    kx = 2 * np.pi * np.fft.fftfreq(size)[None, :]
    sigma = 2 * np.cos(kx) + 2 * np.cos(ky) - 4.0
    sigma = sigma if method == "harmonic" else sigma**2
    inverse = np.zeros_like(sigma)
    inverse.flat[1:] = 1.0 / sigma.flat[1:]
    green = np.fft.ifft2(inverse).real
    ys, xs = np.nonzero(pupil)
    index = -np.ones(pupil.shape, dtype=int)
    index[ys, xs] = np.arange(ys.size)
    inside = np.array(
        [
            all(
                0 <= y + dy < n and 0 <= x + dx < n and pupil[y + dy, x + dx] for dy, dx in stencil
            )
            for y, x in zip(ys, xs, strict=True)
        ]
    )
    band, interior = np.flatnonzero(~inside), np.flatnonzero(inside)
    lop = np.zeros((interior.size, ys.size))
    for row, q in enumerate(interior):
        for (dy, dx), w in stencil.items():
            lop[row, index[ys[q] + dy, xs[q] + dx]] += w

    def g(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return green[(ys[a][:, None] - ys[b][None]) % size, (xs[a][:, None] - xs[b][None]) % size]

    system = np.zeros((band.size + 1, band.size + 1))
    system[:-1, :-1] = g(band, band)
    system[:-1, -1] = system[-1, :-1] = 1.0
    rhs = np.zeros((band.size + 1, ys.size))
    rhs[np.arange(band.size), band] = 1.0
    rhs[:-1] -= g(band, interior) @ lop
    rhs[-1] = -lop.sum(axis=0)
    return np.linalg.solve(system, rhs)


def _annulus(n: int) -> np.ndarray:
    # A central obstruction adds an inner edge; an odd n puts no pixel edge on the centre.
    return lf.circular_mask(n, 1.0, grid_diameter_m=1.0) & ~lf.circular_mask(
        n, 0.3, grid_diameter_m=1.0
    )


@pytest.mark.parametrize("method", ["harmonic", "biharmonic"])
@pytest.mark.parametrize("pupil", [_pupil(20), _annulus(23)], ids=["disc", "annulus"])
def test_edge_sources_equal_the_dense_map(method: str, pupil: np.ndarray) -> None:
    # The transform keeps only the columns of the map on the ring around the band (the
    # rest are exactly a constant shift); the dense definition checks every column.
    tr = edge_transform(pupil, diameter=2.0, method=method)
    dense = _dense_weights(pupil, tr.size, method)
    phase = np.random.default_rng(7).normal(size=(5, *pupil.shape)) * 100.0
    expected = phase[:, pupil] @ dense.T
    scale = np.abs(expected).max()
    np.testing.assert_allclose(tr.edge_sources(phase), expected, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(tr.edge_sources(phase[2]), expected[2], rtol=0, atol=1e-10 * scale)
    assert tr._weights.shape[1] < pupil.sum()  # the compact map reads fewer pixels


def test_single_frame_sources_in_row_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    # Single frames use row blocks small enough for BLAS to keep on one thread; force
    # several blocks on a small grid and compare with the one-product block path.
    import lqgfourier.transforms.edge as edge_module

    pupil = _pupil(24)
    tr = edge_transform(pupil, diameter=2.0, method="biharmonic")
    phase = np.random.default_rng(8).normal(size=(2, 24, 24))
    monkeypatch.setattr(edge_module, "_MATVEC_ELEMENTS", 3 * tr._weights.shape[1] + 1)
    np.testing.assert_allclose(
        tr.edge_sources(phase[1]), tr.edge_sources(phase)[1], rtol=1e-12, atol=1e-9
    )


@pytest.mark.parametrize("method", ["harmonic", "biharmonic", "masked"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_frame_plan_equals_the_block_transform(method: str, dtype: type) -> None:
    # The plan sums the pupil with a dot product where forward() sums the masked pixels:
    # the same sums in another order, so rounding differences only (float32: ~1e-7).
    pupil = _annulus(23)
    tr = edge_transform(pupil, diameter=2.0, method=method, dtype=dtype)
    plan = lf.transforms.FramePlan(tr)
    phase = np.random.default_rng(9).normal(size=(3, *pupil.shape)) * 100.0
    tol = 1e-12 if dtype == np.float64 else 2e-6
    for frame in phase:  # the buffers carry nothing from one frame to the next
        expected = tr.forward(frame, scaled=False)
        got = plan.forward(frame)
        assert got.dtype == expected.dtype
        np.testing.assert_allclose(got, expected, rtol=0, atol=tol * np.abs(expected).max())
        back = plan.inverse(expected)
        assert back.dtype == np.float64 and not np.shares_memory(back, plan.inverse(expected))
        np.testing.assert_array_equal(back, tr.inverse(expected).astype(np.float64))
