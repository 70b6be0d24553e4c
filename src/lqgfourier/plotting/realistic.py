"""The realistic battle's figures: the running ratio to the integrator, and the bounds."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from .axes import _axes

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_bound_bars", "plot_running_ratio"]


def plot_running_ratio(
    ratios: Mapping[str, np.ndarray],
    *,
    dt: float,
    change_s: float | None = None,
    switch_frames: Sequence[int] = (),
    to_fallback: Sequence[bool] = (),
    window: int | None = None,
    title: str | None = None,
    ax: Axes | None = None,
) -> Axes:
    """Running ratio to the integrator versus time, the change and the switches marked.

    Parameters
    ----------
    ratios : mapping of str to ndarray of shape (n_frames,)
        By predictor, the ratio over the window ending at each frame (NaN in warm-up).
    dt : float
        Frame time, seconds (the x axis is time in s).
    change_s : float, optional
        Time of the wind change, s: a vertical dashed line.
    switch_frames : sequence of int, optional
        Frames at which the supervisor switched: ticks along the bottom.
    to_fallback : sequence of bool, optional
        For each switch, True if control went to the fallback (red), else back (green).
    window : int, optional
        Frames per window, for the axis label.
    title : str, optional
        Axes title.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax, figsize=(8.0, 4.2))
    for name, ratio in ratios.items():
        r = np.asarray(ratio, dtype=float)
        t = np.arange(r.size) * dt
        style = "-" if name != "integrator" else ":"
        ax.plot(t, r, style, lw=1.5 if name == "supervised" else 1.0, label=name)
    if change_s is not None:
        ax.axvline(change_s, color="k", ls="--", lw=1.0, label="wind change")
    for frame, fallback in zip(switch_frames, to_fallback, strict=False):
        ax.axvline(frame * dt, ymax=0.06, color="tab:red" if fallback else "tab:green", lw=2.0)
    ax.set_yscale("log")
    ax.set_xlabel("time in the test frames (s)")
    label = "ratio to the integrator"
    ax.set_ylabel(label + (f" ({window}-frame window)" if window else ""))
    if switch_frames:
        ax.plot([], [], color="tab:red", lw=2, label="switch to fallback")
        ax.plot([], [], color="tab:green", lw=2, label="back to predictor")
    ax.legend(fontsize="small", ncol=2)
    if title:
        ax.set_title(title)
    return ax


def plot_bound_bars(
    modal: Mapping[str, Mapping[str, float]],
    floors: Mapping[str, float],
    *,
    title: str | None = None,
    ax: Axes | None = None,
) -> Axes:
    """Each predictor's modal RMS beside the per-mode floor, one group per segment.

    Parameters
    ----------
    modal : mapping of str to mapping of str to float
        Per segment (e.g. ``"before"``, ``"after"``), each predictor's RMS, nm.
    floors : mapping of str to float
        Per segment, the per-mode prediction bound as an RMS, nm (a horizontal line).
    title : str, optional
        Axes title.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax, figsize=(8.0, 4.0))
    segments = list(modal)
    names = list(dict.fromkeys(name for seg in segments for name in modal[seg]))
    width = 0.8 / max(1, len(names))
    for i, name in enumerate(names):
        x = np.arange(len(segments)) + (i - (len(names) - 1) / 2) * width
        ax.bar(x, [modal[seg].get(name, np.nan) for seg in segments], width, label=name)
    for j, seg in enumerate(segments):
        ax.hlines(floors[seg], j - 0.45, j + 0.45, colors="k", linestyles="--")
    ax.plot([], [], "k--", label="per-mode bound")
    ax.set_xticks(np.arange(len(segments)), segments)
    ax.set_ylabel("modal RMS over the pupil (nm)")
    ax.legend(fontsize="small", ncol=2)
    if title:
        ax.set_title(title)
    return ax
