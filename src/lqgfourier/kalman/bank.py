"""A bank of steady-state Kalman predictors, one per mode, run vectorised over modes.

:class:`FilterBank` holds the complex steady-state filters of the reduced models of all
modes; a series runs in the filters' modal form (each mode's closed-loop matrix
diagonalised once, so the recursion splits into first-order recursions), described on the
theory page, docs/theory.rst. :func:`run_model` runs any :class:`StateSpaceModel` straight
from its matrices, as a slow reference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.validation import check_int
from .gains import model_gain, steady_state_gains
from .models import LayerModel, StateSpaceModel

__all__ = ["FilterBank", "FilterRun", "bank_from_gains", "filter_bank", "run_model"]


# Modes whose eigenvector matrix has a condition number above this run the direct update.
_MAX_CONDITION = 1e6


# Eigenvalues of F below this modulus are treated as memoryless (exactly 0 in theory).
_ZERO_EIGENVALUE = 1e-12


# Bytes of the (frames, states) recursion block of run(): it must stay in the L2 cache,
# the recursion is memory-bound (large blocks ran several times slower).
_BLOCK_BYTES = 2**19


@dataclass(frozen=True, eq=False)
class FilterBank:
    """Steady-state Kalman predictors of ``M`` modes (build with :func:`filter_bank`).

    Attributes
    ----------
    alpha : ndarray, complex, shape (M, L)
        AR(1) coefficients, zero-padded to the largest ``L``.
    gain : ndarray, complex, shape (M, L)
        Measurement-update gains ``K`` (zero on padding).
    lag : int
        Prediction horizon in frames.
    n_layers : ndarray of int, shape (M,)
        Number of AR(1) terms of each mode.
    """

    alpha: np.ndarray
    gain: np.ndarray
    lag: int
    n_layers: np.ndarray
    _output: np.ndarray = field(repr=False)  # H = alpha**lag, (M, L)
    _v: np.ndarray = field(repr=False)  # (M, L, L) eigenvectors of F (identity: direct)
    _vinv: np.ndarray = field(repr=False)
    _b: np.ndarray = field(repr=False)  # V^-1 K, (M, L)
    # Recursive modal states, flat (S,), scaled by their output weight c (z' = c z), so
    # that a mode's prediction is the plain sum of its states. The modes are permuted by
    # decreasing number of recursive states (``_perm``); slot j holds the j-th state of
    # the first ``_slot_size[j]`` permuted modes, so every slot is a contiguous prefix and
    # one gather and one scatter per block of frames do all the indexing (measured ~25 %
    # faster than gathering and scatter-adding per slot).
    _perm: np.ndarray = field(repr=False)
    _inverse_perm: np.ndarray = field(repr=False)
    _slot_size: np.ndarray = field(repr=False)
    _rec_row: np.ndarray = field(repr=False)  # owning mode of each flat state
    _rec_col: np.ndarray = field(repr=False)  # its position in L
    _rec_lambda: np.ndarray = field(repr=False)
    _rec_b: np.ndarray = field(repr=False)  # c * b
    _rec_c: np.ndarray = field(repr=False)  # c (to recover z = z' / c)
    _feedthrough: np.ndarray = field(repr=False)  # (M,): sum of c b over zero eigenvalues
    _direct: np.ndarray = field(repr=False)  # indices of the modes updated directly

    @property
    def n_modes(self) -> int:
        """Number of modes ``M``."""
        return int(self.alpha.shape[0])

    @property
    def n_direct(self) -> int:
        """Modes run with the direct update (ill-conditioned modal form)."""
        return int(self._direct.size)

    def initial_state(self) -> np.ndarray:
        """Zero filtered state, complex, shape (M, L)."""
        return np.zeros(self.alpha.shape, dtype=complex)

    def step(self, state: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One measurement update of every mode, in place.

        Parameters
        ----------
        state : ndarray, complex, shape (M, L)
            Filtered state ``x(t-1|t-1)``, replaced by ``x(t|t)``.
        y : ndarray, shape (M,)
            Measurements ``y(t)``.

        Returns
        -------
        ndarray, complex, shape (M,)
            ``phi(t + lag | t)``.
        """
        np.multiply(self.alpha, state, out=state)
        innovation = y - state.sum(axis=1)
        state += self.gain * innovation[:, None]
        return np.einsum("ml,ml->m", self._output, state)

    def start(
        self,
        state: np.ndarray | None = None,
        *,
        scale: np.ndarray | None = None,
        dtype: type | np.dtype = np.complex128,
    ) -> FilterRun:
        """Begin filtering a series that arrives in chunks.

        Parameters
        ----------
        state : ndarray, complex, shape (M, L), optional
            Initial filtered state (default zero); copied, not updated.
        scale : ndarray, shape (M,), optional
            Per-mode factor applied to the measurements first.
        dtype : {numpy.complex128, numpy.complex64}, optional
            Arithmetic of the recursion, as in :meth:`run`.

        Returns
        -------
        FilterRun

        Examples
        --------
        >>> import numpy as np
        >>> from lqgfourier.kalman import filter_bank, layer_model
        >>> bank = filter_bank([layer_model([0.9], [1.0], dt=1e-3)], lag=1)
        >>> run = bank.start()
        >>> run.advance(np.ones((2, 1))).real.round(6).ravel().tolist()
        [0.9, 0.9]
        """
        return FilterRun(self, state, scale=scale, dtype=dtype)

    def run(
        self,
        y: np.ndarray,
        state: np.ndarray | None = None,
        *,
        scale: np.ndarray | None = None,
        dtype: type | np.dtype = np.complex128,
    ) -> np.ndarray:
        """Filter a whole series, with the prediction after every frame.

        Parameters
        ----------
        y : ndarray, shape (T, M)
            Measurements, real or complex.
        state : ndarray, complex, shape (M, L), optional
            Initial filtered state (default zero); updated in place to the final state.
        scale : ndarray, shape (M,), optional
            Per-mode factor applied to ``y`` first (folded into the filter constants, so
            it costs nothing per frame).
        dtype : {numpy.complex128, numpy.complex64}, optional
            Arithmetic of the recursion. complex64 halves its memory traffic at a
            relative rounding of ~1e-6; the final state is kept in complex128.

        Returns
        -------
        ndarray, shape (T, M)
            ``out[t] = phi(t + lag | t)``, of type ``dtype``.
        """
        filt = self.start(state, scale=scale, dtype=dtype)
        out = filt.advance(y)
        if state is not None:
            state[:] = filt.state()
        return out


class FilterRun:
    """A :class:`FilterBank` filtering a series chunk by chunk, in modal coordinates.

    Created by :meth:`FilterBank.start`; :meth:`advance` takes the next frames and
    returns their predictions, :meth:`state` the filtered state ``x(t|t)`` after the last
    frame. Keeping the modal state between chunks lets a caller interleave the filter
    with other per-chunk work (the screen transforms of PFC) without converting the
    state back and forth.

    Parameters
    ----------
    bank : FilterBank
        The filters.
    state : ndarray, complex, shape (M, L), optional
        Initial filtered state (default zero); copied, not updated.
    scale : ndarray, shape (M,), optional
        Per-mode factor applied to the measurements first.
    dtype : {numpy.complex128, numpy.complex64}, optional
        Arithmetic of the recursion.

    Raises
    ------
    ValueError
        For another ``dtype``, or a ``state`` or ``scale`` of the wrong shape.
    """

    def __init__(
        self,
        bank: FilterBank,
        state: np.ndarray | None = None,
        *,
        scale: np.ndarray | None = None,
        dtype: type | np.dtype = np.complex128,
    ) -> None:
        dtype = np.dtype(dtype)
        if dtype not in (np.complex64, np.complex128):
            raise ValueError(f"dtype must be complex64 or complex128, got {dtype}")
        m = bank.n_modes
        factor = np.ones(m) if scale is None else np.asarray(scale, dtype=float)
        if factor.shape != (m,):
            raise ValueError(f"scale must have shape ({m},), got {factor.shape}")
        x = bank.initial_state() if state is None else np.array(state, dtype=complex)
        if x.shape != bank.alpha.shape:
            raise ValueError(f"state must have shape {bank.alpha.shape}, got {x.shape}")
        rows, cols = bank._rec_row, bank._rec_col
        z_true = np.einsum("mij,mj->mi", bank._vinv, x)[rows, cols]
        self.bank = bank
        self.dtype = dtype
        self._factor = factor
        self._z = (z_true * bank._rec_c).astype(dtype)
        self._lam = bank._rec_lambda.astype(dtype)
        self._b = (bank._rec_b * factor[rows]).astype(dtype)
        self._feed = (bank._feedthrough * factor)[bank._perm].astype(dtype)
        self._bounds = np.concatenate([[0], np.cumsum(bank._slot_size)]).astype(int)
        self._x_direct = x[bank._direct]
        self._direct_pos = bank._inverse_perm[bank._direct]
        self._y_last = np.zeros(m, dtype=complex)
        self._block = max(4, min(256, _BLOCK_BYTES // (dtype.itemsize * max(1, rows.size))))
        self._drive = np.empty((self._block, rows.size), dtype=dtype)
        self._tmp = np.empty(rows.size, dtype=dtype)
        self._slots = tuple(
            zip(
                bank._slot_size.tolist(),
                self._bounds[:-1].tolist(),
                self._bounds[1:].tolist(),
                strict=True,
            )
        )
        self._pred = np.empty(m, dtype=dtype)

    def advance(self, y: np.ndarray) -> np.ndarray:
        """Filter the next frames.

        Parameters
        ----------
        y : ndarray, shape (T, M)
            Measurements, real or complex.

        Returns
        -------
        ndarray, shape (T, M)
            ``out[t] = phi(t + lag | t)``, of the run's ``dtype``.

        Raises
        ------
        ValueError
            If ``y`` is not ``(T, M)``.
        """
        bank = self.bank
        y = np.asarray(y)
        m = bank.n_modes
        if y.ndim != 2 or y.shape[1] != m:
            raise ValueError(f"y must be (T, {m}), got shape {y.shape}")
        if y.shape[0] == 1 and not bank._direct.size:
            return self._advance_one(y[0])[None]
        out = np.empty(y.shape, dtype=self.dtype)
        if y.shape[0] == 0:
            return out
        lam, b, z, tmp = self._lam, self._b, self._z, self._tmp
        slots = tuple(zip(bank._slot_size, self._bounds[:-1], self._bounds[1:], strict=True))
        direct = bank._direct
        for start in range(0, y.shape[0], self._block):
            block = y[start : start + self._block]
            n = block.shape[0]
            d = self._drive[:n]
            permuted = np.take(block, bank._perm, axis=1).astype(self.dtype, copy=False)
            for size, lo, hi in slots:
                np.multiply(permuted[:, :size], b[lo:hi], out=d[:, lo:hi])
            np.multiply(lam, z, out=tmp)
            d[0] += tmp
            for t in range(1, n):
                np.multiply(lam, d[t - 1], out=tmp)
                d[t] += tmp
            z = d[-1].copy()
            pred = permuted * self._feed
            for size, lo, hi in slots:
                pred[:, :size] += d[:, lo:hi]
            if direct.size:
                pred[:, self._direct_pos] = _direct_run(
                    bank, block[:, direct] * self._factor[direct], self._x_direct
                )
            np.take(pred, bank._inverse_perm, axis=1, out=out[start : start + n])
        self._z = z
        self._y_last = np.asarray(y[-1], dtype=complex)
        return out

    def _advance_one(self, y: np.ndarray) -> np.ndarray:
        """:meth:`advance` for one frame without direct modes: few, allocation-light ops."""
        bank, z, drive, pred = self.bank, self._z, self._tmp, self._pred
        self._y_last = np.array(y, dtype=complex)
        y = y.astype(self.dtype, copy=False)
        # z <- lambda z + b y, the measurement gathered onto the states (slot layout).
        np.take(y, bank._rec_row, out=drive, mode="clip")  # clip: unbuffered
        # Operand order as in the block path: numpy's complex SIMD product is not
        # commutative to the last bit, and step() must equal predict() exactly.
        np.multiply(drive, self._b, out=drive)
        np.multiply(self._lam, z, out=z)
        z += drive
        np.take(y, bank._perm, out=pred, mode="clip")
        np.multiply(pred, self._feed, out=pred)
        for size, lo, hi in self._slots:
            pred[:size] += z[lo:hi]
        return np.take(pred, bank._inverse_perm)

    def state(self) -> np.ndarray:
        """The filtered state ``x(t|t)`` after the last frame, complex, shape (M, L).

        Modal states that never reach the output (zero output weight) are returned as
        zero: they are unobservable, so the predictions that follow are unchanged.
        """
        bank = self.bank
        rows, cols = bank._rec_row, bank._rec_col
        # Memoryless modal states equal b y at the last frame.
        z_all = bank._b * (self._y_last * self._factor)[:, None]
        observable = bank._rec_c != 0
        z_all[rows[observable], cols[observable]] = (
            self._z[observable].astype(complex) / bank._rec_c[observable]
        )
        x = np.einsum("mij,mj->mi", bank._v, z_all)
        x[bank._direct] = self._x_direct
        return x


def _direct_run(bank: FilterBank, y: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Direct update of the modes ``bank._direct`` (``state`` in place)."""
    alpha = bank.alpha[bank._direct]
    gain = bank.gain[bank._direct]
    output = bank._output[bank._direct]
    out = np.empty(y.shape, dtype=complex)
    for t in range(y.shape[0]):
        np.multiply(alpha, state, out=state)
        state += gain * (y[t] - state.sum(axis=1))[:, None]
        out[t] = np.einsum("ml,ml->m", output, state)
    return out


def filter_bank(models: Sequence[LayerModel], *, lag: int = 2) -> FilterBank:
    """Steady-state filters of many modes' reduced models, ready for :meth:`FilterBank.run`.

    The gains come from the vectorised DARE solver
    :func:`lqgfourier.kalman.steady_state_gains`.

    Parameters
    ----------
    models : sequence of LayerModel
        One per mode.
    lag : int, optional
        Prediction horizon in frames (default 2).

    Returns
    -------
    FilterBank

    Raises
    ------
    ValueError
        If ``models`` is empty or ``lag < 1``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.kalman import filter_bank
    >>> from lqgfourier.kalman import layer_model
    >>> bank = filter_bank([layer_model([0.9], [1.0], dt=1e-3)], lag=1)
    >>> bank.run(np.ones((3, 1))).real.round(6).ravel().tolist()  # K = 1: 0.9 * y
    [0.9, 0.9, 0.9]
    """
    lag = check_int(lag, "lag", minimum=1)
    if not models:
        raise ValueError("models is empty; pass one LayerModel per mode")
    n_layers = np.array([m.n_layers for m in models])
    width = int(n_layers.max())
    alpha = np.zeros((len(models), width), dtype=complex)
    sigma2 = np.zeros((len(models), width))
    for i, model in enumerate(models):
        alpha[i, : model.n_layers] = model.alpha
        sigma2[i, : model.n_layers] = model.sigma2
    noise = np.array([m.noise_var for m in models])
    gains = steady_state_gains(alpha, sigma2, noise)
    return bank_from_gains(alpha, gains.gain, lag=lag)


def bank_from_gains(alpha: np.ndarray, gain: np.ndarray, *, lag: int) -> FilterBank:
    """A :class:`FilterBank` from padded AR(1) coefficients and their gains.

    Parameters
    ----------
    alpha : ndarray, complex, shape (M, L)
        AR(1) coefficients, zero-padded.
    gain : ndarray, complex, shape (M, L)
        Measurement-update gains (e.g. :attr:`BatchGains.gain`), zero on padding.
    lag : int
        Prediction horizon in frames.

    Returns
    -------
    FilterBank

    Raises
    ------
    ValueError
        If the arrays are not ``(M, L)`` of one shape, or ``lag < 1``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.kalman import bank_from_gains
    >>> bank = bank_from_gains(np.array([[0.9]]), np.array([[1.0]]), lag=1)
    >>> bank.run(np.ones((2, 1))).real.round(6).ravel().tolist()
    [0.9, 0.9]
    """
    lag = check_int(lag, "lag", minimum=1)
    alpha = np.asarray(alpha, dtype=complex)
    gain = np.asarray(gain, dtype=complex)
    if alpha.ndim != 2 or gain.shape != alpha.shape:
        raise ValueError(
            f"alpha and gain must be (M, L) of one shape, got {alpha.shape}, {gain.shape}"
        )
    n_layers = ((alpha != 0) | (gain != 0)).sum(axis=1)
    return _assemble(alpha, gain, n_layers, lag)


def _assemble(alpha: np.ndarray, gain: np.ndarray, n_layers: np.ndarray, lag: int) -> FilterBank:
    n_modes, width = alpha.shape
    output = alpha**lag
    # F = (I - K 1^T) diag(alpha); padding rows and columns are zero.
    f = (np.eye(width)[None] - gain[:, :, None]) * alpha[:, None, :]
    lam, v = np.linalg.eig(f)
    with np.errstate(all="ignore"):
        cond = np.linalg.cond(v)
    direct = ~np.isfinite(cond) | (cond > _MAX_CONDITION)
    v = np.where(direct[:, None, None], np.eye(width), v)
    vinv = np.linalg.inv(v)
    b = np.einsum("mij,mj->mi", vinv, gain)
    c = np.einsum("mj,mji->mi", output, v)
    recursive = (np.abs(lam) > _ZERO_EIGENVALUE) & ~direct[:, None]
    feedthrough = np.where(direct, 0.0, np.sum(np.where(recursive, 0.0, c * b), axis=1))
    counts = recursive.sum(axis=1)
    perm = np.argsort(-counts, kind="stable")
    inverse_perm = np.empty_like(perm)
    inverse_perm[perm] = np.arange(n_modes)
    slot_size = np.array([int((counts > j).sum()) for j in range(int(counts.max(initial=0)))])
    ranks = np.cumsum(recursive, axis=1) - 1
    rows_list, cols_list = [], []
    for j, size in enumerate(slot_size):
        modes = perm[:size]
        rows_list.append(modes)
        cols_list.append(np.argmax(recursive[modes] & (ranks[modes] == j), axis=1))
    rows = np.concatenate(rows_list) if rows_list else np.zeros(0, dtype=int)
    cols = np.concatenate(cols_list) if cols_list else np.zeros(0, dtype=int)
    rec_c = c[rows, cols]
    return FilterBank(
        alpha=alpha,
        gain=gain,
        lag=lag,
        n_layers=n_layers,
        _output=output,
        _v=v,
        _vinv=vinv,
        _b=b,
        _perm=perm,
        _inverse_perm=inverse_perm,
        _slot_size=slot_size.astype(int),
        _rec_row=rows,
        _rec_col=cols,
        _rec_lambda=lam[rows, cols],
        _rec_b=b[rows, cols] * rec_c,
        _rec_c=rec_c,
        _feedthrough=feedthrough,
        _direct=np.flatnonzero(direct),
    )


def run_model(
    model: StateSpaceModel,
    y: np.ndarray,
    *,
    commands: np.ndarray | None = None,
    method: str = "scipy",
) -> np.ndarray:
    """Steady-state filter of one :class:`StateSpaceModel`, straight from its matrices.

    ``x(t|t) = (I - K C)(A x(t-1|t-1) + G d(t-1)) + K y(t)`` and the output
    ``H x(t|t)``, from a zero state. Slow (a Python loop over frames); for tests and
    small examples.

    Parameters
    ----------
    model : StateSpaceModel
        The model (:func:`reduced_model` or :func:`study_model`).
    y : ndarray, shape (T,)
        Measurements (for the study model, ``y(t) = phi(t-1) - d(t-1) + v``).
    commands : ndarray, shape (T,), optional
        Known inputs ``d(t)`` (DM commands, study model); zero by default.
    method : {"scipy", "control"}, optional
        DARE solver (see :func:`lqgfourier.kalman.steady_state_gain`).

    Returns
    -------
    ndarray, complex, shape (T,)
        ``out[t] = H x(t|t)``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.kalman import layer_model, reduced_model, run_model
    >>> m = reduced_model(layer_model([0.9], [1.0], dt=1e-3), lag=1)
    >>> run_model(m, np.ones(2)).real.round(6).tolist()  # K = 1: 0.9 * y
    [0.9, 0.9]
    """
    y = np.asarray(y)
    d = np.zeros(y.shape[0]) if commands is None else np.asarray(commands)
    k = model_gain(model, method=method).gain  # type: ignore[arg-type]
    x = np.zeros((model.n_states, 1), dtype=complex)
    out = np.empty(y.shape[0], dtype=complex)
    prev_d = 0.0
    for t in range(y.shape[0]):
        prior = model.A @ x + model.G * prev_d
        x = prior + k * (y[t] - (model.C @ prior)[0, 0])
        out[t] = (model.H @ x)[0, 0]
        prev_d = d[t]
    return out
