"""PFC benchmarks: prediction targets, fit time, replay and step speed, fast path vs filterpy.

Targets (issue 3), at 48 x 48, lag 2, inner 7 m, 10 000 training frames:

- PFC RMS <= 0.30x the quasi-integrator on ``simulate("single-14")`` and ``("single-7")``,
  <= 0.40x on ``"maunakea"``;
- full fit (transform, PSDs, peak fits, wind layers, DAREs) <= 30 s;
- batched replay >= 20 000 frames/s on the plain masked FFT, >= 5 000 frames/s with the
  default edge handling (the transform of every frame counted);
- ``step`` <= 500 us per frame with edge handling;
- the batched filter >= 100x faster than filterpy looped over modes (same run).

Also reported: each profile with ``layer_cutoff=0`` (the per-mode PSD fits and DC term on
every mode, the model before the layer-only model of the low-order modes), and the
issue's oracle experiment (rotate every coefficient by the exact wind phase) on the masked
FFT and with the padded harmonic extension.

Run with ``python benchmarks/run.py --only pfc`` (``--quick`` for a smoke test).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from _harness import BenchResult, median_time

import lqgfourier as lf
from lqgfourier import kalman
from lqgfourier.transforms import edge_transform

SEED = 1


def _data(profile: str, n_train: int, n_test: int) -> tuple[lf.Screens, lf.Screens]:
    screens = lf.atmosphere.simulate(profile, n_frames=n_train + n_test, seed=SEED, progress=False)
    return screens[:n_train], screens[n_train:]


def _ratio(p: lf.PFC, train: lf.Screens, test: lf.Screens) -> float:
    res = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train), "pfc": p},
        test,
        eval_mask=test.inner_mask(7.0),
    )
    return float(res["pfc"].ratio)


def _oracle(test: lf.Screens, velocity: tuple[float, float]) -> dict[str, float]:
    """The issue's oracle: every coefficient rotated by the exact wind phase over lag 2."""
    lag, (vx, vy) = 2, velocity
    phase = np.asarray(test.phase[:1000], dtype=float)
    inner = test.inner_mask(7.0)
    baseline = lf.residual_rms(phase[lag:] - phase[:-lag], inner).mean()
    out = {}
    for method in ("masked", "harmonic"):
        tr = edge_transform(test.pupil, diameter=test.diameter, method=method)
        k, l = tr.mode_indices()
        rotation = np.exp(-2j * np.pi * (k * vx + l * vy) * lag * test.dt / tr.grid_diameter_m)
        pred = tr.inverse(tr.forward(phase[:-lag]) * rotation)
        out[method] = float(lf.residual_rms(phase[lag:] - pred, inner).mean() / baseline)
    return out


def _fast_vs_filterpy(p: lf.PFC, n_frames: int, n_ref_modes: int) -> tuple[float, float, float]:
    """Seconds per mode-frame of filterpy (a few modes) and of the bank (all modes)."""
    bank = p.bank_
    rng = np.random.default_rng(0)
    y = rng.normal(size=(n_frames, bank.n_modes)) + 1j * rng.normal(size=(n_frames, bank.n_modes))
    cells = np.linspace(0, bank.n_modes - 1, n_ref_modes).astype(int)
    models = []
    for cell in cells:
        keep = (bank.alpha[cell] != 0) | (bank.gain[cell] != 0)
        alpha = bank.alpha[cell, keep]
        # Any valid model of the mode's size: filterpy's cost depends only on the size.
        models.append(
            lf.kalman.reduced_model(lf.kalman.layer_model(alpha, np.ones(alpha.size), dt=p.dt_))
        )
    start = time.perf_counter()
    for model, cell in zip(models, cells, strict=True):
        kalman.filterpy_predict(model, y[:, cell])
    t_ref = (time.perf_counter() - start) / (n_frames * n_ref_modes)
    t_fast = median_time(lambda: bank.run(y), repeat=3) / (n_frames * bank.n_modes)
    return t_ref, t_fast, t_ref / t_fast


def collect(quick: bool) -> list[BenchResult]:
    n_train, n_test = (3000, 1000) if quick else (10_000, 4000)
    nperseg = 512 if quick else 1024
    repeat = 1 if quick else 3
    results: list[BenchResult] = []

    # -- prediction targets and fit time ---------------------------------------------------
    fitted: dict[str, lf.PFC] = {}
    for profile, target in (("single-14", 0.30), ("single-7", 0.30), ("maunakea", 0.40)):
        train, test = _data(profile, n_train, n_test)
        p = lf.PFC(lag=2, nperseg=nperseg, progress=False).fit(train)
        ratio = _ratio(p, train, test)
        layers = ", ".join(f"({layer.vx:.2f}, {layer.vy:.2f})" for layer in p.layers_[:3])
        results.append(
            BenchResult(
                f"PFC / integrator RMS, {profile}",
                ratio,
                "x",
                f"<= {target:.2f}",
                ratio <= target,
                f"{n_train} train, {n_test} test frames, lag 2, inner 7 m, edge=harmonic; "
                f"layers {layers}; {p.fit_summary_}",
            )
        )
        # The filter model of the previous default: the PSD fits (and the DC term) on
        # every mode, no layer-only model below 2/3 of Nyquist.
        fits_only = lf.PFC(lag=2, nperseg=nperseg, layer_cutoff=0.0, progress=False).fit(train)
        results.append(
            BenchResult(
                f"PFC / integrator RMS, {profile}, PSD fits on every mode (layer_cutoff=0)",
                _ratio(fits_only, train, test),
                "x",
                detail="same data; the default instead puts the modes below the cutoff that "
                f"layer_cutoff='auto' chose ({p.layer_cutoff_:.3g} of Nyquist) on the "
                "layer-only model",
            )
        )
        if profile == "single-14":
            fitted["harmonic"] = p
            masked = lf.PFC(lag=2, nperseg=nperseg, edge="masked", progress=False).fit(train)
            fitted["masked"] = masked
            results.append(
                BenchResult(
                    "PFC / integrator RMS, single-14, plain masked FFT",
                    _ratio(masked, train, test),
                    "x",
                    detail="edge='masked' for comparison with the default edge handling",
                )
            )
            oracle = _oracle(test, (2.0, 13.5))
            for method, value in oracle.items():
                results.append(
                    BenchResult(
                        f"exact-wind oracle / integrator RMS, single-14, {method}",
                        value,
                        "x",
                        detail="issue 3 (hcipy): masked 0.45x, padded harmonic 0.22x",
                    )
                )
            times = []
            for _ in range(repeat):
                start = time.perf_counter()
                lf.PFC(lag=2, nperseg=nperseg, progress=False).fit(train)
                times.append(time.perf_counter() - start)
            fit_s = statistics.median(times)
            stages = ", ".join(f"{k} {v:.1f} s" for k, v in p.fit_summary_.timings_s.items())
            results.append(
                BenchResult(
                    f"PFC full fit, single-14, {n_train} frames 48x48 (harmonic, 96x96 modes)",
                    fit_s,
                    "s",
                    "<= 30 s",
                    fit_s <= 30.0,
                    f"median of {repeat}; stages of one fit: {stages}",
                )
            )

    # -- replay and step speed ------------------------------------------------------------
    _, test = _data("single-14", n_train, n_test)
    for edge, target in (("masked", 20_000), ("harmonic", 5_000)):
        p = fitted[edge]
        seconds = median_time(lambda p=p: p.predict(test), repeat=5)
        fps = test.n_frames / seconds
        results.append(
            BenchResult(
                f"batched replay (predict), {edge}",
                fps,
                "frames/s",
                f">= {target}",
                fps >= target,
                f"{test.n_frames} frames, transform + filter + inverse, median of 5; "
                f"{p.bank_.n_modes} cells, {p.bank_._rec_row.size} recursive states",
            )
        )
    frames = np.asarray(test.phase[:300])
    for edge in ("harmonic", "masked"):
        p = fitted[edge]

        def steps(p: lf.PFC = p) -> None:
            for frame in frames:
                p.step(frame)

        per_frame = median_time(steps, repeat=5) / frames.shape[0] * 1e6
        results.append(
            BenchResult(
                f"step, {edge}",
                per_frame,
                "us/frame",
                "<= 500" if edge == "harmonic" else "",
                per_frame <= 500 if edge == "harmonic" else None,
                "one 48x48 frame in, one predicted frame out; median of 5 x 300 steps",
            )
        )

    # -- fast path against filterpy ---------------------------------------------------------
    t_ref, t_fast, speedup = _fast_vs_filterpy(
        fitted["harmonic"], 200 if quick else 1000, 8 if quick else 32
    )
    results.append(
        BenchResult(
            "batched filter vs filterpy looped over modes",
            speedup,
            "x",
            ">= 100",
            speedup >= 100,
            f"filterpy {t_ref * 1e6:.2f} us per mode-frame (real form, a subset of modes), "
            f"batched complex128 {t_fast * 1e9:.1f} ns per mode-frame "
            f"({fitted['harmonic'].bank_.n_modes} modes at once), same run",
        )
    )
    return results


if __name__ == "__main__":
    import sys

    for r in collect(quick="--quick" in sys.argv):
        print(f"{r.name}: {r.value:.4g} {r.unit} (target {r.target or '-'}, met {r.passed})")
        print(f"    {r.detail}")
