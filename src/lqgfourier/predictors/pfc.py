r"""Predictive Fourier control: a steady-state Kalman predictor per spatial Fourier mode.

Pipeline of :meth:`PFC.fit` [Poyneer2007]_ [Fowler2022]_:

1. **Modes.** Screens go through :class:`~lqgfourier.edge.EdgeTransform`: by default the
   pupil is embedded in a 2x padded periodic grid and extended harmonically outside it,
   so that frozen flow acts on the coefficients as the shift theorem says
   (``edge="masked"`` is the plain masked FFT of the study). Real screens give
   ``c[-k, -l] = conj(c[k, l])``, so only one mode of each conjugate pair is fitted;
   its partner gets the conjugate model. :class:`~lqgfourier.Modes` data use each
   column as its own mode (e.g. Keck tip/tilt, where vibrations are PSD peaks).
2. **PSDs and peaks** (:mod:`lqgfourier.spectra`): a Welch PSD per mode, its peaks fitted
   as AR(1) terms ``s2 / |1 - a exp(-i w)|^2`` plus the DC term; modes without a usable
   peak keep the DC model only (counted in :attr:`PFC.fit_summary_`).
3. **Wind layers** (:mod:`lqgfourier.wind`, Screens only, ``wind=True``): layer
   velocities identified jointly from all modes' peaks; modes whose peak was not
   resolved take their layer terms from those layers.
4. **Layer-only model of the low-order modes** (``layer_cutoff``): below a spatial
   frequency cutoff the PSD fits are replaced by one nearly undamped term per layer at
   its exact frequency ``-(k vx + l vy) / D``, weighted by the layer's share of the
   turbulence, without the DC term (:func:`lqgfourier.wind.layer_model_peaks`). The
   low-order modes rotate smoothly under frozen flow, which the AR(1) fits and the DC
   term model as rough processes: on them the filter of the PSD fits degenerates to the
   integrator (and did worse than it on the lowest Maunakea modes). ``"auto"`` picks
   the cutoff on the end of the training set.
5. **Gains** (:mod:`lqgfourier.statespace`): per mode the reduced open-loop model
   ``A = diag(alpha)``, ``C = 1``, ``Q = diag(sigma2)``, ``R = noise`` and its
   steady-state Kalman gain from the DARE, solved for all modes at once.
6. **Filtering** (:mod:`lqgfourier.kalman`): the steady-state filters of all modes run
   together, one vectorised update per frame (in modal form for :meth:`PFC.predict`,
   frames in small cached chunks); the prediction ``lag`` frames ahead is
   ``sum_j alpha_j^lag x_j(t|t)``, and the inverse transform gives the predicted screen.

Measured on ``simulate`` (48 x 48, seed 1, 10 000 training and 4000 test frames, lag 2,
inner 7 m; ``python benchmarks/run.py --only pfc``): 0.042x the quasi-integrator on
single-14, 0.054x on single-7 and 0.217x on maunakea with the defaults (0.145x, 0.268x and
0.432x with the PSD fits on every mode, ``layer_cutoff=0``); 0.235x on single-14 with the
plain masked FFT. The study's PFC: 0.50x, 0.51x and 0.53x.

References
----------
.. [Poyneer2007] L. A. Poyneer, B. A. Macintosh, J.-P. Veran, "Fourier transform wavefront
   control with adaptive prediction of the atmosphere", JOSA A 24, 2645 (2007).
.. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
   wavefront controls", Proc. SPIE 12185 (2022).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from ..core.data import DataSet, Modes, Screens, require_frames
from ..core.validation import check_int, check_positive
from ..kalman.filter_bank import bank_from_gains
from ..kalman.gains import steady_state_gains
from ..kalman.transfer import mode_state_space, mode_transfer_function
from ..pfc.assembly import _all_cells, _noise_gain, _padded_layers
from ..pfc.cutoff import (
    _CUTOFF_SCORED,
    _CUTOFF_WARMUP,
    LAYER_CUTOFFS,
    _choose_cutoff,
    _replace_rows,
)
from ..pfc.layer_model import _MIN_LAYER_SHARE, _add_missing_layers, _layer_model, _prune_to_layers
from ..pfc.layer_terms import fill_unresolved
from ..pfc.noise_floor import estimate_noise_var
from ..pfc.peak_fitting import fit_peaks
from ..pfc.peaks import Peak
from ..pfc.psd import mode_psd
from ..pfc.summary import PFCFitSummary
from ..pfc.wind import identify_layers
from ..transforms.edge import EDGE_METHODS, EdgeTransform, edge_transform
from .base import BasePredictor, ModeLike

if TYPE_CHECKING:
    import control

__all__ = ["LAYER_CUTOFFS", "PFC", "PFCFitSummary"]


# Frames per block when transforming training screens: bounds the temporaries.
_FRAME_BLOCK = 512


# Frames per chunk of predict(): the transform, filter and inverse of one chunk stay in
# the L2 cache (measured faster than 512-frame chunks).
_PREDICT_CHUNK = 32


# Frames per block whose edge sources (a matrix product) predict() computes at once: large
# products amortise OpenBLAS's thread stalls (see EdgeTransform.edge_sources).
_SOURCE_BLOCK = 1024


class PFC(BasePredictor):
    r"""Predictive Fourier control: a Kalman predictor of AR(1) wind layers per mode.

    Every mode's coefficient is modelled as a sum of complex AR(1) terms fitted to the
    peaks of its temporal PSD (one per frozen-flow layer, plus the DC term), and predicted
    ``lag`` frames ahead by the steady-state Kalman filter of that model
    [Poyneer2007]_. The module docstring lists the stages.

    Parameters
    ----------
    lag : int, optional
        Frames between the newest measurement and the corrected frame (default 2).
    nperseg : int, optional
        Welch segment length in frames (study: 1024-2048); training needs at least this
        many frames.
    noise_var : float or "auto", optional
        Measurement-noise variance of the Kalman filter. For Screens, nm^2 **per pixel**
        (white noise on each pupil pixel; its variance on each mode follows from the
        transform); for Modes, the data unit squared per mode. ``"auto"`` estimates it per
        mode from the PSD floor (:func:`lqgfourier.spectra.estimate_noise_var`). Default 0,
        the study's setting in simulation.
    edge : {"harmonic", "biharmonic", "masked"}, optional
        Pupil-edge handling for Screens (:mod:`lqgfourier.edge`); default ``"harmonic"``
        (single-14, lag 2, inner 7 m, 10 000 training frames: PFC at 0.042x the
        quasi-integrator with it, 0.235x on the plain masked FFT; 0.145x and 0.235x with
        ``layer_cutoff=0``).
    pad_factor : float, optional
        Side of the padded periodic grid over the screen side (default 2).
    wind : bool, optional
        Identify wind layers from all modes and give the modes without a fitted peak the
        layers' terms (Screens only; default True). These are the low-order modes whose
        peak sits within the resolution of 0 Hz, and they carry most of the power.
    fit_dc : bool, optional
        Fit the DC term to the PSD instead of the fixed ``a0 = 0.999``.
    dc_sigma2 : {"matched", "max"}, optional
        Driving noise of the DC term: matched to the PSD at 0 Hz (default), or the
        study's ``max P``. With ``"max"`` the DC term's variance dwarfs the layers', the
        filter gives it every innovation and PFC degenerates to the integrator (measured
        1.003x on single-14 with the masked FFT, against 0.223x with ``"matched"``).
    max_peaks : int, optional
        At most this many fitted peaks per mode.
    prune : bool, optional
        Keep only the fitted peaks within ``prune_hz`` of an identified layer's frequency
        (fewer states, faster replay; but the extra peaks are real structure of the data:
        single-14 went from 0.144x to 0.274x with pruning). Default False.
    prune_hz : float, optional
        Tolerance of ``prune`` in Hz.
    layer_cutoff : float or "auto", optional
        Modes whose spatial frequency lies below this fraction of the screen's Nyquist
        frequency (``hypot(k, l) < layer_cutoff * P / 2`` on the ``P x P`` grid) are
        modelled by the identified wind layers alone (Screens with ``wind=True``): one
        nearly undamped term per layer at its exact frequency ``-(k vx + l vy) / D``, its
        innovation from the layer's share of the turbulence
        (:func:`lqgfourier.wind.layer_shares`) and its fitted ``|a|``, no DC term
        (:func:`lqgfourier.wind.layer_model_peaks`); their PSD fits stay in
        :attr:`peak_fit_`. 0 keeps the PSD fits on every mode. ``"auto"`` (default)
        compares the cutoffs of :data:`LAYER_CUTOFFS` (0 to 2/3) on the last 2000
        training frames, by the pupil RMS of the residual, and keeps the best if it beats
        0 by more than 2 % (:attr:`layer_cutoff_`).

        Measured (48 x 48, seed 1, 10 000 training and 4000 test frames, lag 2, inner
        7 m; PFC / quasi-integrator RMS at cutoffs 0, 1/3, 1/2, 2/3): single-14 0.145,
        0.046, 0.042, 0.040 ("auto": 1/2); maunakea 0.432, 0.234, 0.222, 0.217 ("auto":
        2/3); maunakea seed 0 (2000 test frames) 0.421 at 0, 0.256 with "auto" (1/2). A
        cutoff of 1 (every mode but the grid's corners) did worse on the single layers
        (0.15). The layer-only model is only as good as the identified velocities and
        shares. On maunakea at 16 x 16 over 8/3 m (4000 training frames; 3 of the 7
        layers got a share) 2/3 did worse than 0 (0.70 against 0.63) and "auto" chose
        1/6 (0.57). On a 16 x 16 two-layer frozen flow (2400 training, 3600 test frames)
        "auto" took PFC from 0.59x to 0.39x with ``nperseg=512``; with ``nperseg=256``
        (velocities off by up to 0.65 m/s, the weaker layer's share lost) cutoffs 1/6
        and 2/3 replayed worse than 0 (0.66 and 0.80 against 0.61), hence the margin.
        The nearly undamped terms need ~100 frames to settle from the filter's zero
        start (maunakea, frames 2-50: 0.86x-1.7x, worse than the PSD fits' 0.70x-1.3x;
        0.17x-0.28x after frame 100), which weighs on short test sets.
    layer_radius : float, optional
        ``|alpha|`` of the layer-only terms, in (0, 1) (default ``1 - 1e-5``). Measured on
        maunakea (as above, an earlier weighting by the vote's layer shares): at cutoff
        2/3, ``1 - 1e-3`` gave 0.329x, ``1 - 1e-4`` 0.251x, ``1 - 1e-5`` 0.243x; at 1/3,
        ``1 - 1e-5`` 0.2505x and ``1 - 1e-6`` 0.2498x.
    precision : {"single", "double"}, optional
        Arithmetic of the screen transforms and of the batched filter in
        :meth:`predict` and :meth:`step`: ``"single"`` (default) halves their cost;
        models, gains and Modes data are always double precision. In single precision
        :meth:`step` and :meth:`predict` agree only to float32 rounding (measured 6e-7
        of the predictions' peak with the harmonic extension, 6e-5 with the
        biharmonic one): :meth:`predict` computes the edge sources of a block of frames
        with one float32 matrix product, :meth:`step` with one matrix-vector product per
        frame, and the two sum the pupil pixels in different orders (given the same
        sources, the FFTs and the filter recursion of the two paths are bit-identical;
        the masked FFT has no edge sources and agrees exactly). With ``"double"`` they
        agree to ~1e-15 (harmonic) and ~2e-13 (biharmonic) relative, and the closed-loop
        replay at unit DM gain reproduces the open-loop replay to 1e-9
        (tests/test_closed_loop.py).
    peak_options : mapping, optional
        Further keyword arguments of :func:`lqgfourier.spectra.fit_peaks`.
    progress : bool, optional
        tqdm progress bar over the per-mode fits.

    Attributes
    ----------
    peaks_ : tuple of lqgfourier.spectra.Peak
        Every AR(1) term of the per-mode PSD fits (``.k, .l, .freq_hz, .alpha, .sigma2,
        .kind``), mode by mode, the DC term first (wind-layer terms included for the
        modes that miss a layer).
    peak_fit_ : lqgfourier.spectra.PeakFit
        The per-mode fit (peaks grouped by mode, status, summary).
    terms_ : tuple of tuple of lqgfourier.spectra.Peak
        The AR(1) terms of each fitted mode's filter model: :attr:`peak_fit_`'s, except
        for the modes below ``layer_cutoff`` (the layer-only model).
    layers_ : tuple
        Identified wind layers (each with ``.vx``, ``.vy`` in m/s); empty for Modes data
        or ``wind=False``.
    layer_shares_ : ndarray, shape ``(len(layers_),)``
        Each layer's share of the turbulence used by the layer-only model
        (:func:`lqgfourier.wind.layer_shares`; 0 for the weak layers left out).
    layer_cutoff_ : float
        The layer cutoff used (the one chosen by ``layer_cutoff="auto"``).
    modes_ : tuple of (int, int)
        The fitted modes: ``(k, l)`` on the grid of :attr:`transform_` for Screens,
        ``(column, 0)`` for Modes.
    noise_var_ : ndarray, shape (n_modes,)
        Measurement-noise variance of each fitted mode (coefficient unit squared).
    transform_ : EdgeTransform or None
        Screen-to-coefficient transform (Screens only).
    bank_ : lqgfourier.kalman.FilterBank
        Steady-state filters of every coefficient cell (Screens: the ``rfft2`` layout of
        :attr:`transform_`, conjugate partners included).
    fit_summary_ : PFCFitSummary
        Counts and timings.
    kind_, frame_shape_, dt_, diameter_, pupil_
        As for every predictor.

    Raises
    ------
    ValueError
        From :meth:`fit` for training shorter than ``nperseg`` frames or bad options;
        :class:`~lqgfourier.NotFittedError` when used before :meth:`fit`.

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

    # -- fitting ---------------------------------------------------------------------------
    def _check_options(self) -> None:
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

    def fit(self, data: DataSet) -> Self:
        """Fit the per-mode AR(1)-layer models and their steady-state Kalman gains.

        Parameters
        ----------
        data : Screens or Modes
            Training data, at least ``nperseg`` frames.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            For fewer than ``nperseg`` frames or bad options.
        """
        self._fit_metadata(data)
        self._check_options()
        lag = self._validated_lag()
        nperseg = int(self.nperseg)
        require_frames(data, nperseg, what=f"PFC with nperseg={nperseg}")
        timings: dict[str, float] = {}

        clock = time.perf_counter()
        transform: EdgeTransform | None = None
        if isinstance(data, Screens):
            transform = edge_transform(
                data.pupil,
                diameter=data.diameter,
                method=self.edge,  # type: ignore[arg-type]
                pad_factor=self.pad_factor,
                dtype=np.float32 if self.precision == "single" else np.float64,
            )
            unique = np.flatnonzero(transform.unique_cells())
            kk, ll = transform.mode_indices()
            modes = list(
                zip(kk.ravel()[unique].tolist(), ll.ravel()[unique].tolist(), strict=True)
            )
            coeffs = np.empty((data.n_frames, unique.size), dtype=transform.complex_dtype)
            for start in range(0, data.n_frames, _FRAME_BLOCK):
                block = transform.forward(data.phase[start : start + _FRAME_BLOCK])
                coeffs[start : start + block.shape[0]] = block.reshape(block.shape[0], -1)[
                    :, unique
                ]
        else:
            coeffs = np.asarray(data.values)
            modes = [(m, 0) for m in range(data.n_modes)]
        timings["transform"] = time.perf_counter() - clock

        clock = time.perf_counter()
        psd = mode_psd(coeffs, dt=data.dt, nperseg=nperseg)
        # Modes that may take the layer-only model, and (for layer_cutoff="auto") the end of
        # the training series, on which the cutoff is chosen by the filters' residual.
        auto = self.layer_cutoff == "auto"
        max_cutoff = max(LAYER_CUTOFFS) if auto else float(self.layer_cutoff)
        radius = np.hypot(*np.array(modes, dtype=float).T)
        candidates = np.zeros(0, dtype=int)
        tail: np.ndarray | None = None
        if transform is not None and self.wind and max_cutoff > 0:
            candidates = np.flatnonzero(radius < max_cutoff * transform.size / 2)
            if auto:
                tail = np.array(coeffs[-(_CUTOFF_WARMUP + _CUTOFF_SCORED) :])
        del coeffs
        timings["psd"] = time.perf_counter() - clock

        clock = time.perf_counter()
        fit = fit_peaks(
            psd,
            modes=modes,
            max_peaks=int(self.max_peaks),
            fit_dc=bool(self.fit_dc),
            dc_sigma2=self.dc_sigma2,  # type: ignore[arg-type]
            progress=bool(self.progress),
            **dict(self.peak_options or {}),
        )
        timings["peaks"] = time.perf_counter() - clock

        clock = time.perf_counter()
        layers: tuple[Any, ...] = ()
        shares = np.zeros(0)
        model: tuple[tuple[Peak, ...], ...] = ()
        n_layer_model = 0
        if transform is not None and self.wind:
            diameter = transform.grid_diameter_m
            layers = tuple(identify_layers(fit, diameter=diameter, n=transform.size))
            if self.prune and layers:
                fit = _prune_to_layers(fit, layers, diameter, float(self.prune_hz))
            fit = fill_unresolved(fit, layers, diameter=diameter, variance=psd.variance())
            fit = _add_missing_layers(
                fit, layers, diameter, variance=psd.variance(), min_share=_MIN_LAYER_SHARE
            )
            shares, model = _layer_model(
                fit,
                layers,
                transform,
                candidates,
                variance=psd.variance(),
                radius=float(self.layer_radius),
            )
        timings["wind"] = time.perf_counter() - clock

        clock = time.perf_counter()
        if self.noise_var == "auto":
            noise = np.asarray(estimate_noise_var(psd), dtype=float)
        elif transform is not None:
            noise = float(self.noise_var) * _noise_gain(transform)
        else:
            noise = np.full(len(modes), float(self.noise_var))
        alpha, sigma2 = _padded_layers(fit.peaks)
        gains = steady_state_gains(alpha, sigma2, noise)
        gain = gains.gain
        n_fallback = gains.n_fallback
        cutoff = 0.0
        cutoff_rms: dict[float, float] = {}
        terms = fit.peaks
        if model:
            assert transform is not None  # the layer model needs Screens (checked above)
            layer_alpha, layer_sigma2 = _padded_layers(model)
            layer_gains = steady_state_gains(layer_alpha, layer_sigma2, noise[candidates])
            n_fallback += layer_gains.n_fallback
            if tail is not None:
                timings["gains"] = time.perf_counter() - clock
                clock = time.perf_counter()
                cutoff, cutoff_rms = _choose_cutoff(
                    transform,
                    tail,
                    (alpha, gain),
                    (layer_alpha, layer_gains.gain),
                    candidates,
                    radius,
                    lag=lag,
                )
                timings["layer_cutoff"] = time.perf_counter() - clock
                clock = time.perf_counter()
            else:
                cutoff = max_cutoff
            use = radius[candidates] < cutoff * transform.size / 2
            alpha, gain = _replace_rows(
                (alpha, gain), (layer_alpha[use], layer_gains.gain[use]), candidates[use]
            )
            replaced = list(terms)
            for i, mode_terms, chosen in zip(candidates, model, use, strict=True):
                if chosen:
                    replaced[i] = mode_terms
            terms = tuple(replaced)
            n_layer_model = int(use.sum())
        del tail
        if transform is not None:
            alpha, gain = _all_cells(transform, alpha, gain)
        bank = bank_from_gains(alpha, gain, lag=lag)
        timings["gains"] = timings.get("gains", 0.0) + time.perf_counter() - clock

        self.transform_ = transform
        self.modes_ = tuple(modes)
        self.peak_fit_ = fit
        self.peaks_ = fit.all_peaks()
        self.terms_ = terms
        self.layers_ = layers
        self.layer_shares_ = shares
        self.layer_cutoff_ = cutoff
        self.noise_var_ = noise
        self.bank_ = bank
        self.is_real_ = isinstance(data, Modes) and not np.iscomplexobj(data.values)
        self.fit_summary_ = PFCFitSummary(
            n_modes=len(modes),
            n_fitted=sum(1 for st in fit.status if st == "fit"),
            n_dc_only=sum(1 for st in fit.status if st == "dc-only"),
            n_wind_assigned=sum(1 for st in fit.status if st == "wind"),
            n_wind_terms=len(fit.all_peaks("wind")),
            n_peaks=len(fit.all_peaks("fit")),
            n_failed_fits=fit.summary.n_failed,
            n_layers_max=int(bank.n_layers.max(initial=0)),
            n_dare_fallback=n_fallback,
            n_direct=bank.n_direct,
            n_layer_model=n_layer_model,
            layer_cutoff=cutoff,
            cutoff_rms_nm=cutoff_rms,
            noise_var_median=float(np.median(noise)),
            edge=self.edge if transform is not None else "modes",
            grid_size=transform.size if transform is not None else 0,
            peak_summary=fit.summary,
            timings_s=timings,
        )
        self.reset()
        return self

    # -- prediction ------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        super()._check_fitted()
        if not hasattr(self, "bank_"):
            from .base import NotFittedError

            raise NotFittedError("this PFC is not fitted yet; call fit(train) first")

    def predict(self, data: DataSet) -> np.ndarray:
        """Causal predictions: ``out[t]`` from frames ``<= t - lag``, NaN for ``t < lag``.

        The steady-state filters start from a zero state at the first test frame and run
        over the whole set, all modes vectorised (:meth:`lqgfourier.kalman.FilterBank.run`).

        Parameters
        ----------
        data : Screens or Modes
            Test data shaped like the training data.

        Returns
        -------
        ndarray
            Shaped like ``data.array``: float64 screens (zero outside the pupil) or modes
            (complex if the data are complex).
        """
        self._check_predict_data(data)
        self._check_fitted()
        lag = self._validated_lag()
        out = self._nan_output(data)
        if isinstance(data, Screens):
            tr = self.transform_
            assert tr is not None  # fitted on Screens (checked above)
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
            return out
        if data.n_frames > lag:
            pred = self.bank_.run(np.asarray(data.values[:-lag]))
            out[lag:] = pred.real if self.is_real_ else pred
        return out

    def step(self, frame: np.ndarray) -> np.ndarray:
        """Push the newest frame; return the prediction of the frame ``lag`` steps later.

        The online filter continues from the previous call (or from zero after
        :meth:`fit` and :meth:`reset`); ``step`` over a series gives what
        :meth:`predict` gives for it, shifted by ``lag`` (to ~1e-13 relative or better
        with ``precision="double"``, to float32 rounding with ``"single"``; see
        ``precision``).

        Parameters
        ----------
        frame : ndarray
            One screen ``(n, n)`` in nm, or one row of mode values ``(n_modes,)``.

        Returns
        -------
        ndarray
            Shaped like ``frame`` (screens: float64, zero outside the pupil).
        """
        frame = self._check_frame(frame)
        if self.kind_ == "screens":
            tr = self.transform_
            assert tr is not None
            y = tr.forward(frame, scaled=False)
            pred = self._online.advance(y.reshape(1, -1))
            return tr.inverse(pred.reshape(y.shape)).astype(np.float64)
        pred = self._online.advance(frame[None, :])[0]
        return pred.real if self.is_real_ else pred

    def reset(self) -> None:
        """Restart the online filter of :meth:`step` from a zero state."""
        if hasattr(self, "bank_"):
            if self.transform_ is not None:
                self._online = self.bank_.start(
                    scale=self.transform_.scale.ravel(), dtype=self.transform_.complex_dtype
                )
            else:
                self._online = self.bank_.start()

    # -- analysis --------------------------------------------------------------------------
    def _check_mode(self, mode: ModeLike) -> ModeLike:
        self._check_fitted()
        if self.kind_ == "modes" or self.transform_ is None:
            return super()._check_mode(mode)
        size = self.transform_.size
        if not (isinstance(mode, tuple) and len(mode) == 2):
            raise ValueError(f"mode must be a Fourier mode (k, l) for Screens data, got {mode!r}")
        lo, hi = -(size // 2), (size + 1) // 2
        for name, value in zip(("k", "l"), mode, strict=True):
            check_int(value, name)
            if not lo <= value < hi:
                raise ValueError(
                    f"mode index {name}={value} must lie in [{lo}, {hi}): PFC's modes live on "
                    f"the {size} x {size} grid of its edge transform (grid side "
                    f"{self.transform_.grid_diameter_m:g} m)"
                )
        return (int(mode[0]), int(mode[1]))

    def transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        r"""The steady-state filter of one mode, measurement to ``lag``-ahead prediction.

        With ``x(t|t) = F x(t-1|t-1) + K y(t)``, ``F = (I - K C) A``, and the prediction
        ``H x(t|t)`` (``H = C A^lag``), the filter is
        ``H(z) = H (I - F z^-1)^-1 K``, discrete with the training ``dt``.

        Complex modes have complex coefficients, which python-control silently drops.
        For them the result is the exact **2x2 real form** acting on ``(Re c, Im c)``,
        ``[[Re H, -Im H], [Im H, Re H]]`` (inputs and outputs ordered real part first,
        all four entries over the real denominator ``D conj(D)``);
        :func:`lqgfourier.rejection` and the other analysis functions take it and
        recover the complex scalar ``H = N / D``. A mode whose filter has real
        coefficients (e.g. ``(0, 0)``) gives a SISO transfer function, and so does real
        Modes data, where the prediction is the real part of the filter output: there the
        result is ``Re H`` (the filter with impulse response ``Re h``).
        See :func:`lqgfourier.kalman.mode_transfer_function` for the accuracy of the
        polynomial form near poles close to ``z = 1``.

        Parameters
        ----------
        mode : (k, l) or int
            A Fourier mode on the grid of :attr:`transform_` (for ``edge="masked"`` the
            screen's own ``n x n`` grid; with padding, mode ``(k, l)`` of the screen grid is
            ``(pad k, pad l)``), or a column index for Modes.

        Returns
        -------
        control.TransferFunction
        """
        mode = self._check_mode(mode)
        alpha, gain, conjugate = self._mode_filter(mode)
        if conjugate:
            alpha, gain = np.conj(alpha), np.conj(gain)
        return mode_transfer_function(
            alpha, gain, lag=self._validated_lag(), dt=self.dt_, real_input=self.is_real_
        )

    def state_space(self, mode: ModeLike) -> control.StateSpace:
        r"""The exact steady-state filter of one mode as a discrete state space.

        The filter of :meth:`transfer_function`, realised from its matrices instead of
        polynomial coefficients: with the state ``s(t) = x(t-1|t-1)``,
        ``s(t+1) = F s(t) + K y(t)`` and the prediction ``H F s(t) + H K y(t)``
        (``F = (I - K C) A``, ``H = C A^lag``), i.e.
        ``control.ss(real_form(F), real_form(K), real_form(H F), real_form(H K), dt)``
        (:func:`lqgfourier.kalman.mode_state_space`). Polynomial coefficients of modes with
        several AR(1) terms near ``z = 1`` lose precision (spurious unstable closed loops
        in the analysis); the state matrix keeps its poles to machine precision, so the
        analysis functions (:func:`lqgfourier.rejection`,
        :func:`lqgfourier.stability_margins`, :func:`lqgfourier.margin_map`, ...) use
        this method when it exists.

        Forms, as for :meth:`transfer_function`: complex filters give the 2x2 real form
        on ``(Re c, Im c)`` (``2 L`` states for ``L`` AR(1) terms); filters with real
        coefficients (e.g. mode ``(0, 0)``) and real Modes data (prediction = real part of
        the filter output) give a SISO system (first input column and first output row
        of the real form).

        Parameters
        ----------
        mode : (k, l) or int
            As for :meth:`transfer_function`.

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
        >>> p = lf.PFC(lag=2, nperseg=1024, progress=False).fit(data)
        >>> sys = p.state_space(0)
        >>> sys.ninputs, sys.noutputs, sys.dt == dt
        (2, 2, True)
        >>> bool(np.max(np.abs(sys.poles())) < 1)  # a stable filter
        True
        """
        mode = self._check_mode(mode)
        alpha, gain, conjugate = self._mode_filter(mode)
        if conjugate:
            alpha, gain = np.conj(alpha), np.conj(gain)
        return mode_state_space(
            alpha, gain, lag=self._validated_lag(), dt=self.dt_, real_input=self.is_real_
        )

    def _mode_filter(self, mode: ModeLike) -> tuple[np.ndarray, np.ndarray, bool]:
        """AR(1) coefficients and gains of one mode (unpadded), and whether to conjugate."""
        if self.kind_ == "modes":
            cell, conjugate = int(mode), False  # type: ignore[arg-type]
        else:
            tr = self.transform_
            assert tr is not None and isinstance(mode, tuple)
            k, l = mode
            conjugate = k < 0
            if conjugate:
                k, l = -k, -l
            cols = tr.coeff_shape[1]
            cell = (l % tr.size) * cols + (k % tr.size)
        alpha = self.bank_.alpha[cell]
        gain = self.bank_.gain[cell]
        keep = (alpha != 0) | (gain != 0)
        return alpha[keep], gain[keep], conjugate
