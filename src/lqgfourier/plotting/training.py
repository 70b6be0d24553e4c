"""The EOF learning curve."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..experiments.learning_curve import TrainingCurve

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_training_curve"]


def plot_training_curve(curve: TrainingCurve, *, ax: Axes | None = None) -> Axes:
    """Residual versus training frames, log-log, with the quasi-integrator's level.

    Parameters
    ----------
    curve : TrainingCurve
        From :func:`eof_training_curve`.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 4.0))
    n = np.asarray(curve.n_train)
    for name in curve.names:
        ax.loglog(n, curve.rms_nm[name], "o-", label=f"EOF {name}")
    levels = np.nanmean(np.stack(list(curve.baseline_nm.values())), axis=0)
    ax.loglog(n, levels, "k--", label="quasi-integrator")
    # Label the measured sizes only; log-axis minor labels collide at these spacings.
    ax.set_xticks(n, [f"{v / 1000:g}k" if v >= 1000 else str(v) for v in n])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("training frames")
    ax.set_ylabel(f"residual RMS ({curve.unit})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return ax
