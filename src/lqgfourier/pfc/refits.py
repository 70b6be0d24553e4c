"""One refit of the adaptive PFC: new filters from a window, and the score of a filter.

:class:`ScreenRefit` re-identifies the wind layers of a window of Screens coefficients
(:mod:`lqgfourier.pfc.window_layers`) and rebuilds the layer-only filters only when the
layers have changed; :class:`ModeRefit` reruns :func:`~lqgfourier.pfc.fit_pfc` on a
window of Modes data, which have no wind layers. Both score a filter by the residual RMS
of its predictions, which :class:`~lqgfourier.pfc.AdaptiveRun` compares to decide a
handover.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..core.data import Modes
from ..core.metrics import residual_rms
from ..kalman.bank import bank_from_gains
from ..transforms.edge import EdgeTransform
from .adaptive import Adaptation, LayerSet, Proposal
from .assembly import _all_cells
from .pipeline import fit_pfc
from .window_layers import (
    explained_fraction,
    fit_shares,
    identification_modes,
    identify_velocities,
    lag_covariances,
    lag_design,
    lags_up_to,
    layer_filters,
)

__all__ = ["ModeRefit", "ScreenRefit"]


class ScreenRefit:
    """The refit of a PFC fitted on Screens: layers, change test, layer-only filters.

    Parameters
    ----------
    transform : EdgeTransform
        The fit's screen transform.
    dt : float
        Frame time, seconds.
    noise_var : ndarray, shape (M,)
        The fit's measurement-noise variance of each unique mode.
    layers : LayerSet
        The layers of the fitted model: the first reference of the change test.
    options : Adaptation
        The options.
    lag : int
        Prediction horizon in frames.
    nperseg : int
        The fit's Welch segment length (capped at half the window for the refits).
    radius : float
        ``|alpha|`` of the layer-only terms (PFC's ``layer_radius``).
    innovation : float
        ``1 - |a|^2`` of the layers (from the fitted layers' ``alpha_abs``).
    """

    def __init__(
        self,
        transform: EdgeTransform,
        *,
        dt: float,
        noise_var: np.ndarray,
        layers: LayerSet,
        options: Adaptation,
        lag: int,
        nperseg: int,
        radius: float,
        innovation: float,
    ) -> None:
        self.transform = transform
        self.dt = float(dt)
        self.unique = np.flatnonzero(transform.unique_cells())
        kk, ll = transform.mode_indices()
        self.k = kk.ravel()[self.unique]
        self.l = ll.ravel()[self.unique]
        self.subset = identification_modes(
            self.k, self.l, size=transform.size, n_modes=options.n_modes
        )
        self.noise_var = np.asarray(noise_var, dtype=float)
        self.reference = layers
        self.options = options
        self.lag = lag
        self.nperseg = max(16, min(int(nperseg), options.window // 2))
        self.radius = float(radius)
        self.innovation = float(innovation)

    def propose(self, window: np.ndarray) -> Proposal:
        """New filters from a window, if its layers differ from the reference.

        Parameters
        ----------
        window : ndarray, complex, shape (T, cells)
            Scaled coefficients of every cell of the transform, the newest frame last.

        Returns
        -------
        Proposal
            With a bank only if the new layers explain the window's lagged covariances
            better than the reference by ``options.detect``.
        """
        opts, tr = self.options, self.transform
        timings: dict[str, float] = {}
        clock = time.perf_counter()
        # Only the subset identifies the layers; all the unique cells are needed only
        # if the filters are rebuilt.
        sub = window[:, self.unique[self.subset]]
        ks, ls = self.k[self.subset], self.l[self.subset]
        diameter, dt = tr.grid_diameter_m, self.dt
        velocities = identify_velocities(
            sub,
            ks,
            ls,
            size=tr.size,
            diameter=diameter,
            dt=dt,
            nperseg=self.nperseg,
            max_layers=opts.max_layers + 2,
        )
        timings["identify"] = time.perf_counter() - clock
        if velocities.shape[0] == 0:
            return Proposal(None, timings_s=timings)
        clock = time.perf_counter()
        lags = lags_up_to(opts.tau_max)
        rho = lag_covariances(sub, lags).ravel()
        weights = fit_shares(lag_design(ks, ls, velocities, lags, diameter=diameter, dt=dt), rho)
        if not weights.sum() > 0:
            return Proposal(None, timings_s=timings)
        keep = np.flatnonzero(weights / weights.sum() >= opts.min_share)
        keep = keep[np.argsort(-weights[keep], kind="stable")][: opts.max_layers]
        design = lag_design(ks, ls, velocities[keep], lags, diameter=diameter, dt=dt)
        weights = fit_shares(design, rho)
        if not weights.sum() > 0:
            return Proposal(None, timings_s=timings)
        new = LayerSet(velocities[keep], weights / weights.sum())
        ref = self.reference
        ref_design = lag_design(ks, ls, ref.velocities, lags, diameter=diameter, dt=dt)
        explained = (
            explained_fraction(ref_design, ref.shares, rho),
            explained_fraction(design, weights, rho),
        )
        timings["shares"] = time.perf_counter() - clock
        if explained[1] - explained[0] <= opts.detect:
            return Proposal(None, new, explained, timings)
        clock = time.perf_counter()
        alpha, gain = layer_filters(
            self.k,
            self.l,
            np.mean(np.abs(window[:, self.unique]) ** 2, axis=0),
            new,
            diameter=diameter,
            dt=dt,
            radius=self.radius,
            innovation=self.innovation,
            noise_var=self.noise_var,
        )
        timings["gains"] = time.perf_counter() - clock
        clock = time.perf_counter()
        bank = bank_from_gains(*_all_cells(tr, alpha, gain), lag=self.lag)
        timings["bank"] = time.perf_counter() - clock
        return Proposal(bank, new, explained, timings)

    def examined(self, proposal: Proposal) -> None:
        """Take the layers of a proposal that built filters as the next reference.

        A rejected proposal becomes the reference too, so that the filters are not
        rebuilt at every refit for a change they do not improve on.

        Parameters
        ----------
        proposal : Proposal
            The proposal, after it was scored.
        """
        if proposal.layers is not None and proposal.bank is not None:
            self.reference = proposal.layers

    def frame_rms(self, error: np.ndarray) -> np.ndarray:
        """Pupil residual RMS of each frame, piston removed.

        Parameters
        ----------
        error : ndarray, complex, shape (T, cells)
            Scaled coefficient errors.

        Returns
        -------
        ndarray, shape (T,)
            In nm.
        """
        tr = self.transform
        screens = tr.inverse(error.reshape(-1, *tr.coeff_shape))
        return residual_rms(np.asarray(screens, dtype=np.float64), tr.pupil)


class ModeRefit:
    """The refit of a PFC fitted on Modes: :func:`~lqgfourier.pfc.fit_pfc` on the window.

    Parameters
    ----------
    dt : float
        Frame time, seconds.
    settings : mapping
        The keyword arguments of :func:`~lqgfourier.pfc.fit_pfc` but ``data``;
        ``nperseg`` is capped at half the window.
    real : bool
        The data are real: fit and score the real parts.
    """

    def __init__(self, *, dt: float, settings: Mapping[str, Any], real: bool) -> None:
        self.dt = dt
        self.settings = dict(settings)
        self.settings["progress"] = False
        self.real = real

    def propose(self, window: np.ndarray) -> Proposal:
        """PFC's whole fit of a window.

        Parameters
        ----------
        window : ndarray, shape (T, n_modes)
            Mode values, the newest frame last.

        Returns
        -------
        Proposal
            Without a bank if the fit fails.
        """
        clock = time.perf_counter()
        options = dict(self.settings)
        options["nperseg"] = max(8, min(int(options["nperseg"]), window.shape[0] // 2))
        values = window.real if self.real else window
        try:
            model = fit_pfc(Modes(np.asarray(values), dt=self.dt), **options)
        except (ValueError, np.linalg.LinAlgError):
            return Proposal(None, timings_s={"fit": time.perf_counter() - clock})
        return Proposal(model.bank, timings_s={"fit": time.perf_counter() - clock})

    def examined(self, proposal: Proposal) -> None:
        """Nothing to remember between refits of Modes.

        Parameters
        ----------
        proposal : Proposal
            The proposal, after it was scored.
        """

    def frame_rms(self, error: np.ndarray) -> np.ndarray:
        """RMS over the modes of each frame's error.

        Parameters
        ----------
        error : ndarray, shape (T, n_modes)
            Prediction errors.

        Returns
        -------
        ndarray, shape (T,)
            In the data's unit.
        """
        error = error.real if self.real else error
        return np.sqrt(np.mean(np.abs(error) ** 2, axis=1))
