"""The realistic battle's report: ratios over time, the bounds, the supervisor's switches.

:func:`write_realistic_report` turns a :class:`~lqgfourier.experiments.RealisticResult`
into ``DIR/report.md`` (PNG figures beside it), a self-contained ``DIR/report.html`` and
``DIR/realistic.json`` (the rows, the switches, sizes, times, commit and versions).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import io as lfio
from ..experiments.realistic import RealisticResult
from ..plotting.figures import use_noninteractive_backend
from ..plotting.realistic import plot_bound_bars, plot_running_ratio
from .battle_report import _run_record
from .report import Report, ReportPaths

__all__ = ["write_realistic_report"]


def _switches_text(result: RealisticResult) -> str:
    lines = []
    for name, o in result.outcomes.items():
        d = o.decisions
        if d is None:
            lines.append(f"- {name}: no adaptive predictor, no supervisor.")
            continue
        moves = ", ".join(
            f"{frame} ({'to the integrator' if back else 'back to ' + str(o.supervised_of)})"
            for frame, back in zip(d.switch_frames.tolist(), d.to_fallback.tolist(), strict=True)
        )
        lines.append(
            f"- {name}: supervising **{o.supervised_of}** (of the adaptive predictors fitted "
            f"on all but the last {result.sizes.n_select} training frames, the one that "
            f"predicted those best); switches at test frames "
            f"{moves or 'none'}; the integrator was in control on "
            f"{100 * d.fallback_fraction:.1f} % of the frames."
        )
    return "\n".join(lines)


def write_realistic_report(
    result: RealisticResult,
    out_dir: str | Path,
    *,
    command: Sequence[str] | None = None,
) -> ReportPaths:
    """Write the realistic battle's report to ``out_dir``.

    Parameters
    ----------
    result : RealisticResult
        From :func:`lqgfourier.experiments.run_realistic`.
    out_dir : str or path
        Report folder (created).
    command : sequence of str, optional
        The command line, recorded so the run can be repeated.

    Returns
    -------
    ReportPaths
    """
    use_noninteractive_backend()
    out = Path(out_dir)
    sizes = result.sizes
    report = Report("The realistic battle: boiling, WFS noise and a wind change", out_dir=out)
    report.add_text(
        f"Preset **{sizes.name}**: {sizes.note}. Lag {result.lag} frames; residual RMS "
        f"against the noiseless truth over the inner {sizes.eval_diameter_m:.2f} m of the "
        f"{sizes.diameter_m:.2f} m pupil (piston removed); every predictor sees only the "
        f"noisy measurements ({sizes.noise_nm:g} nm per pixel). The wind turns by "
        f"{sizes.turn_deg:g} degrees at test frame {sizes.change_frame} "
        f"({sizes.change_frame * 5e-4:g} s). Total time {result.seconds / 60:.1f} min "
        f"({result.cpu_seconds / 60:.1f} min CPU)."
    )
    if result.missing:
        report.add_text(
            "Left out (their class does not take the options yet): "
            + ", ".join(f"`{label}`" for label in result.missing)
            + "."
        )
    report.add_heading("Ratios to the integrator, and the per-mode bound", level=2)
    report.add_table(
        result.table(),
        caption=(
            "Ratio of mean residual RMS to the integrator's: before the change, and from "
            "2 s after it to the end; the worst window over the test frames. The last two "
            "columns put each predictor's modal RMS (over the pupil pixels, piston "
            "included) beside the per-mode prediction bound (`lf.mode_prediction_bound` "
            "of the noiseless truth of that segment at the same lag): the floor of any "
            "predictor of each mode from its own noiseless past. Noise only raises the "
            "achievable error; predictors that combine modes (EOF, PFC's edge handling) "
            "are not bound by it."
        ),
    )
    errors = [
        f"- {name} / {label}: {text}"
        for name, o in result.outcomes.items()
        for label, text in o.errors.items()
    ]
    if errors:
        report.add_text("Predictors that failed:\n\n" + "\n".join(errors))

    report.add_heading("The running ratio versus time", level=2)
    for name, o in result.outcomes.items():
        d = o.decisions
        ax = plot_running_ratio(
            o.ratios,
            dt=o.result.dt,
            change_s=sizes.change_frame * o.result.dt,
            switch_frames=() if d is None else d.switch_frames.tolist(),
            to_fallback=() if d is None else d.to_fallback.tolist(),
            window=sizes.window,
            title=f"{name}: running ratio to the integrator",
        )
        report.add_figure(
            ax.figure,
            f"ratio-{name}",
            caption=f"{name}: mean RMS over the integrator's over the {sizes.window} "
            "frames ending at each time; dashed: the wind change; ticks: the supervisor's "
            "switches.",
        )
    report.add_heading("The supervisor's switches", level=2)
    report.add_text(_switches_text(result))

    report.add_heading("Each predictor beside the per-mode bound", level=2)
    for name, o in result.outcomes.items():
        ax = plot_bound_bars(
            o.modal_rms,
            {key: bound.rms_nm for key, bound in o.bounds.items()},
            title=f"{name}: modal RMS and the per-mode bound, before and after the change",
        )
        report.add_figure(ax.figure, f"bound-{name}", caption=f"{name}.")

    setup: dict[str, Any] = {
        "preset": dataclasses.asdict(sizes),
        "atmospheres": list(result.outcomes),
        "lag": result.lag,
        "seed": result.seed,
        "missing_predictors": list(result.missing),
        "predictors": {
            name: o.result.info.get("predictors", {}) for name, o in result.outcomes.items()
        },
    }
    json_path = lfio.atomic_write_json(
        out / "realistic.json",
        {
            "kind": "realistic-battle",
            **setup,
            "wall_time_s": result.seconds,
            "cpu_time_s": result.cpu_seconds,
            **_run_record(command),
            "supervisor": {
                name: {
                    "supervised": o.supervised_of,
                    **({} if o.decisions is None else o.decisions.summary()),
                }
                for name, o in result.outcomes.items()
            },
            "rows": result.rows(),
        },
    )
    report.add_file(json_path, caption="The rows, switches, sizes, times and versions (JSON).")
    report.add_parameters(
        {**setup, "fit_cpu_s": {n: o.fit_seconds for n, o in result.outcomes.items()}},
        command=command,
    )
    return report.write()
