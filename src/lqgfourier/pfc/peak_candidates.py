"""Candidate peaks of every mode's PSD, and the fitting window around each.

The first stage of :func:`~lqgfourier.pfc.fit_peaks`: :func:`scipy.signal.find_peaks` on
the log densities, plus the shoulders of the DC peak (a layer within a few bins of 0 Hz
shows only as an excess of each bin over its mirror image).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.signal

from .peak_model import _window_mask

__all__: list[str] = []


class _Spectra(NamedTuple):
    """Densities (n_modes, nperseg), fftshifted; the 0 Hz bin ``dc``; bins' ``mirror``."""

    data: np.ndarray
    dc: int
    nperseg: int
    mirror: np.ndarray


class _Candidates(NamedTuple):
    """Candidate peaks in mode order (``mode`` row, centre ``bins``, DC ``shoulder``?) and
    their windows: bin offsets ``x``, densities ``y`` (the excess over the mirror for a
    shoulder, 1 where unusable), the peak's core ``mask`` and its size ``n_pts``."""

    mode: np.ndarray
    bins: np.ndarray
    shoulder: np.ndarray
    x: np.ndarray
    y: np.ndarray
    mask: np.ndarray
    n_pts: np.ndarray


def _modes_list(modes: Sequence[tuple[int, int]] | None, n_modes: int) -> list[tuple[int, int]]:
    if modes is None:
        return [(m, 0) for m in range(n_modes)]
    out = [(int(k), int(l)) for k, l in modes]
    if len(out) != n_modes:
        raise ValueError(
            f"modes must give one (k, l) per PSD row ({n_modes}), got {len(out)}; "
            "pass the modes in the order of the columns given to mode_psd"
        )
    return out


def _shoulders(
    row: np.ndarray,
    logp: np.ndarray,
    found: list[tuple[float, int]],
    spec: _Spectra,
    *,
    near: int,
    shoulder_dex: float,
    height: float,
) -> list[tuple[float, int]]:
    """One mode's DC shoulders: bins within ``near`` of 0 Hz, local maxima of the excess
    over the mirror bin, ``shoulder_dex`` decades above it, at least ``height`` and more
    than a bin from the other candidates. Returns ``(log10 density, bin)``, nearest first."""
    dc, mirror = spec.dc, spec.mirror
    lo, hi = max(dc - near - 1, 1), min(dc + near + 2, spec.nperseg)
    ratio = logp[lo:hi] - logp[mirror[lo:hi]]
    excess = row[lo:hi] - row[mirror[lo:hi]]
    out: list[tuple[float, int]] = []
    for j in range(1, near + 1):
        for b in (dc - j, dc + j):
            if not lo < b < hi - 1:
                continue
            i = b - lo
            if (
                ratio[i] >= shoulder_dex
                and excess[i] >= excess[i - 1]
                and excess[i] >= excess[i + 1]
                and logp[b] >= height
                and all(abs(b - fb) > 1 for _, fb in found + out)
            ):
                out.append((float(logp[b]), b))
    return out


def _search(
    spec: _Spectra,
    *,
    max_peaks: int,
    near: int,
    shoulder_dex: float,
    wlen: int,
    prominence: float,
    min_height_ratio: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every mode's ``max_peaks`` highest candidates: :func:`scipy.signal.find_peaks` on
    ``log10`` densities (``prominence`` decades within ``wlen`` bins, not at 0 Hz) and the
    :func:`_shoulders`. Returns their mode, bin and shoulder flag, in mode order."""
    tiny = np.finfo(float).tiny
    log_floor = math.log10(max(min_height_ratio, tiny))
    mode: list[int] = []
    bins: list[int] = []
    shoulder: list[bool] = []
    for m, row in enumerate(spec.data):
        logp = np.log10(np.maximum(row, tiny))
        height = float(logp.max()) + log_floor
        idx, props = scipy.signal.find_peaks(logp, prominence=prominence, height=height, wlen=wlen)
        keep = idx != spec.dc
        found = list(zip(props["peak_heights"][keep].tolist(), idx[keep].tolist(), strict=True))
        flags = [False] * len(found)
        if near >= 1:
            extra = _shoulders(
                row, logp, found, spec, near=near, shoulder_dex=shoulder_dex, height=height
            )
            found += extra
            flags += [True] * len(extra)
        for i in sorted(range(len(found)), key=lambda i: -found[i][0])[:max_peaks]:
            mode.append(m)
            bins.append(found[i][1])
            shoulder.append(flags[i])
    return np.asarray(mode, dtype=int), np.asarray(bins, dtype=int), np.asarray(shoulder, bool)


def _windows(
    spec: _Spectra,
    mode: np.ndarray,
    bins: np.ndarray,
    cx: np.ndarray,
    *,
    half: int,
    core_dex: float,
) -> _Candidates:
    """The ``2 half + 1`` bins around each candidate (the excess over their mirror bins
    for a shoulder, ``cx``) and their core: positive, within ``core_dex`` decades of the
    centre and on :func:`_window_mask`'s run down from it. Returns the candidates."""
    offsets = np.arange(-half, half + 1)
    cols = bins[:, None] + offsets
    in_range = (cols >= 0) & (cols < spec.nperseg) & (cols != spec.dc)
    cols = np.clip(cols, 0, spec.nperseg - 1)
    y = spec.data[mode[:, None], cols]
    if cx.any():
        y[cx] = y[cx] - spec.data[mode[cx, None], spec.mirror[cols[cx]]]
    in_range &= y > 0
    y = np.where(in_range, y, 1.0)
    in_range &= y >= y[:, half : half + 1] * 10.0 ** (-core_dex)
    mask = _window_mask(y, in_range, half)
    return _Candidates(mode, bins, cx, offsets.astype(float), y, mask, mask.sum(axis=1))
