r"""Empirical orthogonal functions: the regularised linear history filter.

The EOF predictor [GuyonMales2017]_ estimates the frame ``lag`` steps ahead as a linear
function of the ``n_history`` newest frames,

.. math:: \hat x(t + \text{lag}) = F\, h(t), \qquad
          h(t) = [x(t), x(t-1), \dots, x(t - n + 1)], \qquad
          F = P D^T (D D^T + \alpha I)^{-1},

learnt from training data by regularised least squares (the reference study
[Fowler2022]_: ``alpha = 1`` for phase in rad^2, ``n_history = 3``, 60 000 training
vectors). By default ``alpha`` and the target form are chosen on the training frames by a
time-blocked hold-out, and the regression may target the increment ``x(t + lag) - x(t)``,
whose ridge shrinks towards the quasi-integrator. The *global* EOF regresses every pupil
pixel on all pupil pixels of the history; the *local* EOF (``local_radius=r``) regresses
each pixel on the pixels within ``r`` of it only, the spatially localised filter of
[GuyonMales2017]_: far fewer parameters, so it learns from far fewer frames. The numerical
core is :mod:`lqgfourier.eof`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ..core.data import DataSet, Screens
from ..core.validation import check_int
from ..eof import adaptive_run
from ..eof import filter as fir
from ..eof.cvxpy_form import fit_cvxpy
from ..eof.fitting import fit_global_ridge, fit_local_ridge
from ..eof.forgetting import Forgetting
from ..eof.geometry import edge_rings, neighbor_indices, square_tiles
from ..eof.options import checked_options
from ..eof.products import DEFAULT_CHUNK
from ..eof.records import RidgeFit, RidgeSelection
from ..eof.stepping import HistoryStep, grid_filter
from .base import BasePredictor, ModeLike

if TYPE_CHECKING:
    import control

__all__ = ["EOF"]


# Above this many unknowns the cvxpy formulation is refused (it would take minutes to
# hours and tens of GB); the closed form does the same problem in seconds.
_CVXPY_MAX_VARIABLES = 200_000


class EOF(BasePredictor):
    r"""EOF predictor: a regularised linear filter on the ``n_history`` newest frames.

    Fits ``F = P D^T (D D^T + alpha I)^{-1}`` [GuyonMales2017]_ [Fowler2022]_, where the
    columns of ``D`` are the history vectors ``h(t) = [x(t), ..., x(t - n_history + 1)]``
    of the training frames and those of ``P`` the targets: ``x(t + lag)`` (the absolute
    form), or ``x(t + lag) - x(t)`` (the increment form, predicted as ``x(t) + F h(t)``:
    its ridge shrinks towards the quasi-integrator, not towards zero). On
    :class:`~lqgfourier.Screens` the features are the pupil pixels (``screens.pupil``)
    in C order; on :class:`~lqgfourier.Modes` the columns (real or complex; complex modes
    use ``D^H``).

    ``D D^T`` and ``P D^T`` are streamed over chunks of frames without ever building
    ``D`` (a 90 000-frame ``.npy`` memmap works), in float64 whatever the frames' dtype.
    With ``alpha="auto"`` (default) one eigendecomposition of the Gram gives the filter
    for every ``alpha`` of a grid; the last ``holdout`` of the training frames scores them
    (a time-blocked hold-out, :mod:`lqgfourier.eof.selection`), the best ``alpha`` and
    target form are kept, and the filter is refitted on every training frame.

    Parameters
    ----------
    lag : int, optional
        Frames between the newest history frame and the predicted frame, ``>= 1``
        (default 2).
    n_history : int, sequence of int or "auto", optional
        Frames in the history vector, ``>= 1`` (default 3); candidates, or ``"auto"`` (the
        EOF guide's grid, within a cost cap), chosen by the criterion (``alpha="auto"``).
    alpha : float or "auto", optional
        Ridge regularisation ``>= 0``, or ``"auto"`` (default): the relative value of
        ``alphas`` that minimises the criterion. A number is in the unit of
        ``alpha_scale``: ``"absolute"`` adds it to ``D D^T`` (the data's unit squared times
        samples; the study's ``alpha = 1`` is in rad^2 at 500 nm, 6333 nm^2 for screens in
        nm), ``"relative"`` makes it a fraction of the mean eigenvalue of ``D D^T``.
    alpha_scale : {"absolute", "relative"}, optional
        Unit of a numeric ``alpha`` (default ``"absolute"``).
    target : {"auto", "absolute", "increment"}, optional
        Regression target (default ``"auto"``: chosen by the criterion with
        ``alpha="auto"``; the absolute form, the study's, with a numeric ``alpha``).
    criterion : {"auto", "holdout", "gcv"}, optional
        What ``"auto"`` minimises: the error on the last ``holdout`` of the training
        frames of a filter fitted on the others, or generalised cross-validation on all of
        them (which treats neighbouring frames as independent and can under-regularise
        badly). Default ``"auto"``: the hold-out (see the EOF guide).
    holdout : float, optional
        Fraction of the training frames in the validation block, in (0, 1); default 0.2.
    alphas : sequence of float, optional
        Relative grid of ``alpha="auto"`` (default :data:`lqgfourier.eof.DEFAULT_ALPHAS`,
        1e-10 to 1e5).
    rank : int, "auto" or None, optional
        Global EOF only. A low-rank filter ``U_r U_r^T F``: the dense filter projected on
        the ``rank`` leading directions of its predictions (reduced-rank regression), so
        that ``predict`` and ``step`` cost ``rank (K + p)`` instead of ``p K``. ``"auto"``
        (default): with ``alpha="auto"``, the smallest rank whose criterion RMS is within
        :data:`lqgfourier.eof.RANK_TOLERANCE` of the dense filter's (dense if no rank
        below break-even qualifies); dense with a numeric ``alpha``. None: dense.
    alpha_groups : {"edge", None}, optional
        Global EOF on Screens, ``alpha="auto"``: ``"edge"`` (default), one ``alpha`` per
        ring of pupil pixels by depth from the edge (:func:`lqgfourier.eof.edge_rings`),
        where unseen turbulence enters; None: one ``alpha`` for all pixels.
    local_radius : int, optional
        None (default): global EOF. An integer ``r >= 0``: local EOF, each pupil pixel
        predicted from the pupil pixels within ``r`` pixels along each axis (a
        ``(2r + 1) x (2r + 1)`` patch) in each history frame, with one shared relative
        ``alpha`` and target form under ``"auto"``. On Modes only ``r = 0`` exists: each
        mode predicted from its own history (a diagonal filter).
    local_shared : bool, optional
        Local EOF: one filter per kind of pixel (the same neighbours present), fitted on
        all their samples (:mod:`lqgfourier.eof.pooling`; static, hold-out). Default False.
    solver : {"cholesky", "cvxpy"}, optional
        ``"cholesky"`` (default): closed form. ``"cvxpy"``: a cvxpy problem in Gram form
        (:class:`lqgfourier.eof.CvxpyRidge`) that accepts ``l1`` and ``max_gain``: real
        data, a numeric ``alpha``, the absolute form, at most 200 000 unknowns.
    l1 : float, optional
        L1 penalty ``l1 * sum |F|`` (cvxpy only; same unit as ``alpha``). Default 0.
    max_gain : float, optional
        Bound on ``|H_ab(exp(i w))|`` for every input/output entry of the FIR filter
        on 64 frequencies in ``[0, pi]`` (cvxpy only). Default None.
    dtype : {numpy.float64, numpy.float32}, optional
        Precision of the filter applied in :meth:`predict` and :meth:`step` (default
        float64). Fitting is always float64; a change of ``dtype`` after fitting takes
        effect without refitting.
    chunk : int, optional
        Frames per chunk when streaming in :meth:`fit` and :meth:`predict` (default
        4096): bounds the temporaries to ``chunk x n_features`` values.
    progress : bool, optional
        A tqdm progress bar over the training frames in :meth:`fit` (default False).
    adapt : None, bool, mapping or lqgfourier.eof.Forgetting, optional
        None (default): static. Otherwise exponentially forgetting normal equations,
        refitted every ``period`` frames in :meth:`predict` and :meth:`step` from measured
        frames only (:mod:`lqgfourier.eof.forgetting`); True: the default options. A new
        period or alpha, or None, needs no refit (from the next predict or reset).

    Attributes
    ----------
    coef_ : ndarray
        Global: the filter ``F`` to the absolute target (the increment form's identity
        included), shape ``(p, n_history * p)``, block ``j`` multiplying ``x(t - j)``.
        Local: shape ``(p, n_history, a)``, the weight of neighbour ``neighbors_[q, m]``
        of history frame ``j`` for pixel ``q``.
    neighbors_ : ndarray of int, shape (p, a), or None
        Local EOF: feature index of each neighbour, -1 outside the pupil.
    alpha_ : float or ndarray
        Absolute regularisation (per pixel for a local EOF or with ``alpha_groups``).
    target_ : str
        Target form fitted: ``"absolute"`` or ``"increment"``.
    rank_ : int or None
        Rank of the low-rank global filter; None for a dense one.
    selection_ : RidgeSelection or None
        With ``alpha="auto"``: the criterion curves and the choices
        (:class:`lqgfourier.eof.RidgeSelection`; :func:`lqgfourier.plot_eof_selection`
        draws them).
    adaptation_ : lqgfourier.eof.ForgettingLog
        With ``adapt``: the refits of the last :meth:`predict`.
    n_history_ : int
        History length fitted.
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
        n_history: int | Sequence[int] | Literal["auto"] = 3,
        alpha: float | Literal["auto"] = "auto",
        alpha_scale: Literal["absolute", "relative"] = "absolute",
        target: Literal["auto", "absolute", "increment"] = "auto",
        criterion: Literal["auto", "holdout", "gcv"] = "auto",
        holdout: float = 0.2,
        alphas: Sequence[float] | None = None,
        rank: int | Literal["auto"] | None = "auto",
        alpha_groups: Literal["edge"] | None = "edge",
        local_radius: int | None = None,
        local_shared: bool = False,
        solver: Literal["cholesky", "cvxpy"] = "cholesky",
        l1: float = 0.0,
        max_gain: float | None = None,
        dtype: Any = np.float64,
        chunk: int = DEFAULT_CHUNK,
        progress: bool = False,
        adapt: bool | Mapping[str, Any] | Forgetting | None = None,
    ) -> None:
        self.lag = lag
        self.n_history = n_history
        self.alpha = alpha
        self.alpha_scale = alpha_scale
        self.target = target
        self.criterion = criterion
        self.holdout = holdout
        self.alphas = alphas
        self.rank = rank
        self.alpha_groups = alpha_groups
        self.local_radius = local_radius
        self.local_shared = local_shared
        self.solver = solver
        self.l1 = l1
        self.max_gain = max_gain
        self.dtype = dtype
        self.chunk = chunk
        self.progress = progress
        self.adapt = adapt

    # -- hyperparameters -------------------------------------------------------------------
    def _validated(self) -> dict[str, Any]:
        return checked_options(**{**self.get_params(), "lag": self._validated_lag()})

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
        self.factors_: tuple[np.ndarray, np.ndarray] | None = None
        self.selection_: RidgeSelection | None = None
        self.target_ = "absolute"
        if self.solver == "cvxpy":
            self._fit_cvxpy(frames, mask, params)
        else:
            self._fit_closed_form(frames, mask, params)
        self.rank_ = None if self.factors_ is None else int(self.factors_[0].shape[1])
        self._lag = params["lag"]  # predict uses the lag the filter was fitted for
        self._compile()
        self.forgetting_ = (
            None
            if params["adapt"] is None
            else adaptive_run.start_forgetting(
                frames,
                mask=mask,
                options=params["adapt"],
                fitted=self,
                tiles=None if self.neighbors_ is None else self._geometry(mask)[1],
                chunk=params["chunk"],
            )
        )

    def _geometry(self, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        if mask is None:  # Modes, radius 0: each mode is its own only neighbour
            return np.arange(self.n_features_)[:, None], np.arange(self.n_features_)
        radius = int(self.local_radius)  # type: ignore[arg-type]
        return neighbor_indices(mask, radius), square_tiles(mask, radius)

    def _fit_closed_form(
        self, frames: Any, mask: np.ndarray | None, params: dict[str, Any]
    ) -> None:
        options = {
            "lag": params["lag"],
            "n_history": params["n_history"],
            "alpha": params["alpha"],
            "mask": mask,
            "alpha_scale": self.alpha_scale,
            "target": self.target,
            "criterion": self.criterion,
            "holdout": float(self.holdout),
            "alphas": self.alphas,
            "chunk": params["chunk"],
            "progress": bool(self.progress),
        }
        fit: RidgeFit
        if self.local_radius is None:
            groups = None if mask is None or self.alpha_groups is None else edge_rings(mask)
            fit = fit_global_ridge(frames, rank=self.rank, groups=groups, **options)
            self.coef_ = np.ascontiguousarray(fit.coef[0])
            self.alpha_ = float(fit.alpha[0]) if fit.alpha.size == 1 else fit.alpha
            self.factors_ = fit.factors
        else:
            neighbors, tiles = self._geometry(mask)
            shared = bool(self.local_shared)
            fit = fit_local_ridge(frames, neighbors, tiles=tiles, shared=shared, **options)
            self.coef_ = fit.coef[:, 0].reshape(self.n_features_, fit.n_history, -1)
            self.neighbors_ = neighbors
            self.alpha_ = fit.alpha
        self.n_history_ = fit.n_history
        self.n_samples_ = fit.n_samples
        self.target_ = fit.target
        self.selection_ = fit.selection

    def _fit_cvxpy(self, frames: Any, mask: np.ndarray | None, params: dict[str, Any]) -> None:
        neighbors, tiles = (None, None) if self.local_radius is None else self._geometry(mask)
        coef, alpha, n_samples, self._cvxpy = fit_cvxpy(
            frames,
            lag=params["lag"],
            n_history=params["n_history"],
            alpha=params["alpha"],
            alpha_scale=self.alpha_scale,
            l1=params["l1"],
            max_gain=params["max_gain"],
            mask=mask,
            neighbors=neighbors,
            tiles=tiles,
            chunk=params["chunk"],
            progress=bool(self.progress),
            problem=getattr(self, "_cvxpy", None),
        )
        self.n_history_ = params["n_history"]
        self.n_samples_ = n_samples
        self.alpha_ = alpha
        local = neighbors is not None
        self.coef_ = coef.reshape(self.n_features_, self.n_history_, -1) if local else coef
        self.neighbors_ = neighbors

    # -- applying the filter ---------------------------------------------------------------
    def _compile(self) -> None:
        # The filter in the compute dtype; again after a change of ``dtype`` (no refit).
        dtype = self._validated()["dtype"]
        self._compiled_for = dtype
        cdtype = np.result_type(dtype, np.complex64) if np.iscomplexobj(self.coef_) else dtype
        self._dtype = np.dtype(cdtype)
        # A low-rank filter applies U (W h), plus x(t) in the increment form; coef_ stays
        # the dense equivalent for the frequency-domain views.
        self._lowrank = None
        self._step_filter: Any = None
        if self.factors_ is not None:
            u, w = self.factors_
            self._lowrank = (
                np.ascontiguousarray(u, dtype=cdtype),
                np.ascontiguousarray(w, dtype=cdtype),
                self.target_ == "increment",
            )
            self._filter, self._step_filter, self._on_grid = None, self._lowrank, False
            return
        neighbors = self.neighbors_
        self._filter = fir.compile_filter(self.coef_, neighbors, self.n_history_, cdtype)
        self._on_grid = neighbors is not None and self.kind_ == "screens"
        self._step_filter = self._filter
        if neighbors is not None and self._on_grid:  # step() reads whole frames
            self._step_filter = grid_filter(
                self.coef_, neighbors, self.n_history_, self.pupil_, cdtype
            )

    def _ensure_compiled(self) -> None:
        if np.dtype(self.dtype) != self._compiled_for:
            self._compile()
            self.reset()

    def _apply(self, history: np.ndarray, m: int) -> np.ndarray:
        """Predictions ``(m, p)`` from ``history`` ``(m + n - 1, p)``: row ``i`` from
        history rows ``i + n - 1 - j``, ``j = 0 .. n - 1``."""
        n = self.n_history_
        if self.neighbors_ is None:
            stacked = np.concatenate([history[n - 1 - j : n - 1 - j + m] for j in range(n)], 1)
            if self._lowrank is not None:
                u, w, identity = self._lowrank
                out = (stacked @ w.T) @ u.T
                return out + history[n - 1 : n - 1 + m] if identity else out
            return stacked @ self._filter.T  # type: ignore[union-attr]
        stacked = np.concatenate([history[n - 1 - j : n - 1 - j + m].T for j in range(n)], 0)
        return (self._filter @ stacked).T

    def _features(self, array: np.ndarray) -> np.ndarray:
        """Features ``(m, p)`` of frames ``array`` in the compute dtype."""
        block = np.asarray(array)
        block = block[:, self.pupil_] if self.kind_ == "screens" else block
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
        start = adaptive_run.run_start(self.forgetting_, self.adapt)
        if start is not None:  # adaptive: refits along the frames, from measured ones only
            run = adaptive_run.ForgettingRun(start, dtype=self._dtype)
            pred = run.predict(self._features(data.array))
            self.adaptation_ = run.log()
            rows = slice(first, None)
            out[(rows, self.pupil_) if self.kind_ == "screens" else rows] = pred
            return out
        chunk = check_int(self.chunk, "chunk", minimum=1)
        # t is the newest history frame; its prediction goes to t + lag.
        for c0 in range(n - 1, n_frames - lag, chunk):
            c1 = min(n_frames - lag, c0 + chunk)
            history = self._features(data.array[c0 - (n - 1) : c1])
            rows = slice(c0 + lag, c1 + lag)
            out[(rows, self.pupil_) if self.kind_ == "screens" else rows] = self._apply(
                history, c1 - c0
            )
        return out

    def _step(self, frame: np.ndarray) -> np.ndarray:
        # NaN until n_history frames have been pushed; then what predict gives.
        self._ensure_compiled()
        dtype = np.result_type(frame.dtype, self._dtype, np.float64)
        if self._online is None and self._on_grid:
            y = self._stepper.push(frame.reshape(-1))
        else:
            x = frame[self.pupil_] if self.kind_ == "screens" else frame
            y = self._stepper.push(x) if self._online is None else self._online.step(x)
            if y is not None and self.kind_ == "screens":
                out = np.zeros(self.frame_shape_, dtype=dtype)
                out[self.pupil_] = y
                return out
        if y is None:
            return np.full(self.frame_shape_, np.nan, dtype=dtype)
        return y.reshape(self.frame_shape_).astype(dtype, copy=False)

    def _reset(self) -> None:
        start = adaptive_run.run_start(self.forgetting_, self.adapt)
        self._online = (
            None if start is None else adaptive_run.ForgettingRun(start, dtype=self._dtype)
        )
        self._stepper = HistoryStep(
            self._step_filter, n_history=self.n_history_, dtype=self._dtype
        )

    @property
    def online_adaptation_(self) -> adaptive_run.ForgettingLog:
        """The refits of the :meth:`step` calls since the last reset (adaptive EOF)."""
        run = getattr(self, "_online", None)
        if run is None:
            raise AttributeError("online_adaptation_ exists for an adaptive EOF after fit")
        return run.log()

    def replay_info(self) -> dict[str, Any]:
        """The refit frames of the last :meth:`predict` (adaptive EOF), for replay reports.

        Returns
        -------
        dict
            ``refit_frames``, ``adopted`` (lists); empty if static or before any predict.
        """
        log = None if self.adapt in (None, False) else getattr(self, "adaptation_", None)
        return {} if log is None else log.replay_info()

    # -- frequency domain ------------------------------------------------------------------
    def fir_coefficients(self) -> np.ndarray:
        """The filter as dense blocks ``F_j``: ``prediction(t + lag) = sum_j F_j x(t - j)``
        over the features (pupil pixels in C order, or modes); mostly zero if local.

        Returns
        -------
        ndarray, shape (n_history, p, p)
        """
        self._check_fitted()
        return fir.fir_blocks(self.coef_, self.neighbors_, self.n_history_)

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
        return fir.mode_fir(self.coef_, self.neighbors_, self.n_history_, self.pupil_, checked)

    def _transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        return fir.fir_transfer_function(self.mode_coefficients(mode), self.dt_)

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
        return fir.fir_frequency_response(self.mode_coefficients(mode), freqs_hz, self.dt_)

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
        return fir.fir_response_matrix(self.fir_coefficients(), freqs, self.dt_)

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
        return fir.fir_matrix_transfer_function(self.fir_coefficients(), self.dt_)
