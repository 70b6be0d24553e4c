"""The battle's report: the study's table beside ours, figures, movie, parameters.

:func:`write_battle_report` turns a :class:`~lqgfourier.experiments.BattleResult` into
``DIR/report.md`` (figures as PNG files beside it) and a self-contained
``DIR/report.html``, plus ``DIR/battle.csv`` (one row per atmosphere and predictor) and
``DIR/battle.json`` (the rows, sizes, wall time, commit and versions, machine-readable);
:func:`write_telemetry_report` likewise writes ``DIR/telemetry.json``. Everything here
draws or writes; the numbers come from :func:`lqgfourier.experiments.run_battle`.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import io
import math
import os
import platform
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as lfio
from ..analysis.responses import frequency_response
from ..core.metrics import strehl
from ..experiments.battle import AtmosphereOutcome, BattleResult
from ..experiments.study import STUDY_CODE_FACTS, STUDY_CODE_PROVENANCE, STUDY_RESULTS
from ..pfc.peak_fitting import fit_peaks
from ..pfc.psd import mode_psd
from ..plotting.battle import bode_figure, psd_panels
from ..plotting.figures import use_noninteractive_backend
from ..plotting.selection import plot_eof_ranks, plot_eof_selection
from ..predictors.eof import EOF
from ..predictors.pfc import PFC
from ..transforms.fourier import fourier_modes, wind_frequency_hz
from .provenance import package_versions, source_commit
from .report import Report, ReportPaths

__all__ = ["PSD_MODES", "REJECTION_MODE", "write_battle_report", "write_telemetry_report"]


PSD_MODES = ((-19, -15), (-22, -21))


"""The study's Figure 1 modes: single layer, and multi-layer."""


REJECTION_MODE = (-19, -15)


"""Mode of the rejection figure (the study's Figure 1 single-layer mode)."""


def _explain_integrator(result: BattleResult) -> str:
    """Why our quasi-integrator differs from the study's, with the numbers of this run."""
    from ..atmosphere.structure import von_karman_structure_function

    pixel = 8.0 / 48
    step_rms = von_karman_structure_function(pixel) ** 0.5
    lines = []
    for name, outcome in result.outcomes.items():
        study = STUDY_RESULTS.get(name, {}).get("integrator")
        if study is None or "integrator" not in outcome.result.rms_nm:
            continue
        ours = outcome.result["integrator"].mean_nm
        verdict = "within" if abs(ours - study[0]) <= study[1] else "outside"
        line = (
            f"- {name}: {ours:.2f} nm here against the study's {study[0]:g} +/- "
            f"{study[1]:g} nm ({verdict} its +/-; study / ours = {study[0] / ours:.2f})"
        )
        if len(outcome.layers) == 1:
            shift = outcome.layers[0].speed * result.lag * outcome.test.dt
            estimate = shift / pixel * step_rms
            line += (
                f"; the bilinear-interpolation estimate (shift {1e3 * shift:.1f} mm = "
                f"{shift / pixel:.3f} px) x {step_rms:.0f} nm = {estimate:.2f} nm."
            )
        else:
            # The study's Cn2 table sums to r0 = 8 cm; the residual scales as
            # r0^(-5/6).
            scaled = ours * (0.15 / 0.08) ** (5 / 6)
            line += (
                f"; scaled from r0 = 15 cm to the 8 cm its Cn2 table sums to, "
                f"x (15/8)^(5/6): {scaled:.2f} nm."
            )
        lines.append(line)
    if not lines:
        return ""
    return "\n".join(
        [
            "The quasi-integrator's residual is the wavefront change over `lag * dt`. With "
            "hcipy's screens it follows from the screen statistics alone: a layer moves "
            "`v lag dt` (a fraction of a 1/6 m pixel), hcipy interpolates bilinearly "
            "between pixels, so the residual is that fraction times the difference of "
            f"neighbouring pixels, whose RMS is `sqrt(D(1/6 m))` = {step_rms:.0f} nm for von "
            "Karman turbulence with r0 = 15 cm at 500 nm and L0 = 25 m "
            "(`lf.atmosphere.von_karman_structure_function`).",
            "",
            *lines,
            "",
            "For the single layers the study's values are a constant fraction of ours at "
            "both wind speeds (a residual variance about 0.6 times ours), which points at "
            "the turbulence strength at the pixel scale of its screens (r0 near 20 cm would "
            "give it), not at the predictor. For Maunakea the study's value matches ours "
            "scaled to r0 = 8 cm, the r0 its Cn2 table sums to. The ratios to the "
            "quasi-integrator are the numbers that compare.",
        ]
    )


def _max_rss_gb() -> float | None:
    """Peak resident memory of this process so far, GB (None where unsupported)."""
    try:
        import resource
    except ImportError:  # Windows
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # ru_maxrss is in bytes on macOS, in kilobytes elsewhere.
    return peak / 1e9 if sys.platform == "darwin" else peak * 1024 / 1e9


def _run_record(command: Sequence[str] | None) -> dict[str, Any]:
    """Where and how a run was made, for its results file."""
    argv = sys.argv if command is None else command
    return {
        "command": shlex.join(map(str, argv)),
        "source": source_commit(),
        "versions": package_versions(),
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}",
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
        # ru_maxrss also counts the pages of memory-mapped screens that were read.
        "max_rss_gb": _max_rss_gb(),
        # Other work on the machine slows a run down; the 15-minute average spans most of it.
        "load_average_1_5_15": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def _rows_csv(result: BattleResult, path: Path) -> Path:
    rows = result.rows()
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    if rows:
        writer.writerow(list(rows[0]))
        writer.writerows([["" if v is None else v for v in row.values()] for row in rows])
    lfio.atomic_write_text(path, buffer.getvalue())
    return path


def _wind_table(outcome: AtmosphereOutcome) -> str:
    pfc: Any = outcome.predictors.get("pfc")
    layers = getattr(pfc, "layers_", ())
    lines = [
        "| true layer (vx, vy) m/s | speed | nearest identified (vx, vy) m/s | error (m/s) "
        "| power share |",
        "|---|---|---|---|---|",
    ]
    for true in outcome.layers:
        if layers:
            best = min(layers, key=lambda w: math.hypot(w.vx - true.vx, w.vy - true.vy))
            err = math.hypot(best.vx - true.vx, best.vy - true.vy)
            found = f"({best.vx:.2f}, {best.vy:.2f})"
            share = f"{100 * best.power_share:.1f} %"
            err_text = f"{err:.2f}"
        else:
            found, share, err_text = "none", "", ""
        lines.append(
            f"| ({true.vx:.2f}, {true.vy:.2f}) | {true.speed:.2f} | {found} | {err_text} | "
            f"{share} |"
        )
    lines.append("")
    lines.append(
        f"PFC identified {len(layers)} layer(s): "
        + ", ".join(f"({w.vx:.2f}, {w.vy:.2f}) m/s" for w in layers)
    )
    grid = getattr(pfc, "mode_grid_", None)
    if isinstance(pfc, PFC) and grid is not None:
        from ..pfc.identification import peak_identification

        # Counted on the model grid, where PFC fitted one mode of each conjugate pair.
        ident = peak_identification(pfc.peak_fit_, outcome.layers, diameter=grid.grid_diameter_m)
        lines += [
            "",
            "Per-mode peaks within 2 Hz of each true layer (the study's Table 2), counted "
            f"on PFC's {grid.size} x {grid.size} model grid (half-plane of unique modes):",
            "",
            ident.table(),
        ]
    return "\n".join(lines)


def _psd_figure(outcome: AtmosphereOutcome, modes: Sequence[tuple[int, int]]) -> Any:
    """The PSD panels of ``modes`` of the training screens, with peaks fitted to them."""
    train = outcome.train
    nperseg = 1024 if train.n_frames >= 2048 else max(64, train.n_frames // 2)
    psd = mode_psd(fourier_modes(train, modes).values, dt=train.dt, nperseg=nperseg)
    fit = fit_peaks(psd, modes=list(modes), progress=False)
    wind = [
        [
            float(wind_frequency_hz(k, l, layer.vx, layer.vy, train.diameter))
            for layer in outcome.layers
        ]
        for k, l in modes
    ]
    titles = [f"{outcome.name}: mode ({k}, {l})" for k, l in modes]
    return psd_panels(psd, fit, list(modes), titles=titles, wind_hz=wind)


def _rejection_figure(outcome: AtmosphereOutcome, mode: tuple[int, int]) -> Any:
    """Every predictor's rejection on the screen's ``mode``, its test PSD behind."""
    test = outcome.test
    freqs = np.linspace(-0.5 / test.dt, 0.5 / test.dt, 2001)
    responses = {}
    for label, p in outcome.predictors.items():
        if label == "leaky":
            continue
        try:
            responses[label] = frequency_response(p, freqs, mode=mode, name=label)
        except ValueError:
            continue
    coeffs = fourier_modes(test, [mode]).values[:, 0]
    psd = mode_psd(coeffs[:, None], dt=test.dt, nperseg=min(1024, test.n_frames // 2))
    return bode_figure(
        responses,
        (psd.freqs_hz, psd.psd[0]),
        f"{outcome.name}: rejection R (solid) and noise transfer H (dashed), mode {mode}",
    )


def _eof_section(report: Report, result: BattleResult) -> None:
    """The global EOF's criterion curves: the alpha, form and rank chosen, per atmosphere."""
    shown: list[tuple[str, EOF]] = []
    for name, outcome in result.outcomes.items():
        eof = outcome.predictors.get("eof")
        if isinstance(eof, EOF) and eof.selection_ is not None:
            shown.append((name, eof))
    if not shown:
        return
    report.add_heading("The EOF's regularisation, chosen on the training frames", level=2)
    report.add_text(
        '`alpha="auto"` fits the global EOF on the first 80 % of its training frames '
        "and scores every `alpha` of the grid, in both target forms (`x(t + lag)` and the "
        "increment `x(t + lag) - x(t)`), on the last 20 %, from one eigendecomposition of "
        "the early Gram; the best is refitted on every training frame. With "
        '`alpha_groups="edge"` (default) each ring of pupil pixels, by depth from the '
        "edge, takes the best `alpha` of its own curve (thin lines, outer to inner): the "
        "edge, where unseen turbulence enters, wants more regularisation than the "
        "interior. The dashed line is the quasi-integrator on the same validation block, "
        "which the increment form reaches as `alpha` grows. No test frame is used."
    )
    for name, eof in shown:
        selection = eof.selection_
        assert selection is not None
        crit = "GCV" if selection.criterion == "gcv" else "hold-out"
        ax = plot_eof_selection(selection, title=f"{name}: global EOF, {crit} criterion")
        caption = f"{name}: {selection.summary()}."
        report.add_figure(ax.figure, f"eof-alpha-{name}", caption=caption)
        if selection.ranks is not None and selection.ranks.size:
            ax = plot_eof_ranks(selection, title=f"{name}: low-rank global EOF")
            report.add_figure(
                ax.figure,
                f"eof-rank-{name}",
                caption=f"{name}: the criterion of the reduced-rank filter (the dense filter "
                "projected on the leading directions of its predictions), at the chosen alpha.",
            )


def write_battle_report(
    result: BattleResult,
    out_dir: str | Path,
    *,
    command: Sequence[str] | None = None,
    movie_atmosphere: str = "single-14",
    extra_parameters: Mapping[str, Any] | None = None,
) -> ReportPaths:
    """Write the battle report to ``out_dir``.

    Parameters
    ----------
    result : BattleResult
        From :func:`lqgfourier.experiments.run_battle`.
    out_dir : str or path
        Report folder (created).
    command : sequence of str, optional
        The command line, recorded so the run can be repeated.
    movie_atmosphere : str, optional
        Atmosphere of the residual movie (the first one if absent).
    extra_parameters : mapping, optional
        More parameters to record.

    Returns
    -------
    ReportPaths
    """
    from ..plotting.movie import write_residual_movie
    from ..plotting.time_domain import plot_contrast_curves, plot_rms_time

    use_noninteractive_backend()
    out = Path(out_dir)
    report = Report("The battle of the predictive wavefront controls", out_dir=out)
    sizes = result.sizes
    report.add_text(
        f"Preset **{sizes.name}**: {sizes.note}. Lag {result.lag} frames, WFE over the "
        f"inner {result.eval_diameter_m:g} m of the 8 m pupil (piston removed), Strehl by "
        f"Marechal's formula `exp(-(2 pi WFE / {result.wavelength_nm:g} nm)^2)`. The "
        "study's Strehl column used `exp(-2 pi WFE / lambda)` (the square is missing); the "
        "last column gives the study's WFE through the correct formula. Total time "
        f"{result.seconds / 60:.1f} min."
    )
    report.add_heading("Residual wavefront error", level=2)
    report.add_table(
        result.table(notes=False), caption="Ours beside the study's (Fowler et al. 2022)."
    )
    report.add_text(result.notes())
    report.add_heading("What the study's column measured", level=3)
    report.add_text(
        "\n".join(f"- {fact}" for fact in STUDY_CODE_FACTS)
        + f"\n\nThese facts were {STUDY_CODE_PROVENANCE}."
    )
    errors = [
        f"- {name} / {label}: {text}"
        for name, outcome in result.outcomes.items()
        for label, text in outcome.errors.items()
    ]
    if errors:
        report.add_text("Predictors that failed (left out of the table):\n\n" + "\n".join(errors))
    explanation = _explain_integrator(result)
    if explanation:
        report.add_heading("The quasi-integrator against the study's", level=3)
        report.add_text(explanation)

    _eof_section(report, result)

    report.add_heading("Residual RMS versus time", level=2)
    for name, outcome in result.outcomes.items():
        ax = plot_rms_time(outcome.result, title=f"{name}: residual RMS, inner 7 m")
        report.add_figure(ax.figure, f"rms-{name}", caption=f"{name}: the study's Figures 3-4.")

    report.add_heading("PSDs, fitted peaks and wind layers", level=2)
    for name, modes in (("single-14", PSD_MODES[:1]), ("maunakea", PSD_MODES)):
        if name not in result.outcomes:
            continue
        fig = _psd_figure(result.outcomes[name], modes)
        report.add_figure(
            fig,
            f"psd-{name}",
            caption=f"{name}: Welch PSD of masked-FFT modes with fitted "
            "AR(1) peaks; dotted lines at the true layers' nu = -(k vx + l vy)/D.",
        )
    for name, outcome in result.outcomes.items():
        report.add_heading(f"Wind identification: {name}", level=3)
        report.add_text(_wind_table(outcome))

    report.add_heading("Rejection transfer functions", level=2)
    shown = result.outcomes.get("single-14") or next(iter(result.outcomes.values()))
    fig = _rejection_figure(shown, REJECTION_MODE)
    report.add_figure(
        fig,
        "rejection",
        caption="Integrator, PFC and EOF on one mode, the mode's PSD behind (grey).",
    )

    report.add_heading("Coronagraphic raw contrast", level=2)
    report.add_text(
        "Long exposure behind an ideal coronagraph (the pupil-average field removed) at "
        f"{result.wavelength_nm:g} nm, through the inner {result.eval_diameter_m:g} m "
        "aperture (the upwind edge of the full 8 m pupil has no history to predict from, and "
        "its residual would dominate the predictors' contrast)."
    )
    for name, outcome in result.outcomes.items():
        ax = plot_contrast_curves(outcome.contrast, title=f"{name}: raw contrast")
        report.add_figure(ax.figure, f"contrast-{name}", caption=f"{name}.")

    movie_outcome = result.outcomes.get(movie_atmosphere) or next(iter(result.outcomes.values()))
    panels: dict[str, np.ndarray] = {
        key: movie_outcome.movie[key]
        for key in ("turbulence", "integrator", "pfc", "eof", "eof-local")
        if key in movie_outcome.movie
    }
    movie = write_residual_movie(
        panels,
        out / f"movie-{movie_outcome.name}.gif",
        pupil=movie_outcome.test.inner_mask(result.eval_diameter_m),
        dt=movie_outcome.test.dt,
    )
    report.add_heading("Residual movie", level=2)
    report.add_file(
        movie,
        caption=f"{movie_outcome.name}: turbulence and residuals (the "
        "study's Figure 5), each panel on its own colour scale.",
    )

    setup: dict[str, Any] = {
        "preset": sizes.name,
        "sizes": {
            "n_test": sizes.n_test,
            "n_train_pfc": sizes.n_train_pfc,
            "n_train_eof": sizes.n_train_eof,
            "n_train_eof_7ms": sizes.n_train_eof_slow,
            "n_train_eof_local": sizes.n_train_eof_local,
        },
        "atmospheres": list(result.outcomes),
        "lag": result.lag,
        "seed": result.seed,
        "eval_diameter_m": result.eval_diameter_m,
        "wavelength_nm": result.wavelength_nm,
        "predictors": {
            name: outcome.result.info.get("predictors", {})
            for name, outcome in result.outcomes.items()
        },
    }
    csv_path = _rows_csv(result, out / "battle.csv")
    json_path = lfio.atomic_write_json(
        out / "battle.json",
        {
            "kind": "battle",
            **setup,
            "wall_time_s": result.seconds,
            **_run_record(command),
            "eof_choices": result.eof_choices(),
            "study_code_facts": list(STUDY_CODE_FACTS),
            "study_code_provenance": STUDY_CODE_PROVENANCE,
            "rows": result.rows(),
        },
    )
    report.add_file(csv_path, caption="One row per atmosphere and predictor.")
    report.add_file(json_path, caption="The rows with the sizes, wall time and versions (JSON).")

    parameters: dict[str, Any] = {
        **setup,
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}",
        "fit_seconds": {name: o.fit_seconds for name, o in result.outcomes.items()},
        "study_strehl_marechal": {
            name: {k: float(strehl(v[0], 500.0)) for k, v in values.items()}
            for name, values in STUDY_RESULTS.items()
        },
    }
    parameters.update(extra_parameters or {})
    report.add_parameters(parameters, command=command)
    return report.write()


def write_telemetry_report(
    outcome: Any,
    out_dir: str | Path,
    *,
    command: Sequence[str] | None = None,
) -> ReportPaths:
    """Write the telemetry comparison of :func:`lqgfourier.experiments.run_telemetry_battle`.

    Parameters
    ----------
    outcome : TelemetryOutcome
        The comparison.
    out_dir : str or path
        Report folder (created).
    command : sequence of str, optional
        The command line, recorded so the run can be repeated.

    Returns
    -------
    ReportPaths
    """
    from ..experiments.telemetry_battle import STUDY_TELEMETRY
    from ..plotting.time_domain import plot_rms_time

    use_noninteractive_backend()
    out = Path(out_dir)
    result = outcome.result
    lag = next(iter(outcome.predictors.values())).lag
    report = Report(f"Predictors on {outcome.name} telemetry", out_dir=out)
    report.add_text(
        f"Trained on the first {outcome.train.n_frames} frames, replayed on the last "
        f"{outcome.test.n_frames} at lag {lag} "
        f"(dt = {outcome.test.dt * 1e3:g} ms), residual RMS over the modes "
        f"({', '.join(outcome.test.names)}) in {result.unit}. The study's Keck row is a "
        "wavefront in nm at 1633 nm; only the ratios compare: "
        + ", ".join(
            f"{k} {v[0] / STUDY_TELEMETRY['on-sky'][0]:.2f}x on-sky"
            for k, v in STUDY_TELEMETRY.items()
            if k != "on-sky"
        )
        + " there."
    )
    report.add_table(
        result.table(), caption="Ratios to the quasi-integrator on the pseudo-open loop."
    )
    if outcome.errors:
        report.add_text("Failed: " + "; ".join(f"{k}: {v}" for k, v in outcome.errors.items()))
    eof = outcome.predictors.get("eof")
    selection = eof.selection_ if isinstance(eof, EOF) else None
    if selection is not None:
        report.add_text(f"EOF, chosen on the training frames only: {selection.summary()}.")
        ax = plot_eof_selection(selection, unit=result.unit, title="EOF: hold-out criterion")
        report.add_figure(ax.figure, "eof-alpha", caption="The EOF's regularisation curve.")
    ax = plot_rms_time(result, title=f"{outcome.name}: residual RMS")
    report.add_figure(ax.figure, "rms-time", caption="Residual RMS versus time.")

    pfc = outcome.predictors.get("pfc")
    train = outcome.train
    nperseg = min(1024, train.n_frames // 2)
    psd = mode_psd(np.asarray(train.values), dt=train.dt, nperseg=nperseg)
    if isinstance(pfc, PFC):
        # PFC fitted its peaks on a PSD of the same frames and segment length.
        fig = psd_panels(
            psd,
            pfc.peak_fit_,
            list(range(len(train.names))),
            titles=[f"{name}: PSD and PFC's fitted peaks" for name in train.names],
        )
        report.add_figure(fig, "psd", caption="Vibration peaks and PFC's AR(1) fits.")

    freqs = np.linspace(0.0, 0.5 / train.dt, 2001)
    responses = {}
    for label, p in outcome.predictors.items():
        try:
            responses[label] = frequency_response(p, freqs, mode=0, name=label)
        except ValueError:
            continue
    fig = bode_figure(
        responses,
        (psd.freqs_hz, psd.psd[0]),
        f"{train.names[0]}: rejection R (solid) and noise transfer H (dashed)",
    )
    report.add_figure(fig, "rejection", caption="Rejection transfer functions.")

    setup = {
        "data": outcome.name,
        "n_train": outcome.train.n_frames,
        "n_test": outcome.test.n_frames,
        "dt_s": outcome.test.dt,
        "lag": lag,
        "predictors": result.info.get("predictors", {}),
        "fit_seconds": outcome.fit_seconds,
    }
    rows = [
        {**dataclasses.asdict(row), "fit_s": outcome.fit_seconds.get(row.name)}
        for row in result.summary()
    ]
    json_path = lfio.atomic_write_json(
        out / "telemetry.json",
        {
            "kind": "telemetry",
            **setup,
            "unit": result.unit,
            "baseline": result.baseline,
            "errors": dict(outcome.errors),
            "study_nm": {k: list(v) for k, v in STUDY_TELEMETRY.items()},
            "eof_selection": None if selection is None else selection.summary(),
            **_run_record(command),
            "rows": rows,
        },
    )
    report.add_file(json_path, caption="The rows with the sizes and versions (JSON).")
    report.add_parameters(setup, command=command)
    return report.write()
