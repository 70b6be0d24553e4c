"""Run one :class:`RunSpec`: simulate, add noise, fit, replay, and return one table row."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from .. import atmosphere
from ..atmosphere.profiles import Layer
from ..core.data import DataSet, Screens
from ..evaluation.noise import add_wfs_noise, noise_sigma
from ..evaluation.open_loop import ReplayResult, replay
from .spec import BASELINE, MATCHED, METRICS, RunSpec, _init_params, row_columns

if TYPE_CHECKING:
    import control

    from ..predictors.base import ModeLike, Predictor

from ..predictors.registry import REGISTRY

__all__ = ["run_one", "simulate_truth"]


def simulate_truth(spec: RunSpec, *, cache: bool = True, progress: bool = False) -> Screens:
    """The ``n_train + n_test`` noiseless frames of ``spec`` (from the cache if there).

    Parameters
    ----------
    spec : RunSpec
        The run.
    cache : bool, optional
        Use the on-disk screen cache of :func:`lqgfourier.atmosphere.frozen_flow`.
    progress : bool, optional
        Show the simulation's progress bar.

    Returns
    -------
    Screens
        In nm, with the spec's grid, pupil and ``dt``.

    Examples
    --------
    >>> from lqgfourier.experiments import RunSpec, simulate_truth
    >>> spec = RunSpec(n=16, n_train=30, n_test=10, seed=1)
    >>> simulate_truth(spec, cache=False).phase.shape
    (40, 16, 16)
    """
    if (
        isinstance(spec.atmosphere, str)
        and spec.wind_speed is None
        and (spec.wind_direction_deg is None)
    ):
        profile: str | tuple[Layer, ...] = spec.atmosphere
    else:
        profile = spec.layers()
    return atmosphere.simulate(
        profile,
        n_frames=spec.n_train + spec.n_test,
        seed=spec.seed,
        n=spec.n,
        diameter=spec.diameter,
        r0=spec.r0,
        wavelength_nm=spec.wavelength_nm,
        dt=spec.dt,
        L0=spec.L0,
        cache=cache,
        progress=progress,
    )


class _Timed:
    """A predictor that adds the seconds spent in ``predict`` to ``seconds``."""

    def __init__(self, inner: Predictor) -> None:
        self.inner = inner
        self.lag = inner.lag
        self.seconds = 0.0

    def fit(self, data: DataSet) -> Self:
        self.inner.fit(data)
        return self

    def predict(self, data: DataSet) -> np.ndarray:
        start = time.perf_counter()
        try:
            return self.inner.predict(data)
        finally:
            self.seconds += time.perf_counter() - start

    def step(self, frame: np.ndarray) -> np.ndarray:
        return self.inner.step(frame)

    def reset(self) -> None:
        self.inner.reset()

    def transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        return self.inner.transfer_function(mode)

    def __repr__(self) -> str:
        return repr(self.inner)


def _build(spec: RunSpec, sigma: float) -> dict[str, Any]:
    registry = REGISTRY
    built = {}
    for name, params in spec.predictors.items():
        kwargs = {k: v for k, v in params.items() if k != "class"}
        cls = registry[params.get("class", name)]
        if kwargs.get("noise_var") == MATCHED:
            kwargs["noise_var"] = sigma**2
        if "progress" in _init_params(cls) and "progress" not in kwargs:
            kwargs["progress"] = False  # runs go to workers: one sweep-wide bar instead
        built[name] = cls(lag=spec.lag, **kwargs)
    return built


def _cell(value: float | None) -> float | None:
    return None if value is None else float(value)


def run_one(spec: RunSpec, *, cache: bool = True) -> dict[str, Any]:
    """Run one experiment and return its tidy row; never raises for a failing run.

    Parameters
    ----------
    spec : RunSpec
        The run.
    cache : bool, optional
        Use the on-disk screen cache of :func:`lqgfourier.atmosphere.frozen_flow`
        (default True).

    Returns
    -------
    dict
        The columns of :func:`row_columns`: the spec's fields (:meth:`RunSpec.flat`);
        ``run_key``; ``status`` (``"ok"`` or ``"error"``) and ``error`` (one line,
        ``"stage: ExceptionType: message"``, empty when ok); ``noise_sigma_nm`` (the noise
        standard deviation applied, nm per pixel); ``n_scored`` (test frames scored,
        common to all predictors); ``simulate_s`` and ``total_s`` (seconds); and per
        predictor ``NAME.wfe_mean_nm``, ``NAME.wfe_std_nm`` (mean and std over frames of
        the residual RMS, nm), ``NAME.strehl`` (Marechal at ``wavelength_nm``),
        ``NAME.ratio`` (mean over the quasi-integrator's), ``NAME.fit_s`` and
        ``NAME.replay_s`` (seconds). Metric cells are None in an error row.

    Examples
    --------
    >>> from lqgfourier.experiments import RunSpec, run_one
    >>> spec = RunSpec(n=16, n_train=200, n_test=200, noise_nm=2.0, seed=1)
    >>> row = run_one(spec, cache=False)
    >>> row["status"], row["noise_sigma_nm"], round(row["integrator.ratio"], 3)
    ('ok', 2.0, 1.0)
    >>> run_one(spec.replace(predictors={"leaky": {"gain": -1.0}}), cache=False)["error"]
    'fit leaky: ValueError: gain must be > 0, got -1.0'
    """
    start = time.perf_counter()
    row: dict[str, Any] = dict.fromkeys(row_columns(spec))
    row.update(spec.flat())
    row.update(run_key=spec.key, status="ok", error="")
    stage = "simulate"
    try:
        truth = simulate_truth(spec, cache=cache)
        row["simulate_s"] = time.perf_counter() - start
        stage = "noise"
        sigma = noise_sigma(
            truth, noise_nm=None if spec.snr is not None else spec.noise_nm, snr=spec.snr
        )
        row["noise_sigma_nm"] = sigma
        train, test = truth.split(spec.n_train)
        # One generator for all the run's noise, independent of the atmosphere's draws.
        rng = np.random.default_rng([spec.seed, 0x6E6F697365])
        noisy_train = add_wfs_noise(train, noise_nm=sigma, seed=rng)
        predictors = _build(spec, sigma)
        for name, p in predictors.items():
            stage = f"fit {name}"
            t0 = time.perf_counter()
            p.fit(noisy_train)
            row[f"{name}.fit_s"] = time.perf_counter() - t0
        stage = "replay"
        eval_mask = test.inner_mask(spec.eval_diameter)
        result = _replay(spec, predictors, test, rng, sigma, eval_mask, row)
        for summary in result.summary():
            row[f"{summary.name}.wfe_mean_nm"] = summary.mean_nm
            row[f"{summary.name}.wfe_std_nm"] = summary.std_nm
            row[f"{summary.name}.strehl"] = _cell(summary.strehl)
            row[f"{summary.name}.ratio"] = _cell(summary.ratio)
            row["n_scored"] = summary.n_scored
    except Exception as error:  # recorded, so that the sweep goes on
        message = " ".join(str(error).split()) or "(no message)"
        row.update(status="error", error=f"{stage}: {type(error).__name__}: {message}")
        for name in spec.predictors:
            for metric in METRICS:
                row[f"{name}.{metric}"] = None
        row["n_scored"] = None
    row["total_s"] = time.perf_counter() - start
    return row


def _replay(
    spec: RunSpec,
    predictors: dict[str, Any],
    test: Screens,
    rng: np.random.Generator,
    sigma: float,
    eval_mask: np.ndarray,
    row: dict[str, Any],
) -> ReplayResult:
    if spec.loop == "open":
        noisy_test = add_wfs_noise(test, noise_nm=sigma, seed=rng)
        timed = {name: _Timed(p) for name, p in predictors.items()}
        result = replay(
            timed,
            test,
            measurements=noisy_test,
            eval_mask=eval_mask,
            baseline=BASELINE,
            wavelength_nm=spec.wavelength_nm,
        )
        for name, t in timed.items():
            row[f"{name}.replay_s"] = t.seconds
        return result
    from ..evaluation.closed_loop import replay_closed_loop

    # Every predictor meets the same noise sequence (common random numbers).
    loop_seed = int(rng.integers(2**63))
    rms = {}
    for name, p in predictors.items():
        t0 = time.perf_counter()
        single = replay_closed_loop(
            p,
            test,
            dm_gain=spec.dm_gain,
            noise_nm=sigma,
            seed=loop_seed,
            name=name,
            eval_mask=eval_mask,
            wavelength_nm=spec.wavelength_nm,
            progress=False,
        )
        row[f"{name}.replay_s"] = time.perf_counter() - t0
        rms[name] = single.rms_nm[name]
    return ReplayResult(
        rms_nm=rms,
        baseline=BASELINE,
        wavelength_nm=spec.wavelength_nm,
        unit="nm",
        dt=test.dt,
        info={"closed_loop": {"dm_gain": spec.dm_gain, "noise_nm": sigma}},
    )
