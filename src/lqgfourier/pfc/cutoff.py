"""The layer cutoff of PFC: below it, modes use the layer-only model; chosen on the training
tail.
"""

from __future__ import annotations

import numpy as np

from ..kalman.bank import bank_from_gains
from ..transforms.edge import EdgeTransform

__all__ = ["LAYER_CUTOFFS"]


# Cutoffs (fractions of the screen's Nyquist frequency) that layer_cutoff="auto" compares.
LAYER_CUTOFFS: tuple[float, ...] = (0.0, 1 / 6, 1 / 3, 1 / 2, 2 / 3)


# Training frames at the end of the set on which "auto" scores them, after a warm-up that
# lets the filters forget their zero start (the nearly undamped layer terms take ~100
# frames); shorter sets use their last 80 % after a warm-up of 20 %.
_CUTOFF_SCORED = 2000


_CUTOFF_WARMUP = 500


# A layer cutoff must beat the PSD fits (cutoff 0) by more than this relative margin on
# that score. The score is in-sample for the layer velocities, and the layer-only model is
# only as good as they are: on a 16 x 16 two-layer frozen flow with nperseg=256 (7.8 Hz
# resolution, velocities off by up to 0.65 m/s, the weaker layer's share lost) cutoff 1/6
# scored 1.4 % better than 0 on the training tail but replayed 8 % worse; where the layers
# are well identified the gain was 8 % to 32 % (examples in PFC's layer_cutoff).
_CUTOFF_MARGIN = 0.02


def _replace_rows(
    base: tuple[np.ndarray, np.ndarray], new: tuple[np.ndarray, np.ndarray], rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``base`` (alpha, gain) of shape (M, L) with ``rows`` replaced by ``new`` (R, L')."""
    width = max(base[0].shape[1], new[0].shape[1])
    out = []
    for old, repl in zip(base, new, strict=True):
        arr = np.zeros((old.shape[0], width), dtype=complex)
        arr[:, : old.shape[1]] = old
        arr[rows] = 0.0
        arr[rows, : repl.shape[1]] = repl
        out.append(arr)
    return out[0], out[1]


def _choose_cutoff(
    transform: EdgeTransform,
    tail: np.ndarray,
    fitted: tuple[np.ndarray, np.ndarray],
    layer: tuple[np.ndarray, np.ndarray],
    candidates: np.ndarray,
    radius: np.ndarray,
    *,
    lag: int,
) -> tuple[float, dict[float, float]]:
    """The cutoff of :data:`LAYER_CUTOFFS` that predicts the end of the training set best.

    Scored by the pupil RMS of the residual screens (piston removed); 0 unless the best
    beats it by more than :data:`_CUTOFF_MARGIN`.

    The residual of each coefficient is that of the filter it would get (``fitted``:
    (alpha, gain) of every unique mode from its PSD fit; ``layer``: of the ``candidates``
    from the layer-only model), so both filters run once over ``tail`` (T, M) and each
    cutoff costs one inverse transform. The score is taken on the screens, not on the
    coefficients: the padded grid's coefficients also carry the extension outside the
    pupil, whose error does not count (a model can have the larger coefficient error and
    still the smaller residual in the pupil).
    """
    from ..core.metrics import residual_rms

    n_frames = tail.shape[0]
    warmup = min(_CUTOFF_WARMUP, n_frames // 5)
    dtype = np.complex64 if tail.dtype == np.complex64 else np.complex128
    pred = bank_from_gains(*fitted, lag=lag).run(tail, dtype=dtype)
    error = tail[warmup + lag :] - pred[warmup : n_frames - lag]
    pred = bank_from_gains(*layer, lag=lag).run(tail[:, candidates], dtype=dtype)
    layer_error = tail[warmup + lag :, candidates] - pred[warmup : n_frames - lag]
    del pred
    unique = transform.unique_cells().ravel()
    position = np.full(unique.size, -1)
    position[unique] = np.arange(int(unique.sum()))
    source = position[transform.partner_cells()]
    scores: dict[float, float] = {}
    for cutoff in LAYER_CUTOFFS:
        use = radius[candidates] < cutoff * transform.size / 2
        trial = error.copy()
        trial[:, candidates[use]] = layer_error[:, use]
        cells = trial[:, source]
        cells[:, ~unique] = np.conj(cells[:, ~unique])
        screens = transform.inverse(cells.reshape(-1, *transform.coeff_shape))
        scores[float(cutoff)] = float(np.mean(residual_rms(screens, transform.pupil)))
    best = min(scores, key=lambda c: (scores[c], c))
    if scores[0.0] <= (1.0 + _CUTOFF_MARGIN) * scores[best]:
        best = 0.0
    return best, scores
