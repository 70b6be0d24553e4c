"""Stability margins of every Fourier mode at 48x48: the vectorised map against python-control.

Target (issue 5): margins for all 48 x 48 modes of a fitted PFC in <= 20 s. The PFC is
fitted on ``simulate("single-14")`` (10 000 frames, lag 2; the fit itself is not timed).
The map takes every mode's exact filter from ``PFC.state_space`` (the polynomial transfer
functions lose precision on high-order modes) and finds all crossings on a dense frequency
grid, vectorised over modes; it never calls ``control.stability_margins`` per mode. A
LeakyIntegrator map is timed too, and python-control's ``stability_margins`` on a few
modes, extrapolated to 2304, for the ratio; and the map of a PFC fitted on
``simulate("maunakea")`` (seven layers). ``--quick`` skips the PFC (its fit alone takes
about 20 s) and times the LeakyIntegrator map only.

Run with ``python benchmarks/run.py --only analysis``.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
from _harness import BenchResult, median_time

import lqgfourier as lf


def _control_per_mode(p: lf.Predictor, modes: list[tuple[int, int]]) -> float:
    """Median seconds of control.stability_margins on one mode's loop (real modes only)."""
    import control

    times = []
    for mode in modes:
        loop = lf.closed_loop(p, mode=mode).L
        start = time.perf_counter()
        control.stability_margins(loop)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _summary(values: np.ndarray) -> str:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return "none finite"
    return f"median {np.median(finite):.3f}, min {np.min(finite):.3f}"


def _complex_response(sys: object, z: np.ndarray) -> np.ndarray:
    """H of a SISO system or of the 2x2 real form [[Re, -Im], [Im, Re]] at each z."""
    r = np.array([np.asarray(sys(zz)) for zz in z]).reshape(z.size, -1)  # type: ignore[operator]
    return r[:, 0] + (1j * r[:, 2] if r.shape[1] == 4 else 0.0)


def _state_space_vs_polynomials(pfc: lf.PFC, n_per_order: int = 3) -> str:
    """Max relative error of state_space and transfer_function, per number of AR(1) terms,
    against the filter evaluated directly, ``z G (zI - F)^-1 K`` (numpy, complex), on
    frequencies away from DC (5 to 900 Hz, both signs)."""
    freqs = np.array([-900.0, -300.0, -77.7, -25.0, -5.0, 5.0, 25.0, 77.7, 300.0, 900.0])
    z = np.exp(2j * np.pi * freqs * pfc.dt_)
    index = lf.transforms.mode_index(48)
    by_order: dict[int, list[tuple[int, int]]] = {}
    for l in index:
        for k in index:
            mode = (int(k), int(l))  # the screen's mode
            order = int(pfc._mode_filter(pfc.mode_grid_.to_model(mode))[0].size)
            if len(by_order.setdefault(order, [])) < n_per_order:
                by_order[order].append(mode)
    parts = []
    for order in sorted(by_order):
        worst_ss = worst_tf = 0.0
        for mode in by_order[order]:
            alpha, gain = pfc._mode_filter(pfc.mode_grid_.to_model(mode))
            f = (np.eye(order) - np.outer(gain, np.ones(order))) * alpha
            direct = np.array(
                [zz * (alpha**pfc.lag) @ np.linalg.solve(zz * np.eye(order) - f, gain) for zz in z]
            )
            scale = np.abs(direct)
            ss_err = np.abs(_complex_response(pfc.state_space(mode), z) - direct) / scale
            tf_err = np.abs(_complex_response(pfc.transfer_function(mode), z) - direct) / scale
            worst_ss = max(worst_ss, float(ss_err.max()))
            worst_tf = max(worst_tf, float(tf_err.max()))
        parts.append(f"{order} terms: state space {worst_ss:.0e}, polynomials {worst_tf:.0e}")
    return "; ".join(parts)


def collect(quick: bool) -> list[BenchResult]:
    screens = lf.atmosphere.simulate("single-14", n_frames=12_000, seed=1, progress=False)
    train = screens[:10_000]
    results = []

    leaky = lf.LeakyIntegrator(gain=0.4, lag=2).fit(train)
    leaky_s = median_time(lambda: lf.margin_map(leaky), repeat=3)
    control_s = _control_per_mode(leaky, [(0, 0), (0, -24), (-24, 0), (-24, -24)])
    results.append(
        BenchResult(
            "margin map, LeakyIntegrator, all 48x48 modes",
            leaky_s,
            "s",
            detail=f"median of 3; control.stability_margins: {control_s * 1e3:.2f} ms per mode "
            f"({control_s * 2304 / leaky_s:.1f}x slower over 2304 modes)",
        )
    )
    if quick:
        return results

    pfc = lf.PFC(lag=2, progress=False).fit(train)
    margins = lf.margin_map(pfc)
    pfc_s = median_time(lambda: lf.margin_map(pfc), repeat=3, warmup=0)
    n_modes = margins.stable.size
    results.append(
        BenchResult(
            "margin map, PFC, all 48x48 modes",
            pfc_s,
            "s",
            "<= 20 s",
            pfc_s <= 20.0,
            f"median of 3, state spaces of all {n_modes} modes included; "
            f"{margins.n_unstable} of {n_modes} modes unstable at dm_gain 1 "
            f"(largest closed-loop pole modulus {np.max(margins.spectral_radius):.6f})",
        )
    )
    accuracy = _state_space_vs_polynomials(pfc)
    results.append(
        BenchResult(
            "PFC filter accuracy: state_space and transfer_function against the direct evaluation",
            float("nan"),
            "",
            detail=f"max relative error at 5-900 Hz, 3 modes per number of AR(1) terms: "
            f"{accuracy}",
        )
    )
    results.append(
        BenchResult(
            "PFC gain margin over 48x48 modes (upper, dm_gain 1)",
            float(np.median(margins.gain_margin_upper)),
            "x",
            detail=f"{_summary(margins.gain_margin_upper)}; max "
            f"{np.max(margins.gain_margin_upper):.3f}; lower limit: "
            f"{_summary(margins.gain_margin_lower)}, max {np.max(margins.gain_margin_lower):.3f}",
        )
    )
    results.append(
        BenchResult(
            "PFC phase margin over 48x48 modes",
            float(np.median(margins.phase_margin_deg[np.isfinite(margins.phase_margin_deg)])),
            "deg",
            detail=f"{_summary(margins.phase_margin_deg)}; modulus margin "
            f"{_summary(margins.modulus_margin)}; delay margin (frames) "
            f"{_summary(margins.delay_margin_frames)}",
        )
    )

    # Seven layers: the default filter has up to 14 terms per mode and, below 2/3 of
    # Nyquist, nearly undamped layer terms (poles close to the unit circle).
    screens = lf.atmosphere.simulate("maunakea", n_frames=10_000, seed=1, progress=False)
    pfc = lf.PFC(lag=2, progress=False).fit(screens)
    start = time.perf_counter()
    margins = lf.margin_map(pfc)
    seconds = time.perf_counter() - start
    results.append(
        BenchResult(
            "margin map, PFC on maunakea, all 48x48 modes",
            seconds,
            "s",
            "<= 20 s",
            seconds <= 20.0,
            f"one run; {margins.n_unstable} of {margins.stable.size} modes unstable at "
            f"dm_gain 1 (largest closed-loop pole modulus "
            f"{np.max(margins.spectral_radius):.7f}); upper gain margin "
            f"{_summary(margins.gain_margin_upper)}; phase margin "
            f"{_summary(margins.phase_margin_deg)} deg",
        )
    )
    return results


if __name__ == "__main__":
    for r in collect(quick="--quick" in sys.argv):
        print(r)
