"""PSDs, AR(1) peak fits and wind identification at 48x48 (issue 3, items 1-4).

Times (medians of repeats) of the Welch PSDs and the per-mode AR(1) fits on 10 000
frames, for the Hermitian half of the modes (what PFC fits: real screens give
``c[-k, -l] = conj(c[k, l])``, so the other half is the exact mirror) and for all 2304;
the wind identification; and the issue's accuracy targets on the study's atmospheres:
single-layer velocity within 0.2 m/s, >= 95 % of the resolvable modes with a fitted peak
within 2 Hz of the expected one (study: 1909 and 1989 of 2304), and the seven Maunakea
layers. The coefficients are the plain masked FFT of the pupil.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from _harness import BenchResult, median_time

import lqgfourier as lf


def _coeffs(screens: lf.Screens, cells: np.ndarray) -> np.ndarray:
    n = screens.n
    return np.concatenate(
        [
            lf.transforms.decompose(screens.phase[t : t + 2000], screens.pupil).reshape(-1, n * n)[
                :, cells
            ]
            for t in range(0, screens.n_frames, 2000)
        ]
    )


def _modes(n: int, cells: np.ndarray) -> list[tuple[int, int]]:
    kk, ll = lf.transforms.mode_grid(n)
    return list(zip(kk.ravel()[cells].tolist(), ll.ravel()[cells].tolist(), strict=True))


def _accuracy(profile: str, n_frames: int) -> list[BenchResult]:
    screens = lf.atmosphere.simulate(profile, n_frames=n_frames, seed=1, progress=False)
    n = screens.n
    half = np.flatnonzero(lf.transforms.hermitian_half(n).ravel())
    psd = lf.pfc.mode_psd(_coeffs(screens, half), dt=screens.dt)
    fit = lf.pfc.fit_peaks(psd, modes=_modes(n, half))
    layers = lf.pfc.identify_layers(fit, diameter=screens.diameter, n=n)
    truth = lf.atmosphere.profile(profile, seed=1)
    errors = []
    for t in truth:
        best = min(layers, key=lambda la: math.hypot(la.vx - t.vx, la.vy - t.vy), default=None)
        errors.append(math.inf if best is None else math.hypot(best.vx - t.vx, best.vy - t.vy))
    detail = f"{n_frames} frames, seed 1, {len(layers)} layers found"
    out = []
    if len(truth) == 1:
        out.append(
            BenchResult(
                f"{profile}: velocity error",
                errors[0],
                "m/s",
                target="<= 0.2 m/s",
                passed=errors[0] <= 0.2,
                detail=f"{detail}; found ({layers[0].vx:.2f}, {layers[0].vy:.2f}), true "
                f"({truth[0].vx}, {truth[0].vy})"
                if layers
                else detail,
            )
        )
        full = lf.pfc.mirror_peaks(fit, n)
        (row,) = lf.pfc.peak_identification(full, truth, diameter=screens.diameter).rows
        (strong,) = lf.pfc.peak_identification(
            full, truth, diameter=screens.diameter, criterion="strongest"
        ).rows
        study = {"single-7": 1909, "single-14": 1989}[profile]
        out.append(
            BenchResult(
                f"{profile}: resolvable modes with a peak within 2 Hz",
                100 * row.fraction_resolvable,
                "%",
                target=">= 95 %",
                passed=row.fraction_resolvable >= 0.95,
                detail=f"{row.n_found_resolvable} / {row.n_resolvable} resolvable (>= "
                f"{fit.resolution_hz:.2f} Hz from DC); {row.n_found} / {row.n_modes} in all "
                f"(study: {study} / 2304); strongest peak only: {strong.n_found_resolvable} / "
                f"{strong.n_resolvable}",
            )
        )
    else:
        found = sum(e < 0.3 for e in errors)
        out.append(
            BenchResult(
                f"{profile}: layers found within 0.3 m/s",
                found,
                f"of {len(truth)}",
                detail=f"{detail}; errors (m/s) "
                + ", ".join(f"{e:.2f}" for e in errors)
                + " for speeds "
                + ", ".join(f"{t.speed:.1f}" for t in truth),
            )
        )
    return out


def collect(quick: bool) -> list[BenchResult]:
    n_frames = 4096 if quick else 10_000
    repeat = 1 if quick else 3
    screens = lf.atmosphere.simulate("single-14", n_frames=n_frames, seed=1, progress=False)
    n = screens.n
    half = np.flatnonzero(lf.transforms.hermitian_half(n).ravel())
    every = np.arange(n * n)
    results = []
    for name, cells in [("Hermitian half", half), ("all modes", every)]:
        coeffs = _coeffs(screens, cells)
        modes = _modes(n, cells)
        psd_s = median_time(lambda c=coeffs: lf.pfc.mode_psd(c, dt=screens.dt), repeat=repeat)
        psd = lf.pfc.mode_psd(coeffs, dt=screens.dt)
        fit_s = median_time(lambda p=psd, m=modes: lf.pfc.fit_peaks(p, modes=m), repeat=repeat)
        fit = lf.pfc.fit_peaks(psd, modes=modes)
        detail = f"{cells.size} modes, {n_frames} frames, nperseg 1024, median of {repeat}"
        results.append(BenchResult(f"Welch PSDs, {name}", psd_s, "s", detail=detail))
        results.append(
            BenchResult(
                f"AR(1) peak fits, {name} (default refine='batch')",
                fit_s,
                "s",
                detail=f"{detail}; {fit.summary.n_candidates} candidates, "
                f"{fit.summary.n_peaks} peaks",
            )
        )
        if cells is half:
            polish_s = median_time(
                lambda p=psd, m=modes: lf.pfc.fit_peaks(p, modes=m, refine="curve_fit"),
                repeat=repeat,
            )
            results.append(
                BenchResult(
                    f"AR(1) peak fits, {name}, refine='curve_fit' (curve_fit on every peak)",
                    polish_s,
                    "s",
                    detail=f"{detail}; the same optimum as the default refine='batch'",
                )
            )
            clock = time.perf_counter()
            lf.pfc.identify_layers(fit, diameter=screens.diameter, n=n)
            results.append(
                BenchResult(
                    "wind identification (Hough vote + refinement), Hermitian half",
                    time.perf_counter() - clock,
                    "s",
                    detail=f"{fit.summary.n_peaks} peaks",
                )
            )
            total = psd_s + fit_s
            results.append(
                BenchResult(
                    "PSDs + fits, Hermitian half (PFC's share of the 30 s fit budget)",
                    total,
                    "s",
                    target="<= 10 s",
                    passed=total <= 10.0,
                    detail="the full PFC fit (with the transform and the DAREs) must take "
                    "<= 30 s; that is benchmarked with lf.PFC",
                )
            )
    profiles = ["single-14"] if quick else ["single-14", "single-7", "maunakea"]
    for profile in profiles:
        results += _accuracy(profile, n_frames)
    return results


if __name__ == "__main__":
    for r in collect(quick="--quick" in sys.argv):
        print(r)
