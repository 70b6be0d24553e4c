"""hcipy atmospheres: wind direction, von Karman statistics, presets, cache."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.atmosphere import CacheWarning, Layer, profile, simulate


def _best_shift(a: np.ndarray, b: np.ndarray, max_shift: int) -> tuple[int, int]:
    """Integer (sy, sx) maximising the normalised correlation of b[y, x] with a[y-sy, x-sx]."""
    n = a.shape[0]
    best, arg = -np.inf, (0, 0)
    for sy in range(-max_shift, max_shift + 1):
        for sx in range(-max_shift, max_shift + 1):
            pa = a[max(0, -sy) : n - max(0, sy), max(0, -sx) : n - max(0, sx)]
            pb = b[max(0, sy) : n - max(0, -sy), max(0, sx) : n - max(0, -sx)]
            pa, pb = pa - pa.mean(), pb - pb.mean()
            corr = np.sum(pa * pb) / math.sqrt(np.sum(pa**2) * np.sum(pb**2))
            if corr > best:
                best, arg = corr, (sy, sx)
    return arg


@pytest.mark.parametrize(("vx", "vy"), [(10.0, 0.0), (0.0, 10.0), (-10.0, 5.0), (5.0, -10.0)])
def test_wind_moves_turbulence_towards_plus_velocity(vx: float, vy: float) -> None:
    # docs/conventions.rst: phi(x, y, t + s) = phi(x - vx s, y - vy s, t), x the last axis. With
    # 48 px over 8 m and frames 0.01 s apart, 10 m/s is 0.6 px per frame: 10 frames later
    # the content has moved by (vx, vy) * 0.1 s / (1/6 m) = (6, 6) px per 10 m/s.
    s = simulate([Layer(vx, vy)], n_frames=11, dt=0.01, seed=7, cache=False, progress=False)
    sy, sx = _best_shift(s.phase[0], s.phase[10], max_shift=8)
    assert (sx, sy) == (round(vx * 0.6), round(vy * 0.6))


def test_von_karman_structure_function_limits() -> None:
    # Against direct numerical quadrature of D(r) = 2 int Phi(f) (1 - J0(2 pi f r)) 2 pi f df
    # with the von Karman PSD Phi = 0.023 r0^(-5/3) (f^2 + L0^-2)^(-11/6).
    from scipy.integrate import quad
    from scipy.special import j0

    r0, L0 = 0.15, 25.0
    for r in (0.05, 8 / 48, 1.0):

        def integrand(f: float, r: float = r) -> float:
            psd = 0.023 * r0 ** (-5 / 3) * (f**2 + L0**-2) ** (-11 / 6)
            return psd * (1 - j0(2 * np.pi * f * r)) * 2 * np.pi * f

        numeric = 2 * quad(integrand, 0, np.inf, limit=500)[0] * (500.0 / (2 * np.pi)) ** 2
        closed = lf.atmosphere.von_karman_structure_function(r, r0=r0, L0=L0)
        assert closed / numeric == pytest.approx(1.0, abs=1e-6)
    # Kolmogorov limit r << L0: 6.88 (r / r0)^(5/3) rad^2 (Fried 1965); at r / L0 = 1e-4 the
    # outer-scale correction is a few percent (~1.5 (r / L0)^(1/3) = 7 %, falling with r).
    kolmogorov = 6.88 * (0.01 / r0) ** (5 / 3) * (500.0 / (2 * np.pi)) ** 2
    vk = lf.atmosphere.von_karman_structure_function(0.01, r0=r0, L0=100.0)
    assert 0.90 < vk / kolmogorov < 1.0
    # Saturation at r >> L0: D -> 2 sigma^2 with sigma^2 = 0.0863 (L0 / r0)^(5/3) rad^2
    # (the von Karman phase variance, e.g. Conan 2000).
    L0 = 2.0
    sat = 2 * 0.0863 * (L0 / r0) ** (5 / 3) * (500.0 / (2 * np.pi)) ** 2
    vk_far = lf.atmosphere.von_karman_structure_function(200.0, r0=r0, L0=L0)
    assert vk_far / sat == pytest.approx(1.0, abs=0.02)
    assert lf.atmosphere.von_karman_structure_function(0.0) == 0.0


@pytest.mark.slow
def test_structure_function_matches_von_karman() -> None:
    # A fast layer (0.4 m per frame) gives ~40 independent 8 m screens in 800 frames. Over
    # four seeds the run-to-run scatter of D(r) measured here was 2-5 % (r <= 1.3 m) for
    # 400 frames, and the means agreed with von Karman within 1-3 %; 10 % is > 3 sigma
    # for 800 frames and still catches any error in r0, the Cn2 scaling or the nm units
    # (each off by tens of percent or factors).
    r0, L0 = 0.15, 25.0
    s = simulate(
        [Layer(40.0, 0.0)],
        n_frames=800,
        dt=0.01,
        seed=11,
        cache=False,
        progress=False,
        r0=r0,
        L0=L0,
        dtype=np.float64,
    )
    for d in (2, 4, 8):
        r = d * s.pixel_scale_m
        expected = lf.atmosphere.von_karman_structure_function(r, r0=r0, L0=L0)
        dx = np.mean((s.phase[:, :, d:] - s.phase[:, :, :-d]) ** 2)
        dy = np.mean((s.phase[:, d:, :] - s.phase[:, :-d, :]) ** 2)
        assert dx / expected == pytest.approx(1.0, abs=0.10), (d, dx / expected)
        assert dy / expected == pytest.approx(1.0, abs=0.10), (d, dy / expected)


def test_two_layers_split_r0_by_weight() -> None:
    # Weights (1, 3) of one r0: the structure functions add, so the total over both layers
    # matches one layer of the same r0 (Kolmogorov-type scaling D ~ Cn2). Compared to a
    # single-layer run of the same length within the same 10 % band as above.
    kw = {"n_frames": 400, "dt": 0.01, "cache": False, "progress": False, "dtype": np.float64}
    one = simulate([Layer(40.0, 0.0)], seed=1, **kw)
    two = simulate(
        [Layer(40.0, 0.0, cn2_weight=1.0), Layer(0.0, -40.0, cn2_weight=3.0)], seed=2, **kw
    )
    d = 4
    d_one = np.mean((one.phase[:, :, d:] - one.phase[:, :, :-d]) ** 2)
    d_two = np.mean((two.phase[:, :, d:] - two.phase[:, :, :-d]) ** 2)
    assert d_two / d_one == pytest.approx(1.0, abs=0.12)


def test_presets_and_defaults() -> None:
    assert profile("single-7") == (Layer(2.13, 6.67),)
    assert profile("single-14") == (Layer(2.0, 13.5),)
    mk = profile("maunakea", seed=3)
    assert [round(layer.speed, 3) for layer in mk] == [6.7, 13.9, 20.8, 29.0, 29.0, 29.0, 29.0]
    assert [layer.height_m for layer in mk] == [0, 2100, 4100, 6500, 9000, 12000, 14800]
    assert [layer.cn2_weight for layer in mk] == [0.369, 0.219, 0.127, 0.101, 0.046, 0.111, 0.027]
    assert profile("maunakea", seed=3) == mk and profile("maunakea", seed=4) != mk

    s = simulate("single-7", n_frames=3, seed=0, cache=False, progress=False)
    assert s.phase.shape == (3, 48, 48) and s.phase.dtype == np.float32
    assert s.dt == 5e-4 and s.diameter == 8.0
    np.testing.assert_array_equal(s.pupil, lf.circular_mask(48, 8.0, grid_diameter_m=8.0))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"profile": "single-21"}, "unknown atmosphere profile 'single-21'"),
        ({"profile": []}, "non-empty sequence of lf.atmosphere.Layer"),
        ({"L0": math.inf}, "L0 must be a finite outer scale"),
        ({"n_frames": 0}, "n_frames must be >= 1"),
        ({"r0": -0.1}, "r0 must be > 0"),
        ({"dtype": np.int16}, "dtype must be float32 or float64"),
    ],
)
def test_bad_parameters(kwargs: dict, message: str) -> None:
    args = {"profile": "single-14", "n_frames": 2, "cache": False, "progress": False} | kwargs
    with pytest.raises(ValueError, match=message):
        simulate(**args)


def test_layer_validation() -> None:
    with pytest.raises(ValueError, match="Layer vx must be finite"):
        Layer(math.nan, 0.0)
    with pytest.raises(ValueError, match="cn2_weight must be > 0"):
        Layer(1.0, 0.0, cn2_weight=0.0)


def test_cache_reuse_prefix_and_corruption(tmp_path) -> None:
    kw = {"n": 16, "diameter": 2.0, "seed": 5, "cache": tmp_path, "progress": False}
    first = simulate("single-14", n_frames=40, **kw)
    files = sorted(tmp_path.glob("*.npy"))
    assert len(files) == 1
    # Served from the file (a read-only map), not a copy in RAM.
    assert not first.phase.flags.owndata and not first.phase.flags.writeable
    again = simulate("single-14", n_frames=40, **kw)
    np.testing.assert_array_equal(again.phase, first.phase)
    # A shorter request is served from the longer cached run (same seed, same frames).
    short = simulate("single-14", n_frames=10, **kw)
    np.testing.assert_array_equal(short.phase, first.phase[:10])
    assert len(list(tmp_path.glob("*.npy"))) == 1
    # The cached frames equal an uncached run of the same seed.
    fresh = simulate("single-14", n_frames=40, **(kw | {"cache": False}))
    np.testing.assert_array_equal(fresh.phase, first.phase)
    # Another seed, another file and other frames.
    other = simulate("single-14", n_frames=40, **(kw | {"seed": 6}))
    assert not np.allclose(other.phase, first.phase)

    # Corrupt the cached frames in place: detected by the checksum, regenerated with a
    # warning, never served.
    path = files[0]
    del first, again, short
    raw = bytearray(path.read_bytes())
    raw[-8:] = b"\x00" * 8
    path.write_bytes(bytes(raw))
    with pytest.warns(CacheWarning, match="corrupt screen cache"):
        regenerated = simulate("single-14", n_frames=40, **kw)
    np.testing.assert_array_equal(regenerated.phase, fresh.phase)
    # Truncation is detected too.
    del regenerated
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.warns(CacheWarning):
        simulate("single-14", n_frames=40, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate("single-14", n_frames=40, **kw)  # healthy again: no warning


def test_longer_request_regenerates(tmp_path) -> None:
    kw = {"n": 16, "diameter": 2.0, "seed": 5, "cache": tmp_path, "progress": False}
    short = np.array(simulate("single-7", n_frames=10, **kw).phase)
    long = simulate("single-7", n_frames=30, **kw)
    np.testing.assert_array_equal(long.phase[:10], short)
    assert simulate("single-7", n_frames=30, **kw).n_frames == 30


def _simulate_in_child(folder: str) -> bytes:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a CacheWarning here means a torn read
        s = simulate(
            "single-14", n_frames=300, n=16, diameter=2.0, seed=8, cache=folder, progress=False
        )
        return np.asarray(s.phase).tobytes()


def test_concurrent_processes_share_one_cache_entry(tmp_path) -> None:
    import concurrent.futures
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=context) as pool:
        outputs = list(pool.map(_simulate_in_child, [str(tmp_path)] * 4))
    assert len(set(outputs)) == 1
    assert len(list(tmp_path.glob("*.npy"))) == 1 and len(list(tmp_path.glob("*.json"))) == 1
