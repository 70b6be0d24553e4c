"""Predictive Fourier control: a steady-state Kalman predictor per spatial Fourier mode.

:class:`PFC` is the thin estimator over :func:`lqgfourier.pfc.fit_pfc` (the fitting
pipeline) and :class:`lqgfourier.kalman.FilterBank` (the vectorised filters)
[Poyneer2007]_ [Fowler2022]_.

References
----------
.. [Poyneer2007] L. A. Poyneer, B. A. Macintosh, J.-P. Veran, "Fourier transform wavefront
   control with adaptive prediction of the atmosphere", JOSA A 24, 2645 (2007).
.. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
   wavefront controls", Proc. SPIE 12185 (2022).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.data import DataSet, Modes, Screens
from ..core.validation import check_int, check_positive
from ..kalman.transfer import mode_state_space, mode_transfer_function
from ..pfc.adaptive import Adaptation, LayerSet, adaptation
from ..pfc.cutoff import LAYER_CUTOFFS
from ..pfc.handover import AdaptationLog, AdaptiveRun
from ..pfc.peaks import Peak, screen_peak_fit
from ..pfc.pipeline import fit_pfc
from ..pfc.refits import ModeRefit, ScreenRefit
from ..pfc.summary import PFCFitSummary
from ..transforms.edge import EDGE_METHODS
from ..transforms.frame_plan import FramePlan
from ..transforms.grid import GridName
from .base import BasePredictor, ModeLike

if TYPE_CHECKING:
    import control

__all__ = ["LAYER_CUTOFFS", "PFC", "PFCFitSummary"]

# Frames per chunk of predict(): the transform, filter and inverse of one chunk stay in
# the L2 cache (faster than 512-frame chunks).
_PREDICT_CHUNK = 32
# Frames per block whose edge sources (a matrix product) predict() computes at once: large
# products amortise OpenBLAS's thread stalls (see EdgeTransform.edge_sources).
_SOURCE_BLOCK = 1024


class PFC(BasePredictor):
    r"""Predictive Fourier control: a Kalman predictor of AR(1) wind layers per mode.

    Every mode's coefficient is modelled as a sum of complex AR(1) terms fitted to the
    peaks of its temporal PSD (one per frozen-flow layer, plus the DC term), and predicted
    ``lag`` frames ahead by the steady-state Kalman filter of that model
    [Poyneer2007]_; :func:`lqgfourier.pfc.fit_pfc` lists the stages. Modes are named in
    the screen's own terms, ``(k, l)`` of its ``n x n`` grid, conjugate partners
    included; the padded model grid of the edge handling is :attr:`mode_grid_`.

    Parameters
    ----------
    lag : int, optional
        Frames between the newest measurement and the corrected frame (default 2).
    nperseg : int, optional
        Welch segment length in frames (study: 1024-2048); training needs at least this
        many frames.
    noise_var : float or "auto", optional
        Measurement-noise variance of the Kalman filter: for Screens in nm^2 per pupil
        pixel (white noise; its variance on each mode follows from the transform), for
        Modes in the data unit squared per mode. ``"auto"`` estimates it per mode from
        the PSD floor (:func:`lqgfourier.pfc.estimate_noise_var`). Default 0, the study's
        setting in simulation.
    edge : {"harmonic", "biharmonic", "masked"}, optional
        Pupil-edge handling for Screens (:mod:`lqgfourier.transforms.edge`); ``"masked"``
        is the study's plain masked FFT.
    pad_factor : float, optional
        Side of the padded periodic grid over the screen side (default 2).
    wind : bool, optional
        Identify wind layers from all modes and give the modes without a fitted peak
        (the low-order ones, whose peaks sit within the resolution of 0 Hz) the layers'
        terms (Screens only; default True).
    fit_dc : bool, optional
        Fit the DC term to the PSD instead of the fixed ``a0 = 0.999``.
    dc_sigma2 : {"matched", "max"}, optional
        Driving noise of the DC term: matched to the PSD at 0 Hz (default), or the
        study's ``max P``, with which the DC term takes every innovation and PFC
        degenerates to the integrator (see docs/theory.rst).
    max_peaks : int, optional
        At most this many fitted peaks per mode.
    prune : bool, optional
        Keep only the fitted peaks within ``prune_hz`` of an identified layer's frequency
        (fewer states; the other peaks are real structure of the data). Default False.
    prune_hz : float, optional
        Tolerance of ``prune`` in Hz.
    layer_cutoff : float or "auto", optional
        Modes below this fraction of the model grid's Nyquist frequency are modelled by
        the identified wind layers alone (:mod:`lqgfourier.pfc.cutoff`); 0 keeps the PSD
        fits everywhere (the study). ``"auto"`` (default) compares the cutoffs of
        :data:`LAYER_CUTOFFS` on the end of the training set and keeps the best only if
        it beats 0 by more than 2 %.
    layer_radius : float, optional
        ``|alpha|`` of the layer-only terms, in (0, 1) (default ``1 - 1e-5``).
    precision : {"single", "double"}, optional
        Arithmetic of the screen transforms and of the filters in :meth:`predict` and
        :meth:`step` (default ``"single"``, half the cost; models and gains are always
        double). :meth:`step` and :meth:`predict` then agree to float32 rounding.
    peak_options : mapping, optional
        Further keyword arguments of :func:`lqgfourier.pfc.fit_peaks`.
    progress : bool, optional
        tqdm progress bar over the per-mode fits.
    adapt : None, bool, mapping or lqgfourier.pfc.Adaptation, optional
        Adapt on line: every few hundred frames re-identify the model from a sliding
        window of the frames seen and hand over to the new filters when they predict
        better (:class:`lqgfourier.pfc.Adaptation`; True takes its defaults, a mapping
        its options by name). Screens refit the wind layers (``wind=True`` needed),
        Modes rerun the whole fit on the window. Default None: the static filter.

    Attributes
    ----------
    peaks_ : tuple of Peak
        Every AR(1) term of the per-mode PSD fits (``.k, .l, .freq_hz, .alpha, .sigma2,
        .kind``), on the screen's modes (conjugate partners included), mode by mode, the
        DC term first; see :meth:`mode_peaks`.
    modes_ : tuple of (int, int)
        The screen's modes in numpy's FFT layout order (Screens), ``(column, 0)`` (Modes).
    mode_grid_ : ModeGrid or None
        The model grid and how the screen's modes map onto it (Screens).
    model_modes_ : tuple of (int, int)
        The fitted modes on the model grid, one of each conjugate pair.
    peak_fit_ : PeakFit
        The fit on the model grid (rows of :attr:`model_modes_`).
    terms_ : tuple of tuple of Peak
        Each fitted model mode's filter terms (:attr:`peak_fit_`'s, or the layer-only
        model below the cutoff).
    layers_ : tuple of WindLayer
        Identified wind layers (``.vx``, ``.vy`` in m/s); empty for Modes or
        ``wind=False``.
    layer_shares_ : ndarray, shape (n_layers,)
        Each layer's share of the turbulence in the layer-only model.
    layer_cutoff_ : float
        The layer cutoff used.
    noise_var_ : ndarray, shape (n_fitted_modes,)
        Measurement-noise variance of each fitted mode (coefficient unit squared).
    transform_ : EdgeTransform or None
        Screen-to-coefficient transform (Screens).
    bank_ : FilterBank
        Steady-state filters of every coefficient cell.
    fit_summary_ : PFCFitSummary
        Counts and timings.
    adaptation_ : lqgfourier.pfc.AdaptationLog
        With ``adapt``: the refits and handovers of the last :meth:`predict`
        (``online_adaptation_`` has those of the :meth:`step` calls since the last
        reset). :meth:`transfer_function` and :meth:`state_space` give the fitted
        filters, not the adapted ones.

    References
    ----------
    .. [Poyneer2007] (see module docstring).
    .. [Fowler2022] (see module docstring).

    Examples
    --------
    One complex AR(1) mode with a known peak at +40 Hz, predicted two frames ahead:

    >>> import numpy as np
    >>> import scipy.signal
    >>> import lqgfourier as lf
    >>> dt, a = 5e-4, 0.995 * np.exp(2j * np.pi * 40.0 * 5e-4)
    >>> rng = np.random.default_rng(1)
    >>> w = rng.normal(size=12_000) + 1j * rng.normal(size=12_000)
    >>> data = lf.Modes(scipy.signal.lfilter([1.0], [1.0, -a], w)[:, None], dt=dt)
    >>> train, test = data.split(8_000)
    >>> p = lf.PFC(lag=2, nperseg=1024, progress=False).fit(train)
    >>> [round(peak.freq_hz) for peak in p.peaks_ if peak.kind == "fit"]
    [40]
    >>> res = lf.replay({"integrator": lf.Integrator(lag=2).fit(train), "pfc": p}, test)
    >>> bool(res["pfc"].ratio < 0.8)
    True
    """

    def __init__(
        self,
        *,
        lag: int = 2,
        nperseg: int = 1024,
        noise_var: float | str = 0.0,
        edge: str = "harmonic",
        pad_factor: float = 2.0,
        wind: bool = True,
        fit_dc: bool = False,
        dc_sigma2: str = "matched",
        max_peaks: int = 8,
        prune: bool = False,
        prune_hz: float = 2.0,
        layer_cutoff: float | str = "auto",
        layer_radius: float = 1.0 - 1e-5,
        precision: str = "single",
        peak_options: Mapping[str, Any] | None = None,
        progress: bool = True,
        adapt: bool | Mapping[str, Any] | Adaptation | None = None,
    ) -> None:
        self.lag = lag
        self.nperseg = nperseg
        self.noise_var = noise_var
        self.edge = edge
        self.pad_factor = pad_factor
        self.wind = wind
        self.fit_dc = fit_dc
        self.dc_sigma2 = dc_sigma2
        self.max_peaks = max_peaks
        self.prune = prune
        self.prune_hz = prune_hz
        self.layer_cutoff = layer_cutoff
        self.layer_radius = layer_radius
        self.precision = precision
        self.peak_options = peak_options
        self.progress = progress
        self.adapt = adapt

    # -- fitting ---------------------------------------------------------------------------
    def _check_params(self) -> None:
        check_int(self.nperseg, "nperseg", minimum=8)
        if self.edge not in EDGE_METHODS:
            raise ValueError(f"edge must be one of {EDGE_METHODS}, got {self.edge!r}")
        if isinstance(self.noise_var, str):
            if self.noise_var != "auto":
                raise ValueError(
                    f"noise_var must be a variance >= 0 or 'auto', got {self.noise_var!r}"
                )
        else:
            check_positive(self.noise_var, "noise_var", allow_zero=True)
        check_positive(self.pad_factor, "pad_factor")
        check_int(self.max_peaks, "max_peaks", minimum=0)
        if not (isinstance(self.layer_cutoff, str) and self.layer_cutoff == "auto"):
            if isinstance(self.layer_cutoff, str):
                raise ValueError(
                    f"layer_cutoff must be a fraction >= 0 or 'auto', got {self.layer_cutoff!r}"
                )
            check_positive(self.layer_cutoff, "layer_cutoff", allow_zero=True)
        check_positive(self.layer_radius, "layer_radius")
        if not float(self.layer_radius) < 1.0:
            raise ValueError(f"layer_radius must lie in (0, 1), got {self.layer_radius}")
        if self.precision not in ("single", "double"):
            raise ValueError(f"precision must be 'single' or 'double', got {self.precision!r}")
        adaptation(self.adapt)

    def _pipeline_options(self) -> dict[str, Any]:
        """The keyword arguments of :func:`lqgfourier.pfc.fit_pfc` but ``data``."""
        return {
            "lag": self._validated_lag(),
            "nperseg": int(self.nperseg),
            "noise_var": self.noise_var,
            "edge": self.edge,
            "pad_factor": self.pad_factor,
            "wind": bool(self.wind),
            "fit_dc": bool(self.fit_dc),
            "dc_sigma2": self.dc_sigma2,
            "max_peaks": int(self.max_peaks),
            "prune": bool(self.prune),
            "prune_hz": float(self.prune_hz),
            "layer_cutoff": self.layer_cutoff,
            "layer_radius": float(self.layer_radius),
            "precision": self.precision,
            "peak_options": self.peak_options,
            "progress": bool(self.progress),
        }

    def _fit(self, data: DataSet) -> None:
        options = adaptation(self.adapt)
        if options is not None and isinstance(data, Screens) and not self.wind:
            raise ValueError(
                "adapt on Screens refits the wind layers; use wind=True (the default)"
            )
        model = fit_pfc(data, **self._pipeline_options())
        self.adapt_options_ = options
        self.transform_ = model.transform
        self.model_modes_ = model.modes
        self.peak_fit_ = model.peak_fit
        self.terms_ = model.terms
        self.layers_ = model.layers
        self.layer_shares_ = model.layer_shares
        self.layer_cutoff_ = model.layer_cutoff
        self.noise_var_ = model.noise_var
        self.bank_ = model.bank
        self.fit_summary_ = model.summary
        self.is_real_ = isinstance(data, Modes) and not np.iscomplexobj(data.values)
        if model.transform is not None:
            self.mode_grid_ = model.transform.mode_grid
            screen = screen_peak_fit(model.peak_fit, self.mode_grid_)
        else:
            screen = model.peak_fit
        self._screen_fit = screen
        self.peaks_ = screen.all_peaks()
        self.modes_ = screen.modes

    def mode_peaks(self, mode: ModeLike, *, grid: GridName = "screen") -> tuple[Peak, ...]:
        """The fitted AR(1) terms of one mode, the DC term first.

        Parameters
        ----------
        mode : (k, l) or int
            A Fourier mode of the screen (default) or of the model grid
            (``grid="model"``), or a column index for Modes.
        grid : {"screen", "model"}, optional
            The grid that ``mode`` names (and that the returned peaks' ``k, l`` use).

        Returns
        -------
        tuple of Peak

        Raises
        ------
        ValueError
            For a mode outside the grid.
        """
        model_mode = self._model_mode(mode, grid)
        if isinstance(model_mode, int):
            return self.peak_fit_.peaks[model_mode]
        assert self.mode_grid_ is not None
        if grid == "screen":
            checked = self.mode_grid_.check(mode, grid="screen")
            return self._screen_fit.peaks[self._screen_fit.modes.index(checked)]
        size = self.mode_grid_.size

        def wrap(v: int) -> int:  # rfft2 labels the Nyquist column k = +size/2
            return (v + size // 2) % size - size // 2

        index = {(wrap(k), wrap(l)): i for i, (k, l) in enumerate(self.peak_fit_.modes)}
        k, l = model_mode
        if (k, l) in index:
            return tuple(
                dataclasses.replace(p, k=k, l=l) for p in self.peak_fit_.peaks[index[(k, l)]]
            )
        partner = self.peak_fit_.peaks[index[(wrap(-k), wrap(-l))]]
        return tuple(dataclasses.replace(p.conjugate(), k=k, l=l) for p in partner)

    # -- prediction ------------------------------------------------------------------------
    def _predict(self, data: DataSet) -> np.ndarray:
        # The filters start from a zero state at the first test frame.
        lag = self._validated_lag()
        out = self._nan_output(data)
        if isinstance(data, Screens):
            tr = self.transform_
            assert tr is not None  # fitted on Screens (checked by predict)
            filt: Any = self._adaptive_run(online=False)
            if filt is None:
                filt = self.bank_.start(scale=tr.scale.ravel(), dtype=tr.complex_dtype)
            n_pred = max(0, data.n_frames - lag)
            for outer in range(0, n_pred, _SOURCE_BLOCK):
                outer_stop = min(outer + _SOURCE_BLOCK, n_pred)
                phase = data.phase[outer:outer_stop]
                sources = tr.edge_sources(phase) if tr.method != "masked" else None
                # Small chunks keep the transform, filter and inverse temporaries in cache.
                for start in range(0, outer_stop - outer, _PREDICT_CHUNK):
                    stop = min(start + _PREDICT_CHUNK, outer_stop - outer)
                    y = tr.forward(
                        phase[start:stop],
                        scaled=False,
                        sources=None if sources is None else sources[start:stop],
                    )
                    pred = filt.advance(y.reshape(y.shape[0], -1))
                    first = outer + start + lag
                    out[first : first + y.shape[0]] = tr.inverse(pred.reshape(y.shape))
            self._keep_log(filt)
            return out
        run = self._adaptive_run(online=False)
        if data.n_frames > lag:
            if run is None:
                pred = self.bank_.run(np.asarray(data.values[:-lag]))
            else:
                pred = run.advance(np.asarray(data.values[:-lag]))
            out[lag:] = pred.real if self.is_real_ else pred
        self._keep_log(run)
        return out

    # -- adaptation ------------------------------------------------------------------------
    def _adaptive_run(self, *, online: bool) -> AdaptiveRun | None:
        """A fresh adaptive run of the fitted filters, or None for the static PFC.

        Background refits are for :meth:`step` (``online``); :meth:`predict` makes the
        decisions of the frame schedule.
        """
        options = getattr(self, "adapt_options_", None)
        if options is None:
            return None
        if not online and options.background:
            options = dataclasses.replace(options, background=False)
        lag = self._validated_lag()
        tr = self.transform_
        if tr is None:
            refit: ScreenRefit | ModeRefit = ModeRefit(
                dt=self.dt_, settings=self._pipeline_options(), real=self.is_real_
            )
            return AdaptiveRun(self.bank_, refit, options, lag=lag)
        velocities = np.array([[layer.vx, layer.vy] for layer in self.layers_]).reshape(-1, 2)
        shares = np.asarray(self.layer_shares_, dtype=float)
        if not shares.sum() > 0:
            shares = np.array([layer.power_share for layer in self.layers_], dtype=float)
        shares = shares / shares.sum() if shares.sum() > 0 else shares
        radius = [layer.alpha_abs for layer in self.layers_]
        decay = min(max(float(np.median(radius)) if radius else 0.998, 0.5), 1.0 - 1e-9)
        refit = ScreenRefit(
            tr,
            dt=self.dt_,
            noise_var=self.noise_var_,
            layers=LayerSet(velocities, shares),
            options=options,
            lag=lag,
            nperseg=int(self.nperseg),
            radius=float(self.layer_radius),
            innovation=1.0 - decay**2,
        )
        return AdaptiveRun(
            self.bank_, refit, options, lag=lag, scale=tr.scale.ravel(), dtype=tr.complex_dtype
        )

    def replay_info(self) -> dict[str, Any]:
        """The refits and handovers of the last :meth:`predict`, for replay reports.

        Returns
        -------
        dict
            ``refit_frames``, ``adopted`` and ``handover_frames`` (lists); empty for a
            static PFC or before any prediction.
        """
        log = getattr(self, "adaptation_", None)
        if log is None or getattr(self, "adapt_options_", None) is None:
            return {}
        return {
            "refit_frames": log.refit_frames.tolist(),
            "adopted": log.adopted.tolist(),
            "handover_frames": log.handover_frames.tolist(),
        }

    def _keep_log(self, run: object) -> None:
        if isinstance(run, AdaptiveRun):
            self.adaptation_ = run.log()
            run.close()

    @property
    def online_adaptation_(self) -> AdaptationLog:
        """The refits and handovers of the :meth:`step` calls since the last reset.

        Raises
        ------
        AttributeError
            For a static PFC (``adapt=None``) or before :meth:`fit`.
        """
        online = getattr(self, "_online", None)
        if not isinstance(online, AdaptiveRun):
            raise AttributeError("online_adaptation_ exists for an adaptive PFC after fit")
        return online.log()

    def _step(self, frame: np.ndarray) -> np.ndarray:
        if self.kind_ == "screens":
            y = self._plan.forward(frame)
            pred = self._online.advance(y.reshape(1, -1))
            return self._plan.inverse(pred.reshape(y.shape))
        pred = self._online.advance(frame[None, :])[0]
        return pred.real if self.is_real_ else pred

    def _reset(self) -> None:
        previous = getattr(self, "_online", None)
        if isinstance(previous, AdaptiveRun):
            previous.close()
        if self.transform_ is not None:
            self._plan = FramePlan(self.transform_)
        run = self._adaptive_run(online=True)
        if run is not None:
            self._online: Any = run
        elif self.transform_ is not None:
            self._online = self.bank_.start(
                scale=self.transform_.scale.ravel(), dtype=self.transform_.complex_dtype
            )
        else:
            self._online = self.bank_.start()

    # -- analysis --------------------------------------------------------------------------
    def _transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        # H(z) = G (I - F z^-1)^-1 K with F = (I - K C) A, G = C A^lag: polynomial form.
        alpha, gain = self._mode_filter(mode)
        return mode_transfer_function(
            alpha, gain, lag=self._validated_lag(), dt=self.dt_, real_input=self.is_real_
        )

    def _state_space(self, mode: ModeLike) -> control.StateSpace:
        # The same filter from its matrices: exact where polynomial coefficients of
        # several poles near z = 1 lose precision, so analysis prefers it.
        alpha, gain = self._mode_filter(mode)
        return mode_state_space(
            alpha, gain, lag=self._validated_lag(), dt=self.dt_, real_input=self.is_real_
        )

    def state_space(self, mode: ModeLike, *, grid: GridName = "screen") -> control.StateSpace:
        """One mode's steady-state filter as an exact discrete state space.

        With the state ``s(t) = x(t-1|t-1)``: ``s(t+1) = F s(t) + K y(t)``, prediction
        ``G F s(t) + G K y(t)`` (:func:`lqgfourier.kalman.mode_state_space`). Complex
        filters come in the real form on ``(Re c, Im c)``; real ones (and real Modes
        data, predicted as the real part) as SISO.

        Parameters
        ----------
        mode : (k, l) or int
            As for :meth:`transfer_function`.
        grid : {"screen", "model"}, optional
            The grid that ``mode`` names.

        Returns
        -------
        control.StateSpace
            Discrete with the training ``dt``.

        Examples
        --------
        >>> import numpy as np
        >>> import scipy.signal
        >>> import lqgfourier as lf
        >>> dt, a = 5e-4, 0.995 * np.exp(2j * np.pi * 40.0 * 5e-4)
        >>> rng = np.random.default_rng(1)
        >>> w = rng.normal(size=4_000) + 1j * rng.normal(size=4_000)
        >>> data = lf.Modes(scipy.signal.lfilter([1.0], [1.0, -a], w)[:, None], dt=dt)
        >>> sys = lf.PFC(lag=2, nperseg=1024, progress=False).fit(data).state_space(0)
        >>> sys.ninputs, sys.noutputs, bool(np.max(np.abs(sys.poles())) < 1)
        (2, 2, True)
        """
        return self._state_space(self._model_mode(mode, grid))

    def _mode_filter(self, mode: ModeLike) -> tuple[np.ndarray, np.ndarray]:
        """AR(1) coefficients and gains of one model-grid mode (or column), unpadded."""
        conjugate = False
        if self.kind_ == "modes":
            cell = int(mode)  # type: ignore[arg-type]
        else:
            tr = self.transform_
            assert tr is not None and isinstance(mode, tuple)
            k, l = mode
            # The bank holds the rfft2 half (k >= 0); k < 0 is the partner's conjugate.
            conjugate = k < 0
            if conjugate:
                k, l = -k, -l
            cols = tr.coeff_shape[1]
            cell = (l % tr.size) * cols + (k % tr.size)
        alpha = self.bank_.alpha[cell]
        gain = self.bank_.gain[cell]
        keep = (alpha != 0) | (gain != 0)
        alpha, gain = alpha[keep], gain[keep]
        if conjugate:
            alpha, gain = np.conj(alpha), np.conj(gain)
        return alpha, gain
