"""Bode and Nyquist plots of a predictor's per-mode filter."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..analysis.loop import ClosedLoop
from ..analysis.margins import StabilityMargins
from ..analysis.responses import FrequencyResponse

if TYPE_CHECKING:
    from matplotlib.axes import Axes

from .axes import _axes

__all__ = ["plot_bode", "plot_nyquist"]


_DB_FLOOR = -120.0


def _db(values: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(values))


def plot_bode(
    responses: Sequence[FrequencyResponse] | Mapping[str, FrequencyResponse],
    *,
    psd: tuple[np.ndarray, np.ndarray] | None = None,
    show: Sequence[str] = ("rejection", "noise_transfer"),
    ax: Axes | None = None,
) -> Axes:
    """Bode magnitude (dB) of the rejection ``R`` and noise transfer ``H`` of predictors.

    Parameters
    ----------
    responses : sequence of FrequencyResponse, or mapping of label to one
        From :func:`lqgfourier.frequency_response` on the same mode; one colour each,
        ``R`` solid and ``H`` dashed.
    psd : (freqs_hz, psd), optional
        The mode's PSD, drawn in grey behind the curves on a second (log) axis.
    show : sequence of {"rejection", "noise_transfer"}, optional
        Which transfers to draw (default both).
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).

    Returns
    -------
    matplotlib Axes
        The axes of the transfer functions (the PSD's twin axis is ``ax.psd_axes``).

    Notes
    -----
    Frequencies are drawn on a log axis, or on a symmetric log axis when some are
    negative (complex modes have different responses at ``+f`` and ``-f``).
    """
    ax = _axes(ax)
    items = (
        list(responses.items())
        if isinstance(responses, Mapping)
        else [(r.name, r) for r in responses]
    )
    if not items:
        raise ValueError("responses is empty; pass at least one FrequencyResponse")
    for what in show:
        if what not in ("rejection", "noise_transfer"):
            raise ValueError(f"show entries must be 'rejection' or 'noise_transfer', got {what!r}")
    two_sided = any(np.any(r.freqs_hz < 0) for _, r in items)
    if psd is not None:
        freqs, values = (np.asarray(v, dtype=float) for v in psd)
        order = np.argsort(freqs)
        back = ax.twinx()
        keep = freqs[order] != 0 if not two_sided else np.ones(order.size, dtype=bool)
        back.fill_between(
            freqs[order][keep], values[order][keep], color="0.85", step="mid", zorder=0
        )
        back.set_yscale("log")
        back.set_ylabel("PSD")
        ax.set_zorder(back.get_zorder() + 1)
        ax.patch.set_visible(False)
        ax.psd_axes = back  # type: ignore[attr-defined]
    styles = {"rejection": ("-", "R"), "noise_transfer": ("--", "H")}
    for i, (label, r) in enumerate(items):
        order = np.argsort(r.freqs_hz)
        f = r.freqs_hz[order]
        keep = f != 0 if not two_sided else np.ones(f.size, dtype=bool)
        colour = f"C{i % 10}"
        for what in show:
            style, symbol = styles[what]
            ax.plot(
                f[keep],
                _db(getattr(r, what)[order][keep]),
                style,
                color=colour,
                label=f"{label}: |{symbol}|",
            )
    if two_sided:
        # Linear within 1 % of the largest frequency, logarithmic beyond, on both sides.
        largest = max(float(np.max(np.abs(r.freqs_hz))) for _, r in items)
        ax.set_xscale("symlog", linthresh=largest / 100 if largest > 0 else 1.0, linscale=0.5)
    else:
        ax.set_xscale("log")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("magnitude (dB)")
    first = items[0][1]
    ax.set_title(f"mode {first.mode}, lag {first.lag}")
    ax.legend(fontsize="x-small", ncol=2 if len(items) > 1 else 1)
    return ax


def plot_nyquist(
    loop: ClosedLoop,
    *,
    margins: StabilityMargins | None = None,
    n_points: int = 8192,
    limit: float = 4.0,
    ax: Axes | None = None,
) -> Axes:
    """Nyquist plot of the loop ``L(e^{2 pi i f dt})`` over ``-1/(2 dt) <= f < 1/(2 dt)``.

    Parameters
    ----------
    loop : ClosedLoop
        From :func:`lqgfourier.closed_loop`.
    margins : StabilityMargins, optional
        Marks the phase crossover (gain margin) and gain crossover (phase margin) points.
    n_points : int, optional
        Frequencies drawn (default 8192).
    limit : float, optional
        Half-width of the view around the origin (the curve of an integrator goes to
        infinity at ``f = 0``).
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax)
    freqs = (np.arange(n_points) / n_points - 0.5) / loop.dt
    values = loop.response("L", freqs)
    values = np.where(np.abs(values) < 1e6, values, np.nan)
    positive = freqs >= 0
    ax.plot(values.real[positive], values.imag[positive], color="C0", label="f >= 0")
    ax.plot(values.real[~positive], values.imag[~positive], color="C0", ls="--", label="f < 0")
    circle = np.exp(2j * np.pi * np.linspace(0, 1, 361))
    ax.plot(circle.real, circle.imag, color="0.7", lw=0.8)
    ax.plot([-1], [0], "r+", ms=12, mew=2, label="-1")
    if margins is not None:
        for f_hz, marker, text in [
            (margins.phase_crossover_hz, "s", f"GM {margins.gain_margin:.3g}"),
            (margins.gain_crossover_hz, "o", f"PM {margins.phase_margin_deg:.3g} deg"),
        ]:
            if np.isfinite(f_hz):
                point = loop.response("L", np.array([f_hz]))[0]
                ax.plot(point.real, point.imag, marker, color="C3", mfc="none", label=text)
    ax.set_xlim(-limit, limit)
    ax.set_ylim(-limit, limit)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="0.85", lw=0.8, zorder=0)
    ax.axvline(0.0, color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    state = "stable" if loop.stable else "unstable"
    ax.set_title(f"mode {loop.mode}, DM gain {loop.dm_gain:g} ({state})")
    ax.legend(fontsize="small", loc="upper right")
    return ax
