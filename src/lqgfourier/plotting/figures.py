"""Figures as files: PNG bytes of a Figure, and a backend for batch reports."""

from __future__ import annotations

from io import BytesIO
from typing import Any

__all__ = ["figure_png", "use_noninteractive_backend"]


def use_noninteractive_backend() -> str:
    """Switch matplotlib to Agg if it is on an interactive (GUI) backend.

    A report draws dozens of figures it only saves; a GUI backend would build a window
    canvas for each, and fails without a display. Non-interactive backends (Agg, PDF,
    ...) and third-party ones such as Jupyter's inline backend are left alone. Switching
    closes the open pyplot figures (matplotlib does so on every switch).

    Returns
    -------
    str
        The backend in use afterwards.

    Examples
    --------
    >>> from lqgfourier.plotting.figures import use_noninteractive_backend
    >>> use_noninteractive_backend().lower() in {"agg", "pdf", "svg", "ps", "cairo"}
    True
    """
    import matplotlib
    from matplotlib.backends import BackendFilter, backend_registry

    interactive = backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    if matplotlib.get_backend().lower() in {name.lower() for name in interactive}:
        matplotlib.use("Agg")
    return str(matplotlib.get_backend())


def figure_png(figure: Any, *, dpi: int = 110, close: bool = True) -> bytes:
    """A matplotlib Figure (or an Axes' Figure) as PNG bytes.

    Parameters
    ----------
    figure : matplotlib Figure or Axes
        What to save; an Axes gives its Figure.
    dpi : int, optional
        Resolution (default 110).
    close : bool, optional
        Close the figure in pyplot once saved (default True), so that a report of many
        figures does not keep them all open.

    Returns
    -------
    bytes
        The PNG file's content.

    Raises
    ------
    ValueError
        If ``figure`` is neither a Figure nor an Axes.

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from lqgfourier.plotting.figures import figure_png
    >>> fig, ax = plt.subplots(figsize=(2, 1))
    >>> figure_png(ax, dpi=50)[:4]
    b'\\x89PNG'
    """
    fig = getattr(figure, "figure", figure)  # an Axes gives its Figure
    if not hasattr(fig, "savefig"):
        raise ValueError(
            f"figure must be a matplotlib Figure or Axes, got {type(figure).__name__}"
        )
    buffer = BytesIO()
    fig.savefig(buffer, format="png", dpi=int(dpi))
    if close:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return buffer.getvalue()
