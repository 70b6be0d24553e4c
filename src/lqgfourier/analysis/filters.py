"""A predictor's per-mode filter in a form that can be evaluated accurately on the unit circle."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_int, check_positive
from ..predictors.base import BasePredictor, ModeLike, Predictor
from ..transforms.grid import GridName

__all__ = ["FilterPrecisionError"]


# --------------------------------------------------------------------------------------
# Filters: polynomial part plus pole-residue part
# --------------------------------------------------------------------------------------
class FilterPrecisionError(ValueError):
    """A 2x2 transfer function is not (to 1e-6) the real form of a complex filter.

    python-control's polynomial transfer functions of high-order filters with clustered
    poles near the unit circle (PFC's modes with several wind layers) lose precision; a
    state space does not.
    """


@dataclass(frozen=True, eq=False)
class _Filter:
    """``H(w) = num(w) / den(w) + sum_i res[i] w / (1 - poles[i] w)``, ``w = z**-1``.

    Transfer functions fill the polynomial part (``den[0] = 1``); state spaces fill the
    pole-residue part (``num = [D]``, ``den = [1]``), which stays accurate at orders where
    polynomial coefficients do not.
    """

    num: np.ndarray
    den: np.ndarray
    poles: np.ndarray
    residues: np.ndarray
    dt: float
    is_complex: bool

    @property
    def from_state_space(self) -> bool:
        return self.poles.size > 0


def _equal_length(num: np.ndarray, den: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Descending powers of ``z`` -> ascending powers of ``z**-1`` (same arrays, padded)."""
    num = np.trim_zeros(np.atleast_1d(np.asarray(num)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den)), "f")
    if den.size == 0:
        raise ValueError(f"{what} has a zero denominator")
    if num.size == 0:
        num = np.zeros(1, dtype=den.dtype)
    if num.size > den.size:
        raise ValueError(
            f"{what} is not causal (numerator degree {num.size - 1} > denominator degree "
            f"{den.size - 1}); a predictor may only use past measurements"
        )
    num = np.concatenate([np.zeros(den.size - num.size, dtype=num.dtype), num])
    return num, den


def _cancel_common_roots(
    num: np.ndarray, den: np.ndarray, *, tol: float = 1e-5
) -> tuple[np.ndarray, np.ndarray]:
    """Remove pole-zero pairs that coincide (the common denominator of a 2x2 real form).

    Coefficients are in powers of ``z**-1`` with equal lengths; the result keeps that form.
    """
    num = np.trim_zeros(num, "b")
    den = np.trim_zeros(den, "b")
    if num.size < 2 or den.size < 2:
        size = max(num.size, den.size, 1)
        return _pad_to(np.atleast_1d(num), size), _pad_to(np.atleast_1d(den), size)
    # Roots in z of sum c_j z^-j: the coefficients read as a polynomial in z.
    zeros, poles = list(np.roots(num)), list(np.roots(den))
    kept_poles = []
    for pole in poles:
        dist = [abs(pole - z) for z in zeros]
        j = int(np.argmin(dist)) if dist else -1
        if j >= 0 and dist[j] <= tol * max(1.0, abs(pole)):
            zeros.pop(j)
        else:
            kept_poles.append(pole)
    new_num = num[0] * np.poly(zeros) if zeros else num[:1]
    new_den = np.poly(kept_poles) if kept_poles else np.ones(1)
    size = max(new_num.size, new_den.size)
    return _pad_to(np.asarray(new_num, complex), size), _pad_to(np.asarray(new_den, complex), size)


# Evaluation points of the rotation-structure check of a 2x2 real form (cycles per frame).
_CHECK_FREQS = np.array([0.0123, 0.1789, 0.3311, -0.2417, 0.4561])


# Relative mismatch of the real form's entries above which the filter is rejected: a
# transfer function whose polynomial coefficients lost this much precision (high orders
# with clustered poles) gives meaningless margins.
_ROTATION_TOL = 1e-6


def _check_rotation(m: np.ndarray, what: str) -> None:
    """``m`` (n_points, 2, 2): the responses of a real form ``[[A, -B], [B, A]]``."""
    scale = float(np.max(np.abs(m))) + 1e-300
    mismatch = max(
        float(np.max(np.abs(m[:, 0, 0] - m[:, 1, 1]))),
        float(np.max(np.abs(m[:, 0, 1] + m[:, 1, 0]))),
    )
    if mismatch <= _ROTATION_TOL * scale:
        return
    raise FilterPrecisionError(
        f"{what} is 2x2 but its entries differ from the real form [[Re, -Im], [Im, Re]] of "
        f"a complex filter by {mismatch / scale:.2g} (relative). Either it is not that form "
        "(give a SISO filter per mode), or its polynomial coefficients lost precision (a "
        "high-order filter with clustered poles): then give the filter as a "
        "control.StateSpace (from transfer_function, or from a state_space(mode) method)"
    )


def _filter_from_tf(tf: Any, what: str) -> _Filter:
    shape = (tf.noutputs, tf.ninputs)
    if shape == (1, 1):
        num, den = _equal_length(
            np.asarray(tf.num[0][0], dtype=float), np.asarray(tf.den[0][0], dtype=float), what
        )
        is_complex = False
    elif shape == (2, 2):
        z = np.exp(2j * np.pi * _CHECK_FREQS)
        _check_rotation(np.array([np.asarray(tf(zz)).reshape(2, 2) for zz in z]), what)
        na, da = _equal_length(
            np.asarray(tf.num[0][0], dtype=float), np.asarray(tf.den[0][0], dtype=float), what
        )
        nb, db = _equal_length(
            np.asarray(tf.num[1][0], dtype=float), np.asarray(tf.den[1][0], dtype=float), what
        )
        shared = da.size == db.size and np.allclose(da / da[0], db / db[0], rtol=1e-12, atol=0)
        if shared:
            num, den = na / da[0] + 1j * (nb / db[0]), (da / da[0]).astype(complex)
        else:
            num = np.convolve(na, db) + 1j * np.convolve(nb, da)
            den = np.convolve(da, db).astype(complex)
        # The real form's entries share the denominator |d|^2 of H = n / d: cancel the
        # conjugate poles it adds, which n * conj(d) cancels too.
        n_before = np.trim_zeros(den, "b").size - 1
        num, den = _cancel_common_roots(num, den)
        n_cancelled = n_before - (np.trim_zeros(den, "b").size - 1)
        if shared and n_before % 2 == 0 and 0 < n_cancelled < n_before // 2:
            # Exactly half of the roots of |d|^2 cancel in exact arithmetic; fewer means
            # the coefficients no longer locate the (clustered) poles.
            raise FilterPrecisionError(
                f"{what}: only {n_cancelled} of the {n_before // 2} conjugate poles of its "
                "real form's denominator cancel (to 1e-5): its polynomial coefficients lost "
                "precision (a high-order filter with clustered poles near the unit circle). "
                "Give the filter as a control.StateSpace (from transfer_function, or from a "
                "state_space(mode) method)"
            )
        is_complex = True
    else:
        raise ValueError(
            f"{what} must be SISO (or the 2x2 real form of a complex filter), got "
            f"{shape[0]} outputs x {shape[1]} inputs"
        )
    if den[0] == 0:
        raise ValueError(f"{what} is not causal (leading denominator coefficient is zero)")
    num, den = num / den[0], den / den[0]
    if is_complex and not np.any(np.imag(num)) and not np.any(np.imag(den)):
        num, den, is_complex = num.real, den.real, False
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError(f"{what} has non-finite coefficients")
    empty = np.zeros(0, dtype=complex)
    return _Filter(num, den, empty, empty, float(tf.dt), is_complex)


def _ss_response(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """``C (z I - A)^-1 B + D`` at each ``z``: shape (len(z), outputs, inputs)."""
    eye = np.eye(a.shape[0])
    resolvent = np.linalg.solve(z[:, None, None] * eye - a, np.broadcast_to(b, (z.size, *b.shape)))
    return c @ resolvent + d


def _merge_poles(poles: np.ndarray, residues: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sum the residues of coinciding poles (a real pole of a complex mode's real form comes
    twice) and drop terms without residue (the conjugate twins of the real form)."""
    merged_p: list[complex] = []
    merged_r: list[complex] = []
    for pole, res in zip(poles, residues, strict=True):
        for i, other in enumerate(merged_p):
            if abs(pole - other) <= 1e-10 * max(1.0, abs(pole)):
                merged_r[i] += res
                break
        else:
            merged_p.append(complex(pole))
            merged_r.append(complex(res))
    p, r = np.array(merged_p, dtype=complex), np.array(merged_r, dtype=complex)
    keep = np.abs(r) > 1e-14 * max(float(np.max(np.abs(r), initial=0.0)), 1e-300)
    return p[keep], r[keep]


def _filter_from_ss(ss: Any, what: str) -> _Filter:
    import control

    shape = (ss.noutputs, ss.ninputs)
    a = np.asarray(ss.A, dtype=float)
    b = np.asarray(ss.B, dtype=float)
    c = np.asarray(ss.C, dtype=float)
    d = np.asarray(ss.D, dtype=float)
    if not all(np.all(np.isfinite(m)) for m in (a, b, c, d)):
        raise ValueError(f"{what} has non-finite matrices")
    z = np.exp(2j * np.pi * _CHECK_FREQS)
    direct = _ss_response(a, b, c, d, z)
    if shape == (1, 1):
        bc, cc, dc = b[:, 0].astype(complex), c[0].astype(complex), complex(d[0, 0])
        is_complex = False
        expected = direct[:, 0, 0]
    elif shape == (2, 2):
        _check_rotation(direct, what)
        # On (Re c, Im c): a real input drives column 0, so H = M00 + i M10.
        bc, cc, dc = b[:, 0].astype(complex), c[0] + 1j * c[1], complex(d[0, 0], d[1, 0])
        is_complex = bool(np.any(c[1]) or d[1, 0] != 0)
        expected = direct[:, 0, 0] + 1j * direct[:, 1, 0]
    else:
        raise ValueError(
            f"{what} must be SISO (or the 2x2 real form of a complex filter), got "
            f"{shape[0]} outputs x {shape[1]} inputs"
        )
    empty = np.zeros(0, dtype=complex)
    if a.shape[0] == 0:
        return _Filter(np.array([dc]), np.ones(1), empty, empty, float(ss.dt), is_complex)
    poles, vectors = np.linalg.eig(a)
    if np.linalg.cond(vectors) < 1e8:
        residues = (cc @ vectors) * np.linalg.solve(vectors, bc)
        poles, residues = _merge_poles(poles, residues)
        filt = _Filter(np.array([dc]), np.ones(1), poles, residues, float(ss.dt), is_complex)
        got = _evaluate(filt, 1.0 / z)
        if np.allclose(got, expected, rtol=1e-8, atol=1e-10 * np.max(np.abs(expected))):
            return filt
    # A defective state matrix (repeated poles): fall back to the polynomial form.
    return _filter_from_tf(control.ss2tf(ss), what)


def _filter_of(p: Predictor, mode: ModeLike, grid: GridName = "screen") -> _Filter:
    import control

    if not isinstance(p, Predictor):
        raise ValueError(
            f"p must be a fitted predictor (lf.Integrator, lf.PFC, ...), got {type(p).__name__}"
        )
    name = type(p).__name__
    if isinstance(p, BasePredictor):
        # The template's most accurate form (PFC: an exact state space).
        sys, what = p.filter_system(mode, grid=grid), f"{name}.filter_system"
    else:
        if grid != "screen":
            raise ValueError(
                f"grid={grid!r} needs a lqgfourier.BasePredictor with a declared mode grid; "
                f"{name} has the screen's modes only"
            )
        sys, what = p.transfer_function(mode), f"{name}.transfer_function"
    if not isinstance(sys, control.TransferFunction | control.StateSpace):
        raise ValueError(
            f"{what} must return a control.TransferFunction (or StateSpace), got "
            f"{type(sys).__name__}"
        )
    dt = sys.dt
    if dt is None or isinstance(dt, bool) or not dt or dt <= 0:
        raise ValueError(f"{what} must be discrete with a numeric dt > 0, got dt={dt!r}")
    if isinstance(sys, control.StateSpace):
        return _filter_from_ss(sys, what)
    return _filter_from_tf(sys, what)


def _lag_of(p: Predictor) -> int:
    return check_int(getattr(p, "lag", None), "p.lag", minimum=1)


def _shift(coeffs: np.ndarray, lag: int) -> np.ndarray:
    """Coefficients of ``z**-lag`` times the polynomial (last axis)."""
    pad = [(0, 0)] * (coeffs.ndim - 1) + [(lag, 0)]
    return np.pad(coeffs, pad)


def _pad_to(coeffs: np.ndarray, size: int) -> np.ndarray:
    pad = [(0, 0)] * (coeffs.ndim - 1) + [(0, size - coeffs.shape[-1])]
    return np.pad(coeffs, pad)


def _horner(coeffs: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_j coeffs[..., j] w**j``; ``coeffs`` (B, m) with ``w`` (B, F), or (m,) any ``w``."""
    if coeffs.ndim == 1:
        out = np.full(np.shape(w), coeffs[-1], dtype=complex)
        for c in coeffs[-2::-1]:
            out = out * w + c
        return out
    out = np.broadcast_to(coeffs[:, -1, None], w.shape).astype(complex)
    for j in range(coeffs.shape[1] - 2, -1, -1):
        out = out * w + coeffs[:, j, None]
    return out


def _evaluate(filt: _Filter, w: np.ndarray) -> np.ndarray:
    """``H(w)`` of one filter at ``w = z**-1`` (any shape)."""
    w = np.asarray(w, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = _horner(filt.num, w) / _horner(filt.den, w)
        for pole, res in zip(filt.poles, filt.residues, strict=True):
            h = h + res * w / (1.0 - pole * w)
    return h


@dataclass(frozen=True, eq=False)
class _Bank:
    """Filters of many modes, padded to common sizes, for vectorised evaluation."""

    num: np.ndarray  # (B, M)
    den: np.ndarray  # (B, M)
    poles: np.ndarray  # (B, P), padded with 0 (and residue 0)
    residues: np.ndarray  # (B, P)
    is_complex: np.ndarray  # (B,)
    dt: float

    @classmethod
    def of(cls, filters: Sequence[_Filter]) -> _Bank:
        size = max(max(f.num.size, f.den.size) for f in filters)
        n_poles = max(f.poles.size for f in filters)
        num = np.stack([_pad_to(f.num.astype(complex), size) for f in filters])
        den = np.stack([_pad_to(f.den.astype(complex), size) for f in filters])
        poles = np.stack([_pad_to(f.poles.astype(complex), n_poles) for f in filters])
        residues = np.stack([_pad_to(f.residues.astype(complex), n_poles) for f in filters])
        dts = {f.dt for f in filters}
        if len(dts) != 1:
            raise ValueError(f"the modes' transfer functions disagree on dt: {sorted(dts)}")
        flags = np.array([f.is_complex for f in filters])
        return cls(num, den, poles, residues, flags, dts.pop())

    def __len__(self) -> int:
        return int(self.num.shape[0])

    def take(self, rows: slice) -> _Bank:
        return _Bank(
            self.num[rows],
            self.den[rows],
            self.poles[rows],
            self.residues[rows],
            self.is_complex[rows],
            self.dt,
        )

    def evaluate(self, rows: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``H`` of modes ``rows`` at ``w``: shape (R, F), or (R,) for ``w`` of shape (R,)."""
        flat = w.ndim == 1
        if flat:
            w = w[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            h = _horner(self.num[rows], w) / _horner(self.den[rows], w)
            for j in range(self.poles.shape[1]):
                res = self.residues[rows, j, None]
                h = h + res * w / (1.0 - self.poles[rows, j, None] * w)
        return h[:, 0] if flat else h

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A realisation ``(A, B, C, D)`` per mode, (B, n, n), (B, n), (B, n), (B,)."""
        n_modes, size = self.num.shape
        m = size - 1  # observable canonical form of the polynomial part
        n_poles = self.poles.shape[1]
        n = m + n_poles
        a = np.zeros((n_modes, n, n), dtype=complex)
        b = np.zeros((n_modes, n), dtype=complex)
        c = np.zeros((n_modes, n), dtype=complex)
        d = self.num[:, 0] / self.den[:, 0]
        if m:
            den = self.den / self.den[:, :1]
            num = self.num / self.den[:, :1]
            a[:, :m, 0] = -den[:, 1:]
            a[:, np.arange(m - 1), np.arange(1, m)] = 1.0
            b[:, :m] = num[:, 1:] - den[:, 1:] * d[:, None]
            c[:, 0] = 1.0
        a[:, np.arange(m, n), np.arange(m, n)] = self.poles
        b[:, m:] = self.residues
        c[:, m:] = 1.0
        return a, b, c, d


def _loop_matrix(
    ss: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], lag: int, gain: float
) -> np.ndarray:
    """State matrix of ``x = z**-lag H`` under the feedback ``u = gain * x``.

    Its eigenvalues are the zeros of ``1 - gain * z**-lag H``: with ``gain = 1`` the poles
    of ``K`` and ``L``, with ``gain = 1 - g`` the closed-loop poles (module docstring).
    """
    a, b, c, d = ss
    n_modes, n = b.shape
    size = n + lag
    out = np.zeros((n_modes, size, size), dtype=complex)
    out[:, :n, :n] = a
    out[:, :n, size - 1] = gain * b  # H's input is the fed-back delay-line output
    out[:, n, :n] = c  # H's output enters the delay line
    out[:, n, size - 1] += gain * d
    if lag > 1:
        out[:, np.arange(n + 1, size), np.arange(n, size - 1)] = 1.0
    return out


def _loop_poles(bank: _Bank, lag: int, gain: float) -> np.ndarray:
    return np.linalg.eigvals(_loop_matrix(bank.state_space(), lag, gain))


def _check_freqs(freqs_hz: Any) -> np.ndarray:
    freqs = np.asarray(freqs_hz, dtype=float)
    if not np.all(np.isfinite(freqs)):
        raise ValueError("freqs_hz must be finite real frequencies in Hz")
    return freqs


def _check_gain(dm_gain: Any) -> float:
    return check_positive(dm_gain, "dm_gain")
