"""Boiling and non-stationary screens: time per frame of simulate_boiling, against hcipy."""

from __future__ import annotations

import statistics
import sys
import time

from _harness import BenchResult, median_time

import lqgfourier as lf

# "A few hundred microseconds per frame or better" for 48 x 48 screens (issue 13's
# generator, one layer on the default 2x grid).
TARGET_US = 300.0


def _per_frame_us(profile, n_frames: int, **options) -> float:
    def run() -> None:
        lf.atmosphere.simulate_boiling(profile, n_frames=n_frames, seed=1, **options)

    return 1e6 * median_time(run, repeat=3, warmup=1) / n_frames


def collect(quick: bool) -> list[BenchResult]:
    n = 500 if quick else 4000
    detail = f"median of 3 runs of {n} frames after one warm-up, 48x48, float32, in RAM"
    results = []
    cases = [
        ("single-14-boiling", {}, "pad_factor 2 (96x96 grid)"),
        ("single-14", {}, "frozen flow, pad_factor 2"),
        ("single-14-boiling", {"pad_factor": 1.0}, "pad_factor 1 (periodic, exact model)"),
        ("maunakea-boiling", {}, "7 layers, pad_factor 2"),
        ("single-14-wind-change", {}, "frozen, 150 deg turn at mid-run, pad_factor 2"),
    ]
    timings = {}
    for profile, options, what in cases:
        us = _per_frame_us(profile, n, **options)
        timings[(profile, tuple(options.items()))] = us
        target = (profile, options) == ("single-14-boiling", {})
        results.append(
            BenchResult(
                f"simulate_boiling {profile}, {what}",
                us,
                "us/frame",
                target=f"<= {TARGET_US:g} us/frame" if target else "",
                passed=us <= TARGET_US if target else None,
                detail=detail,
            )
        )

    # CPU time of this process for the target case: one layer runs on one thread (numpy's
    # generator and FFTs), so this is what an idle core would take, whatever the load.
    def cpu_run() -> None:
        lf.atmosphere.simulate_boiling("single-14-boiling", n_frames=n, seed=1)

    cpu_run()
    cpu = []
    for _ in range(3):
        start = time.process_time()
        cpu_run()
        cpu.append(time.process_time() - start)
    results.append(
        BenchResult(
            "simulate_boiling single-14-boiling, pad_factor 2, CPU time",
            1e6 * statistics.median(cpu) / n,
            "us/frame",
            detail=f"process CPU time, median of 3 runs of {n} frames after one warm-up",
        )
    )

    # The same frozen-flow atmosphere from hcipy, in the same run: the ratio is what the
    # shared machine lets us compare.
    n_hcipy = 200 if quick else 1000

    def hcipy_run() -> None:
        lf.atmosphere.simulate("single-14", n_frames=n_hcipy, seed=1, cache=False, progress=False)

    hcipy_us = 1e6 * median_time(hcipy_run, repeat=3, warmup=0) / n_hcipy
    results.append(
        BenchResult(
            "hcipy frozen flow over simulate_boiling frozen flow, single-14",
            hcipy_us / timings[("single-14", ())],
            "x",
            detail=f"hcipy {hcipy_us:.0f} us/frame (median of 3 runs of {n_hcipy} frames, no "
            f"cache) against {timings[('single-14', ())]:.0f} us/frame",
        )
    )
    return results


if __name__ == "__main__":
    for r in collect(quick="--quick" in sys.argv):
        print(r)
