r"""Empirical orthogonal functions: the regularised linear history filter.

The EOF predictor [GuyonMales2017]_ estimates the frame ``lag`` steps ahead as a linear
function of the ``n_history`` newest frames,

.. math:: \hat x(t + \text{lag}) = F\, h(t), \qquad
          h(t) = [x(t), x(t-1), \dots, x(t - n + 1)], \qquad
          F = P D^T (D D^T + \alpha I)^{-1},

learnt from training data by regularised least squares (the reference study
[Fowler2022]_: ``alpha = 1``, ``n_history = 3``, 60 000 training vectors). The *global*
EOF regresses every pupil pixel on all pupil pixels of the history; the *local* EOF
(``local_radius=r``) regresses each pixel on the pixels within ``r`` of it only, the
spatially localised filter of [GuyonMales2017]_: far fewer parameters, so it learns from
far fewer frames. The numerical core is :mod:`lqgfourier.eof`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ..core.data import DataSet, Screens
from ..core.validation import check_int, check_positive
from ..eof.cvxpy_form import CvxpyRidge, solve_local_cvxpy
from ..eof.filter import compile_filter, fir_blocks, fir_transfer_function, mode_fir
from ..eof.geometry import neighbor_indices, square_tiles
from ..eof.normal_equations import history_normal_equations, local_normal_equations
from ..eof.products import DEFAULT_CHUNK
from ..eof.ridge import regularisation, solve_ridge, solve_ridge_batched
from .base import BasePredictor, ModeLike

if TYPE_CHECKING:
    import control

__all__ = ["EOF"]


# Above this many unknowns the cvxpy formulation is refused (it would take minutes to
# hours and tens of GB); the closed form does the same problem in seconds.
_CVXPY_MAX_VARIABLES = 200_000


# frequency_response_matrix refuses to allocate more complex values than this (1.6 GB).
_MAX_RESPONSE_ELEMENTS = 100_000_000


class EOF(BasePredictor):
    r"""EOF predictor: a regularised linear filter on the ``n_history`` newest frames.

    Fits ``F = P D^T (D D^T + alpha I)^{-1}`` [GuyonMales2017]_ [Fowler2022]_, where the
    columns of ``D`` are the history vectors ``h(t) = [x(t), ..., x(t - n_history + 1)]``
    of the training frames and those of ``P`` the targets ``x(t + lag)``. On
    :class:`~lqgfourier.Screens` the features are the pupil pixels (``screens.pupil``)
    in C order; on :class:`~lqgfourier.Modes` the columns (real or complex; complex modes
    use ``D^H``).

    The default solver streams ``D D^T`` and ``P D^T`` over chunks of frames without ever
    building ``D`` (a 90 000-frame ``.npy`` memmap works), in float64 whatever the
    frames' dtype (float32 normal equations lose the information of nearly collinear
    frames), and solves by Cholesky (:func:`lqgfourier.eof.solve_ridge`).

    Parameters
    ----------
    lag : int, optional
        Frames between the newest history frame and the predicted frame, ``>= 1``
        (default 2).
    n_history : int, optional
        Frames in the history vector, ``>= 1`` (default 3).
    alpha : float, optional
        Ridge regularisation ``>= 0`` (default 1.0, the study's). With
        ``alpha_scale="absolute"`` it is added to ``D D^T``, whose unit is the data's
        unit squared times samples (nm^2 x samples for screens in nm): ``alpha = 1`` is
        negligible for atmospheric screens. With ``alpha_scale="relative"`` it is a
        fraction of the mean eigenvalue of ``D D^T`` (``trace / n_features``), scale-free.
    alpha_scale : {"absolute", "relative"}, optional
        Unit of ``alpha`` (default ``"absolute"``).
    local_radius : int, optional
        None (default): global EOF. An integer ``r >= 0``: local EOF, each pupil pixel
        predicted from the pupil pixels within ``r`` pixels along each axis (a
        ``(2r + 1) x (2r + 1)`` patch) in each history frame. Every pixel has its own
        small system; all are formed and solved in one vectorised pass. On Modes only
        ``r = 0`` exists: each mode predicted from its own history (a diagonal filter).
    solver : {"cholesky", "cvxpy"}, optional
        ``"cholesky"`` (default): closed form. ``"cvxpy"``: the same problem as a
        DPP-compliant cvxpy problem in Gram-matrix form
        (:class:`lqgfourier.eof.CvxpyRidge`), which accepts ``l1`` and
        ``max_gain``; refitting with another ``alpha`` on the same data reuses the
        compiled problem. It suits small modal problems and local filters (one compiled
        problem re-solved per pixel), not the full-size global screen problem (refused
        above 200 000 unknowns). Real data only.
    l1 : float, optional
        L1 penalty ``l1 * sum |F|`` (cvxpy only; same unit as an absolute ``alpha``, or
        relative to the mean eigenvalue with ``alpha_scale="relative"``). Default 0.
    max_gain : float, optional
        Bound on ``|H_ab(exp(i w))|`` for every input/output entry of the FIR filter
        on 64 frequencies in ``[0, pi]`` (cvxpy only). Default None.
    dtype : {numpy.float64, numpy.float32}, optional
        Precision of the filter applied in :meth:`predict` and :meth:`step` (default
        float64; float32 halves the memory traffic). Fitting is always float64; a
        change of ``dtype`` after fitting takes effect without refitting.
    chunk : int, optional
        Frames per chunk when streaming in :meth:`fit` and :meth:`predict` (default
        4096): bounds the temporaries to ``chunk x n_features`` values.
    progress : bool, optional
        A tqdm progress bar over the training frames in :meth:`fit` (default False; the
        battle turns it on for the long global fits).

    Attributes
    ----------
    coef_ : ndarray
        Global: the filter ``F``, shape ``(p, n_history * p)``, block ``j`` (columns
        ``j p .. (j+1) p``) multiplying ``x(t - j)``. Local: shape
        ``(p, n_history, a)``, the weight of neighbour ``neighbors_[q, m]`` of history
        frame ``j`` for pixel ``q``.
    neighbors_ : ndarray of int, shape (p, a), or None
        Local EOF: feature index of each neighbour, -1 outside the pupil.
    alpha_ : float or ndarray
        Absolute regularisation used (per pixel for a local EOF).
    n_features_ : int
        ``p``: pupil pixels, or modes.
    n_samples_ : int
        Training samples ``n_frames - lag - n_history + 1``.
    kind_, frame_shape_, dt_, pupil_, diameter_
        Layout of the training data (see :class:`~lqgfourier.BasePredictor`).

    Notes
    -----
    ``predict(data)[t]`` uses frames ``<= t - lag``; the first ``lag + n_history - 1``
    frames are NaN (warm-up). Outside the pupil the prediction of a valid frame is 0
    (not NaN, so that :func:`lqgfourier.replay` scores every valid frame; its masks lie
    inside the pupil).

    References
    ----------
    .. [GuyonMales2017] O. Guyon, J. Males, "Adaptive optics predictive control with
       empirical orthogonal functions (EOFs)", arXiv:1707.00570 (2017).
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls: a comparison of Fourier and empirical orthogonal function
       predictive control", Proc. SPIE 12185 (2022).

    Examples
    --------
    A noiseless AR(2) series, ``x(t) = 1.6 x(t-1) - 0.8 x(t-2)``, is predicted exactly:

    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> x = np.zeros(400)
    >>> x[:2] = 1.0, 0.5
    >>> for t in range(2, 400):
    ...     x[t] = 1.6 * x[t - 1] - 0.8 * x[t - 2]
    >>> data = lf.Modes(x[:, None], dt=1e-3)
    >>> eof = lf.EOF(lag=1, n_history=2, alpha=0.0).fit(data[:200])
    >>> np.round(eof.coef_, 6).tolist()
    [[1.6, -0.8]]
    >>> pred = eof.predict(data[200:])
    >>> bool(np.isnan(pred[:2]).all() and np.allclose(pred[2:], data[200:].values[2:]))
    True
    """

    coef_: np.ndarray
    alpha_: float | np.ndarray

    def __init__(
        self,
        *,
        lag: int = 2,
        n_history: int = 3,
        alpha: float = 1.0,
        alpha_scale: Literal["absolute", "relative"] = "absolute",
        local_radius: int | None = None,
        solver: Literal["cholesky", "cvxpy"] = "cholesky",
        l1: float = 0.0,
        max_gain: float | None = None,
        dtype: Any = np.float64,
        chunk: int = DEFAULT_CHUNK,
        progress: bool = False,
    ) -> None:
        self.lag = lag
        self.n_history = n_history
        self.alpha = alpha
        self.alpha_scale = alpha_scale
        self.local_radius = local_radius
        self.solver = solver
        self.l1 = l1
        self.max_gain = max_gain
        self.dtype = dtype
        self.chunk = chunk
        self.progress = progress

    # -- hyperparameters -------------------------------------------------------------------
    def _validated(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "lag": self._validated_lag(),
            "n_history": check_int(self.n_history, "n_history", minimum=1),
            "alpha": check_positive(self.alpha, "alpha", allow_zero=True),
            "chunk": check_int(self.chunk, "chunk", minimum=1),
            "l1": check_positive(self.l1, "l1", allow_zero=True),
        }
        if self.alpha_scale not in ("absolute", "relative"):
            raise ValueError(
                f"alpha_scale must be 'absolute' or 'relative', got {self.alpha_scale!r}"
            )
        if self.solver not in ("cholesky", "cvxpy"):
            raise ValueError(f"solver must be 'cholesky' or 'cvxpy', got {self.solver!r}")
        if self.local_radius is not None:
            check_int(self.local_radius, "local_radius", minimum=0)
        out["max_gain"] = (
            None if self.max_gain is None else check_positive(self.max_gain, "max_gain")
        )
        if self.solver == "cholesky" and (out["l1"] > 0 or out["max_gain"] is not None):
            raise ValueError("l1 and max_gain need solver='cvxpy'; the closed form has neither")
        try:
            dtype = np.dtype(self.dtype)
        except TypeError:
            dtype = None
        if dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"dtype must be numpy.float64 or numpy.float32, got {self.dtype!r}")
        out["dtype"] = dtype
        return out

    def _check_params(self) -> None:
        self._validated()

    # -- fitting ---------------------------------------------------------------------------
    def _fit(self, data: DataSet) -> None:
        params = self._validated()
        frames = data.array
        mask = data.pupil if isinstance(data, Screens) else None
        complex_data = np.iscomplexobj(frames)
        if self.local_radius not in (None, 0) and not isinstance(data, Screens):
            raise ValueError(
                f"local_radius={self.local_radius} needs Screens (pixels); Modes have no "
                "spatial layout: use local_radius=None (global) or 0 (each mode from its "
                "own history)"
            )
        if self.solver == "cvxpy" and complex_data:
            raise ValueError(
                "solver='cvxpy' takes real data only; use solver='cholesky' for complex modes"
            )
        p = int(mask.sum()) if mask is not None else int(frames.shape[1])
        if self.solver == "cvxpy" and self.local_radius is None:
            unknowns = p * p * params["n_history"]
            if unknowns > _CVXPY_MAX_VARIABLES:
                raise ValueError(
                    f"solver='cvxpy' would have {unknowns} unknowns (limit "
                    f"{_CVXPY_MAX_VARIABLES}); use solver='cholesky', or a local EOF"
                )
        self.n_features_ = p
        self.neighbors_: np.ndarray | None = None
        if self.local_radius is None:
            self._fit_global(frames, mask, params)
        else:
            self._fit_local(frames, mask, params)
        self.n_history_ = params["n_history"]
        self._lag = params["lag"]  # predict uses the lag the filter was fitted for
        self._compile()

    def _fit_global(self, frames: Any, mask: np.ndarray | None, params: dict[str, Any]) -> None:
        ne = history_normal_equations(
            frames,
            lag=params["lag"],
            n_history=params["n_history"],
            mask=mask,
            chunk=params["chunk"],
            progress=bool(self.progress),
        )
        self.n_samples_ = ne.n_samples
        if self.solver == "cholesky":
            self.coef_, self.alpha_ = solve_ridge(
                ne.gram,
                ne.cross,
                alpha=params["alpha"],
                alpha_scale=self.alpha_scale,
                n_samples=ne.n_samples,
                overwrite=True,
            )
            return
        n_targets, n_features = ne.cross.shape
        alpha_abs = float(regularisation(ne.gram, params["alpha"], self.alpha_scale))
        l1_abs = float(regularisation(ne.gram, params["l1"], self.alpha_scale))
        if params["alpha"] == 0 and ne.n_samples < n_features and params["l1"] == 0:
            raise ValueError(
                f"alpha=0 needs at least as many training samples as features "
                f"({n_features}), got {ne.n_samples}; pass more training frames or alpha > 0"
            )
        problem = self._cvxpy_problem(n_targets, n_features, params, data_parameters=False)
        self.coef_ = problem.solve(ne.gram, ne.cross, alpha=alpha_abs, l1=l1_abs)
        self.alpha_ = alpha_abs

    def _fit_local(self, frames: Any, mask: np.ndarray | None, params: dict[str, Any]) -> None:
        if mask is None:  # Modes, radius 0: each mode is its own only neighbour
            neighbors = np.arange(self.n_features_)[:, None]
            tiles = np.arange(self.n_features_)
        else:
            radius = int(self.local_radius)  # type: ignore[arg-type]
            neighbors = neighbor_indices(mask, radius)
            tiles = square_tiles(mask, radius)
        ne = local_normal_equations(
            frames,
            neighbors,
            lag=params["lag"],
            n_history=params["n_history"],
            mask=mask,
            tiles=tiles,
            chunk=params["chunk"],
            progress=bool(self.progress),
        )
        self.n_samples_ = ne.n_samples
        valid = ne.valid
        if self.solver == "cholesky":
            coef, alpha_abs = solve_ridge_batched(
                ne.gram,
                ne.cross,
                alpha=params["alpha"],
                alpha_scale=self.alpha_scale,
                valid=valid,
                n_samples=ne.n_samples,
            )
        else:
            alpha_abs = regularisation(ne.gram, params["alpha"], self.alpha_scale, valid=valid)
            l1_abs = regularisation(ne.gram, params["l1"], self.alpha_scale, valid=valid)
            if (
                params["alpha"] == 0
                and params["l1"] == 0
                and ne.n_samples < int(valid.sum(1).max())
            ):
                raise ValueError(
                    f"alpha=0 needs at least as many training samples as features, got "
                    f"{ne.n_samples}; pass more training frames or alpha > 0"
                )
            problem = self._cvxpy_problem(1, ne.cross.shape[1], params, data_parameters=True)
            coef = solve_local_cvxpy(problem, ne.gram, ne.cross, valid, alpha_abs, l1_abs)
        p, a = neighbors.shape
        self.coef_ = coef.reshape(p, params["n_history"], a)
        self.neighbors_ = neighbors
        self.alpha_ = alpha_abs

    def _cvxpy_problem(
        self, n_targets: int, n_features: int, params: dict[str, Any], *, data_parameters: bool
    ) -> CvxpyRidge:
        # The compiled problem is kept between fits: refitting with another alpha (or,
        # for local filters, other data of the same size) only updates parameters.
        key = (
            n_targets,
            n_features,
            params["n_history"],
            params["l1"] > 0,
            params["max_gain"],
            data_parameters,
        )
        cache = getattr(self, "_cvxpy_cache", None)
        if cache is None or cache[0] != key:
            problem = CvxpyRidge(
                n_targets,
                n_features,
                n_history=params["n_history"],
                l1=params["l1"] > 0,
                max_gain=params["max_gain"],
                data_parameters=data_parameters,
            )
            self._cvxpy_cache = (key, problem)
        return self._cvxpy_cache[1]

    # -- applying the filter ---------------------------------------------------------------
    def _compile(self) -> None:
        # The filter in the compute dtype; again after a change of ``dtype`` (no refit).
        dtype = self._validated()["dtype"]
        self._compiled_for = dtype
        cdtype = np.result_type(dtype, np.complex64) if np.iscomplexobj(self.coef_) else dtype
        self._dtype = np.dtype(cdtype)
        self._filter = compile_filter(self.coef_, self.neighbors_, self.n_history_, cdtype)

    def _ensure_compiled(self) -> None:
        if np.dtype(self.dtype) != self._compiled_for:
            self._compile()
            self.reset()

    def _apply(self, history: np.ndarray, m: int) -> np.ndarray:
        """Predictions ``(m, p)`` from ``history`` frames ``(m + n - 1, p)``.

        Row ``i`` uses history rows ``i + n - 1 - j`` for ``j = 0 .. n - 1``.
        """
        n = self.n_history_
        if self.neighbors_ is None:
            stacked = np.concatenate([history[n - 1 - j : n - 1 - j + m] for j in range(n)], 1)
            return stacked @ self._filter.T
        stacked = np.concatenate([history[n - 1 - j : n - 1 - j + m].T for j in range(n)], 0)
        return (self._filter @ stacked).T

    def _features(self, array: np.ndarray) -> np.ndarray:
        """Features ``(m, p)`` of frames ``array`` in the compute dtype."""
        block = np.asarray(array)
        if self.kind_ == "screens":
            block = block[:, self.pupil_]
        return block.astype(self._dtype, copy=False)

    def _predict(self, data: DataSet) -> np.ndarray:
        # NaN for the first lag + n_history - 1 frames; 0 outside the pupil.
        self._ensure_compiled()
        out = self._nan_output(data)
        n, lag = self.n_history_, self._lag
        first = n - 1 + lag
        n_frames = data.n_frames
        if n_frames <= first:
            return out
        if self.kind_ == "screens":
            out[first:] = 0.0
        chunk = check_int(self.chunk, "chunk", minimum=1)
        # t is the newest history frame; its prediction goes to t + lag.
        for c0 in range(n - 1, n_frames - lag, chunk):
            c1 = min(n_frames - lag, c0 + chunk)
            history = self._features(data.array[c0 - (n - 1) : c1])
            prediction = self._apply(history, c1 - c0)
            if self.kind_ == "screens":
                out[c0 + lag : c1 + lag, self.pupil_] = prediction
            else:
                out[c0 + lag : c1 + lag] = prediction
        return out

    def _step(self, frame: np.ndarray) -> np.ndarray:
        # NaN until n_history frames have been pushed; then what predict gives.
        self._ensure_compiled()
        x = frame[self.pupil_] if self.kind_ == "screens" else frame
        # The buffer is the stacked history [x(t), x(t-1), ...]: shift by one frame.
        buffer = self._buffer
        buffer[self.n_features_ :] = buffer[: -self.n_features_].copy()
        buffer[: self.n_features_] = x
        self._n_pushed += 1
        dtype = np.result_type(frame.dtype, self._dtype, np.float64)
        if self._n_pushed < self.n_history_:
            return np.full(self.frame_shape_, np.nan, dtype=dtype)
        y = self._filter @ buffer
        if self.kind_ == "screens":
            out = np.zeros(self.frame_shape_, dtype=dtype)
            out[self.pupil_] = y
            return out
        return y.astype(dtype)

    def _reset(self) -> None:
        self._buffer = np.zeros(self.n_history_ * self.n_features_, dtype=self._dtype)
        self._n_pushed = 0

    # -- frequency domain ------------------------------------------------------------------
    def fir_coefficients(self) -> np.ndarray:
        """The filter as dense blocks ``F_j``, shape ``(n_history, p, p)``.

        ``prediction(t + lag) = sum_j F_j x(t - j)`` over the features (pupil pixels in C
        order, or modes). For a local EOF the blocks are mostly zero.

        Returns
        -------
        ndarray, shape (n_history, p, p)
        """
        self._check_fitted()
        return fir_blocks(self.coef_, self.neighbors_, self.n_history_)

    def mode_coefficients(self, mode: ModeLike) -> np.ndarray:
        """The per-mode FIR coefficients ``h_j`` of ``H(z) = sum_j h_j z^-j``.

        For Modes, the diagonal entry ``F_j[m, m]`` (cross couplings left out); for
        Screens, the projection of the filter on the screen's Fourier mode ``(k, l)``
        (:func:`lqgfourier.eof.filter.mode_fir`, an approximation at the pupil edge).

        Parameters
        ----------
        mode : (k, l) or int
            A Fourier mode of the screen, or a column index for Modes.

        Returns
        -------
        ndarray, shape (n_history,)
            Complex for Screens (real for self-conjugate modes) and complex modes.
        """
        checked = self._model_mode(mode, "screen")
        if isinstance(checked, int):
            return self.fir_coefficients()[:, checked, checked]
        return mode_fir(self.coef_, self.neighbors_, self.n_history_, self.pupil_, checked)

    def _transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        return fir_transfer_function(self.mode_coefficients(mode), self.dt_)

    def frequency_response(self, freqs_hz: np.ndarray, *, mode: ModeLike) -> np.ndarray:
        """Complex ``H(exp(2 pi i f dt))`` of one mode.

        Parameters
        ----------
        freqs_hz : array_like
            Frequencies in Hz.
        mode : (k, l) or int
            As for :meth:`mode_coefficients`.

        Returns
        -------
        ndarray, complex, shaped like ``freqs_hz``
        """
        h = self.mode_coefficients(mode)
        freqs = np.asarray(freqs_hz, dtype=float)
        z_inv = np.exp(-2j * np.pi * freqs * self.dt_)
        return np.polynomial.polynomial.polyval(z_inv, h)

    def frequency_response_matrix(self, freqs_hz: np.ndarray) -> np.ndarray:
        """Full MIMO response ``H(f) = sum_j F_j exp(-2 pi i f dt j)`` (small systems).

        Parameters
        ----------
        freqs_hz : array_like, shape (n_freq,)
            Frequencies in Hz.

        Returns
        -------
        ndarray, shape (n_freq, p, p), complex
            From the features of the history to those of the prediction.

        Raises
        ------
        ValueError
            If the result would exceed 1e8 values; use :meth:`frequency_response` per
            mode instead.
        """
        self._check_fitted()
        freqs = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        p = self.n_features_
        if freqs.size * p * p > _MAX_RESPONSE_ELEMENTS:
            raise ValueError(
                f"the response matrix would hold {freqs.size * p * p} values for {p} "
                "features; pass fewer frequencies or use frequency_response(f, mode=...)"
            )
        blocks = self.fir_coefficients()
        phase = np.exp(-2j * np.pi * np.outer(freqs, np.arange(self.n_history_)) * self.dt_)
        return np.einsum("fj,jab->fab", phase, blocks)

    def transfer_function_matrix(self) -> control.TransferFunction:
        """The MIMO filter as one python-control model (real Modes, at most 16 modes).

        Returns
        -------
        control.TransferFunction

        Raises
        ------
        ValueError
            For Screens, complex filters or more than 16 modes.
        """
        self._check_fitted()
        if self.kind_ != "modes" or np.iscomplexobj(self.coef_) or self.n_features_ > 16:
            raise ValueError(
                "transfer_function_matrix needs real Modes with at most 16 modes; use "
                "frequency_response_matrix for other systems"
            )
        import control

        blocks = self.fir_coefficients()
        p = self.n_features_
        den = [1.0] + [0.0] * (self.n_history_ - 1)
        num = [[list(blocks[:, a, b]) for b in range(p)] for a in range(p)]
        return control.tf(num, [[den] * p for _ in range(p)], self.dt_)
