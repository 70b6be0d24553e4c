"""Residual screens side by side: still panels and an animated GIF."""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ..core.validation import check_int, check_positive
from ..io.atomic import _commit

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["movie_frames", "plot_residual_panels", "write_residual_movie"]


def _panel_arrays(panels: Mapping[str, Any]) -> list[tuple[str, Any]]:
    if not isinstance(panels, Mapping) or not panels:
        raise ValueError(
            "panels must be a non-empty mapping of title to screens (n_frames, n, n), e.g. "
            "{'turbulence': test.phase, 'integrator': result.residuals['integrator']}"
        )
    items = []
    shape = None
    for title, values in panels.items():
        array = values if hasattr(values, "ndim") else np.asarray(values)
        if array.ndim != 3:
            raise ValueError(
                f"panel {title!r} must be (n_frames, n, n) screens, got shape {array.shape}"
            )
        if shape is not None and array.shape != shape:
            raise ValueError(
                f"panel {title!r} has shape {array.shape}, the first panel {shape}; pass "
                "screens of one test set"
            )
        shape = array.shape
        items.append((str(title), array))
    return items


def _pupil_nan(pupil: Any, shape: tuple[int, ...]) -> np.ndarray:
    if pupil is None:
        return np.ones(shape[1:])
    pupil = np.asarray(pupil, dtype=bool)
    if pupil.shape != shape[1:]:
        raise ValueError(f"pupil must have the frame shape {shape[1:]}, got {pupil.shape}")
    return np.where(pupil, 1.0, np.nan)


def _limits(
    items: list[tuple[str, Any]],
    frames: np.ndarray,
    inside: np.ndarray,
    scale: str,
    percentile: float,
) -> list[float]:
    # One symmetric colour range per panel over all shown frames, so a panel's colours
    # mean the same nanometres in every frame; a high percentile keeps one outlier
    # pixel from washing the panel out.
    limits = []
    for _, array in items:
        values = np.abs(np.asarray(array[frames], dtype=float)[:, inside])
        values = values[np.isfinite(values)]
        limit = float(np.percentile(values, percentile)) if values.size else 1.0
        limits.append(limit if limit > 0 else 1.0)
    if scale == "common":
        limits = [max(limits)] * len(limits)
    return limits


def _time_label(frame: int, dt: float | None) -> str:
    if dt is None:
        return f"frame {frame}"
    return f"t = {1e3 * frame * dt:.1f} ms (frame {frame})"


def _draw_panels(
    fig: Figure,
    items: list[tuple[str, Any]],
    frame: int,
    mask: np.ndarray,
    limits: list[float],
    *,
    cmap: str,
    unit: str,
    dt: float | None,
) -> tuple[list[Any], Any]:
    axes = fig.subplots(1, len(items), squeeze=False)[0]
    images = []
    for ax, (title, array), limit in zip(axes, items, limits, strict=True):
        image = ax.imshow(
            np.asarray(array[frame], dtype=float) * mask,
            origin="lower",
            cmap=cmap,
            vmin=-limit,
            vmax=limit,
            interpolation="nearest",
        )
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(image, ax=ax, shrink=0.8, label=unit)
        images.append(image)
    label = fig.suptitle(_time_label(frame, dt))
    return images, label


def plot_residual_panels(
    panels: Mapping[str, Any],
    frame: int,
    *,
    pupil: Any = None,
    dt: float | None = None,
    scale: Literal["panel", "common"] = "panel",
    percentile: float = 99.5,
    cmap: str = "RdBu_r",
    unit: str = "nm",
    panel_size_in: float = 2.6,
) -> Figure:
    """One frame of named screens side by side (the study's Figure 5), for a still.

    Parameters
    ----------
    panels : mapping of str to ndarray, each (n_frames, n, n)
        Title to screens, e.g. ``{"turbulence": test.phase, "integrator":
        res.residuals["integrator"], "PFC": ..., "EOF": ...}`` (nm).
    frame : int
        Frame to show.
    pupil : ndarray of bool, shape (n, n), optional
        Pixels outside are blank.
    dt : float, optional
        Frame time in s, for the time label.
    scale : {"panel", "common"}, optional
        One symmetric colour range per panel (default), or one for all panels.
    percentile : float, optional
        The colour range is this percentile of ``|value|`` over the frame (default 99.5).
    cmap : str, optional
        Diverging colour map (default ``"RdBu_r"``).
    unit : str, optional
        Colour-bar label (default ``"nm"``).
    panel_size_in : float, optional
        Width of one panel in inches.

    Returns
    -------
    matplotlib Figure
    """
    import matplotlib.pyplot as plt

    items = _panel_arrays(panels)
    n_frames = items[0][1].shape[0]
    frame = check_int(frame, "frame", minimum=0)
    if frame >= n_frames:
        raise ValueError(f"frame must be < {n_frames} (the number of frames), got {frame}")
    _check_scale(scale, percentile)
    mask = _pupil_nan(pupil, items[0][1].shape)
    limits = _limits(items, np.array([frame]), np.isfinite(mask), scale, percentile)
    fig = plt.figure(
        figsize=(panel_size_in * len(items), panel_size_in * 0.95), constrained_layout=True
    )
    _draw_panels(fig, items, frame, mask, limits, cmap=cmap, unit=unit, dt=dt)
    return fig


def _check_scale(scale: str, percentile: float) -> None:
    if scale not in ("panel", "common"):
        raise ValueError(f"scale must be 'panel' or 'common', got {scale!r}")
    percentile = check_positive(percentile, "percentile")
    if percentile > 100:
        raise ValueError(f"percentile must be in (0, 100], got {percentile:g}")


def movie_frames(
    panels: Mapping[str, Any],
    *,
    pupil: Any = None,
    max_frames: int = 150,
    frame_step: int | None = None,
) -> np.ndarray:
    """Frame indices :func:`write_residual_movie` shows.

    The frames start at the first frame where every panel is finite inside the pupil
    (after the predictors' warm-up) and are ``frame_step`` apart (default: evenly over
    the rest of the data), at most ``max_frames`` of them.

    Parameters
    ----------
    panels : mapping of str to ndarray, each (n_frames, n, n)
        Title to screens, as in :func:`write_residual_movie`.
    pupil : ndarray of bool, shape (n, n), optional
        Only these pixels must be finite.
    max_frames : int, optional
        At most this many frames.
    frame_step : int, optional
        Distance between shown frames.

    Returns
    -------
    ndarray of int
        Frame indices, increasing.

    Raises
    ------
    ValueError
        For panels that are not screens of one shape, or if no frame is finite in every
        panel.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.plotting import movie_frames
    >>> residual = np.zeros((10, 4, 4))
    >>> residual[:2] = np.nan  # warm-up
    >>> movie_frames({"pfc": residual}, max_frames=3).tolist()
    [2, 5, 8]
    """
    items = _panel_arrays(panels)
    max_frames = check_int(max_frames, "max_frames", minimum=1)
    inside = np.isfinite(_pupil_nan(pupil, items[0][1].shape))
    n_frames = items[0][1].shape[0]
    first = None
    for t in range(n_frames):
        if all(np.isfinite(np.asarray(a[t])[inside]).all() for _, a in items):
            first = t
            break
    if first is None:
        raise ValueError("no frame is finite in every panel; check the residuals for NaN")
    if frame_step is None:
        frame_step = max(1, math.ceil((n_frames - first) / max_frames))
    frame_step = check_int(frame_step, "frame_step", minimum=1)
    return np.arange(first, n_frames, frame_step)[:max_frames]


def write_residual_movie(
    panels: Mapping[str, Any],
    path: str | os.PathLike[str],
    *,
    pupil: Any = None,
    dt: float | None = None,
    max_frames: int = 150,
    frame_step: int | None = None,
    fps: int = 15,
    scale: Literal["panel", "common"] = "panel",
    percentile: float = 99.5,
    cmap: str = "RdBu_r",
    unit: str = "nm",
    panel_size_in: float = 2.2,
    dpi: int = 60,
) -> Path:
    """Write named screens as an animated GIF, side by side (the study's Figure 5).

    Parameters
    ----------
    panels : mapping of str to ndarray, each (n_frames, n, n)
        Title to screens in nm (any number of panels), e.g. ``{"turbulence":
        test.phase, "integrator": ..., "PFC": ..., "EOF": ...}`` with the residuals of
        ``lf.replay(..., keep_residuals=True)``.
    path : str or path-like
        The GIF to write (its folder must exist); written to a temporary file and moved
        into place, so an interrupted run leaves no partial movie.
    pupil : ndarray of bool, shape (n, n), optional
        Pixels outside are blank. Passing the scored region (``test.inner_mask(7.0)``)
        shows what the WFE table measures: on the full pupil, the upwind edge, where
        turbulence enters with no history to predict it from, can set a good predictor's
        colour range.
    dt : float, optional
        Frame time in s, for the time label (default: frame numbers only).
    max_frames : int, optional
        At most this many frames in the movie (default 150); the file size and the time
        to write it grow with it.
    frame_step : int, optional
        Show every ``frame_step``-th frame (default: spread ``max_frames`` over the
        data). See :func:`movie_frames`.
    fps : int, optional
        Frames per second of the GIF (default 15).
    scale : {"panel", "common"}, optional
        One symmetric colour range per panel, fixed over the movie (default), or one for
        all panels.
    percentile : float, optional
        The colour range is this percentile of ``|value|`` over the shown frames.
    cmap, unit : str, optional
        Colour map and colour-bar label.
    panel_size_in : float, optional
        Width of one panel in inches.
    dpi : int, optional
        Resolution (default 60: four 48x48 panels stay legible in a small file).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        For a path that does not end in ``.gif`` or whose folder does not exist, or bad
        panels or options.
    """
    from matplotlib.animation import PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"path must end in .gif, got {path}")
    if not path.parent.is_dir():
        raise ValueError(f"cannot write {path}: folder {path.parent} does not exist; create it")
    fps = check_int(fps, "fps", minimum=1)
    dpi = check_int(dpi, "dpi", minimum=10)
    _check_scale(scale, percentile)
    items = _panel_arrays(panels)
    frames = movie_frames(panels, pupil=pupil, max_frames=max_frames, frame_step=frame_step)
    mask = _pupil_nan(pupil, items[0][1].shape)
    limits = _limits(items, frames, np.isfinite(mask), scale, percentile)

    # Redrawing the colour bars of every frame is slow, so the decorations (titles,
    # colour bars, frames) are drawn once into a background image, and the movie's own
    # figure holds only that image, one bare image per panel at the panels' positions
    # and the time label. Bare Figures with an Agg canvas (not
    # pyplot) are never registered with a GUI backend and are freed on return.
    size = (panel_size_in * len(items), panel_size_in * 0.95)
    decorated = Figure(figsize=size, dpi=dpi)
    canvas = FigureCanvasAgg(decorated)
    decorated.set_layout_engine("constrained")
    images, label = _draw_panels(
        decorated, items, int(frames[0]), mask, limits, cmap=cmap, unit=unit, dt=dt
    )
    # Lay out once with everything shown (the time label needs its room), freeze that
    # layout, then draw the decorations alone.
    canvas.draw()
    decorated.set_layout_engine("none")
    for image in images:
        image.set_visible(False)
    label.set_visible(False)
    canvas.draw()
    background = np.asarray(canvas.buffer_rgba()).copy()

    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    fig.figimage(background, xo=0, yo=0, origin="upper", zorder=-1)
    shown = []
    for image, limit in zip(images, limits, strict=True):
        ax = fig.add_axes(image.axes.get_position(original=False))
        ax.set_axis_off()
        shown.append(
            ax.imshow(
                image.get_array(),
                origin="lower",
                cmap=cmap,
                vmin=-limit,
                vmax=limit,
                interpolation="nearest",
                aspect="auto",
            )
        )
    x, y = label.get_position()
    time_text = fig.text(
        x, y, "", ha=label.get_ha(), va=label.get_va(), fontsize=label.get_fontsize()
    )

    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".gif")
    os.close(fd)
    tmp = Path(name)
    try:
        writer = PillowWriter(fps=fps)
        with writer.saving(fig, str(tmp), dpi=dpi):
            for t in frames:
                for image, (_, array) in zip(shown, items, strict=True):
                    image.set_data(np.asarray(array[int(t)], dtype=float) * mask)
                time_text.set_text(_time_label(int(t), dt))
                writer.grab_frame()
        _commit(tmp, path)  # the umask's file mode, an atomic rename, a durable folder
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
