"""How many modes show each wind layer's peak: the study's identification count."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_int, check_positive
from .peaks import PeakFit

__all__ = ["IdentificationRow", "PeakIdentification", "peak_identification"]


@dataclass(frozen=True)
class IdentificationRow:
    """Peak identifications of one true layer (a row of the study's table).

    Attributes
    ----------
    vx, vy : float
        True velocity, m/s.
    n_modes : int
        Modes examined.
    n_found : int
        Modes with a fitted peak within the tolerance of the expected frequency.
    n_resolvable : int
        Modes whose expected peak is resolvable: at least ``resolution_hz`` from 0 Hz and
        from the other true layers' frequencies in that mode.
    n_found_resolvable : int
        Resolvable modes with a peak found.
    """

    vx: float
    vy: float
    n_modes: int
    n_found: int
    n_resolvable: int
    n_found_resolvable: int

    @property
    def fraction_found(self) -> float:
        """``n_found / n_modes``."""
        return self.n_found / self.n_modes if self.n_modes else math.nan

    @property
    def fraction_resolvable(self) -> float:
        """``n_found_resolvable / n_resolvable``."""
        return self.n_found_resolvable / self.n_resolvable if self.n_resolvable else math.nan


@dataclass(frozen=True)
class PeakIdentification:
    """The study's table "Successful (within 2 Hz) peak identifications".

    Attributes
    ----------
    rows : tuple of IdentificationRow
        One per true layer.
    tolerance_hz : float
        Success tolerance, Hz.
    resolution_hz : float
        Resolution used for "resolvable", Hz.
    criterion : str
        ``"any"`` (any fitted peak of the mode) or ``"strongest"`` (its strongest one).
    """

    rows: tuple[IdentificationRow, ...]
    tolerance_hz: float
    resolution_hz: float
    criterion: str

    def table(self) -> str:
        """Markdown table, one row per layer."""
        lines = [
            f"| layer (vx, vy) m/s | found (within {self.tolerance_hz:g} Hz) / all modes "
            f"| found / resolvable (>= {self.resolution_hz:.3g} Hz) |",
            "|---|---|---|",
        ]
        for r in self.rows:
            lines.append(
                f"| ({r.vx:.2f}, {r.vy:.2f}) | {r.n_found} / {r.n_modes} "
                f"({100 * r.fraction_found:.1f} %) | {r.n_found_resolvable} / "
                f"{r.n_resolvable} ({100 * r.fraction_resolvable:.1f} %) |"
            )
        return "\n".join(lines)


def _velocity(v: Any) -> tuple[float, float]:
    if hasattr(v, "vx") and hasattr(v, "vy"):
        return float(v.vx), float(v.vy)
    vx, vy = v
    return float(vx), float(vy)


def peak_identification(
    peaks: PeakFit,
    true_velocities: Sequence[Any],
    *,
    diameter: float,
    tolerance_hz: float = 2.0,
    resolution_hz: float | None = None,
    criterion: str = "any",
    exclude_nyquist: int | None = None,
) -> PeakIdentification:
    """Count the modes whose fitted peak lies within ``tolerance_hz`` of the expected one.

    Reproduces the study's table "Successful (within 2 Hz) peak identifications"
    [Fowler2022]_ (1909 and 1989 of 2304 modes at 7 and 14 m/s): for each true layer and
    each mode, the expected frequency is ``nu = -(k vx + l vy) / D``; the mode counts as
    found when one of its fitted peaks (``kind="fit"``; ``criterion="strongest"``: its
    strongest fitted peak) lies within ``tolerance_hz`` of ``nu``. The counts are given
    out of all modes and out of the resolvable ones (``|nu| >= resolution_hz`` and at
    least ``resolution_hz`` from the other true layers' frequencies in that mode).

    Parameters
    ----------
    peaks : PeakFit
        Fitted peaks; use :func:`~lqgfourier.pfc.mirror_peaks` to count over the full
        grid as the study did.
    true_velocities : sequence of (vx, vy) or of objects with ``.vx``, ``.vy``
        True layer velocities in m/s (e.g. ``lf.atmosphere.profile("single-14")``).
    diameter : float
        ``D`` in metres.
    tolerance_hz : float, optional
        Success tolerance (the study's 2 Hz).
    resolution_hz : float, optional
        Resolution for "resolvable"; default ``peaks.resolution_hz``.
    criterion : {"any", "strongest"}, optional
        Which fitted peaks of a mode may match.
    exclude_nyquist : int, optional
        Grid side ``n``: modes with ``k`` or ``l = -n/2`` (their own alias, with an
        ambiguous frequency sign) count as not resolvable.

    Returns
    -------
    PeakIdentification

    Raises
    ------
    ValueError
        If ``peaks`` is not a :class:`PeakFit`, ``true_velocities`` is empty, or an
        option is invalid.

    References
    ----------
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls", Proc. SPIE 12185 (2022).

    Examples
    --------
    >>> import lqgfourier as lf
    >>> from lqgfourier.pfc import FitSummary, Peak, PeakFit
    >>> modes = ((1, 0), (2, 0), (3, 0))
    >>> peaks = ((Peak(1, 0, -2.5, 0.99, 1.0, "fit"),), (), (Peak(3, 0, -3.0, 0.99, 1.0, "fit"),))
    >>> fit = PeakFit(peaks, modes, ("fit", "dc-only", "fit"),
    ...               FitSummary(3, 2, 1, 2, 2, 0, 0, 0, 0, 0, 0), 1.0, 5e-4)
    >>> row = lf.pfc.peak_identification(fit, [(2.0, 0.0)], diameter=1.0).rows[0]
    >>> row.n_found, row.n_modes, row.n_resolvable  # expected -2, -4, -6 Hz
    (1, 3, 3)
    """
    if not isinstance(peaks, PeakFit):
        raise ValueError(f"peaks must be a PeakFit, got {type(peaks).__name__}")
    diameter = check_positive(diameter, "diameter")
    tolerance_hz = check_positive(tolerance_hz, "tolerance_hz")
    resolution = (
        peaks.resolution_hz
        if resolution_hz is None
        else check_positive(resolution_hz, "resolution_hz", allow_zero=True)
    )
    if criterion not in ("any", "strongest"):
        raise ValueError(f"criterion must be 'any' or 'strongest', got {criterion!r}")
    velocities = [_velocity(v) for v in true_velocities]
    if not velocities:
        raise ValueError("true_velocities is empty; pass at least one (vx, vy)")
    k = np.array([m[0] for m in peaks.modes], dtype=float)
    l = np.array([m[1] for m in peaks.modes], dtype=float)
    expected = np.array([-(k * vx + l * vy) / diameter for vx, vy in velocities])
    width = max((len([p for p in mp if p.kind == "fit"]) for mp in peaks.peaks), default=0)
    fitted = np.full((peaks.n_modes, max(width, 1)), np.nan)
    for m, mp in enumerate(peaks.peaks):
        fit_peaks = sorted((p for p in mp if p.kind == "fit"), key=lambda p: -p.variance)
        if criterion == "strongest":
            fit_peaks = fit_peaks[:1]
        for j, p in enumerate(fit_peaks):
            fitted[m, j] = p.freq_hz
    edge = np.zeros(peaks.n_modes, dtype=bool)
    if exclude_nyquist is not None:
        n = check_int(exclude_nyquist, "exclude_nyquist", minimum=2)
        edge = (np.abs(k) >= n / 2) | (np.abs(l) >= n / 2)
    rows = []
    for j, (vx, vy) in enumerate(velocities):
        nu = expected[j]
        with np.errstate(invalid="ignore"):
            found = np.any(np.abs(fitted - nu[:, None]) <= tolerance_hz, axis=1)
        resolvable = (np.abs(nu) >= resolution) & ~edge
        for i in range(len(velocities)):
            if i != j:
                resolvable &= np.abs(nu - expected[i]) >= resolution
        rows.append(
            IdentificationRow(
                vx=vx,
                vy=vy,
                n_modes=peaks.n_modes,
                n_found=int(found.sum()),
                n_resolvable=int(resolvable.sum()),
                n_found_resolvable=int((found & resolvable).sum()),
            )
        )
    return PeakIdentification(
        rows=tuple(rows),
        tolerance_hz=tolerance_hz,
        resolution_hz=float(resolution),
        criterion=criterion,
    )
