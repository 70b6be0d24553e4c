"""The study's comparison on its three atmospheres."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import atmosphere
from ..core.data import Screens
from ..core.interrupts import check_stop
from ..core.validation import check_int
from ..evaluation.contrast import ContrastCurve, contrast_curves
from ..evaluation.open_loop import ReplayResult, replay
from ..predictors import EOF, PFC, Integrator, LeakyIntegrator
from ..predictors.base import Predictor

# STUDY_RESULTS stays importable from here for scripts written before it moved to .study.
from .study import STUDY_CODE_FACTS, STUDY_CODE_PROVENANCE, STUDY_RESULTS

__all__ = [
    "ATMOSPHERES",
    "PRESETS",
    "AtmosphereOutcome",
    "BattleResult",
    "BattleSizes",
    "battle_predictors",
    "run_battle",
]


ATMOSPHERES = ("single-7", "single-14", "maunakea")


"""The study's simulated atmospheres, in its table's order."""


@dataclass(frozen=True)
class BattleSizes:
    """Training and test sizes of a battle preset, in frames.

    Attributes
    ----------
    name : str
        Preset name.
    n_test : int
        Test frames (the last frames of each simulation).
    n_train_pfc : int
        PFC training frames (the study: 10 000).
    n_train_eof : int
        Global EOF training frames (the study: 60 000).
    n_train_eof_slow : int
        Global EOF training frames for the 7 m/s atmosphere (the study: 90 000).
    n_train_eof_local : int
        Local EOF training frames.
    movie_frames : int
        Residual frames kept for the movie.
    note : str
        What the preset changes from the study, quoted in the report.
    """

    name: str
    n_test: int
    n_train_pfc: int
    n_train_eof: int
    n_train_eof_slow: int
    n_train_eof_local: int
    movie_frames: int = 200
    note: str = ""

    def eof_frames(self, atmosphere_name: str) -> int:
        """Global EOF training frames for one atmosphere.

        Parameters
        ----------
        atmosphere_name : str
            Atmosphere preset; ``"single-7"`` takes :attr:`n_train_eof_slow`.

        Returns
        -------
        int

        Examples
        --------
        >>> from lqgfourier.experiments import PRESETS
        >>> PRESETS["paper"].eof_frames("single-7"), PRESETS["paper"].eof_frames("maunakea")
        (90000, 60000)
        """
        return self.n_train_eof_slow if atmosphere_name == "single-7" else self.n_train_eof

    def total_frames(self, atmosphere_name: str) -> int:
        """Frames to simulate: the longest training set plus the test set.

        Parameters
        ----------
        atmosphere_name : str
            Atmosphere preset.

        Returns
        -------
        int
        """
        longest = max(self.n_train_pfc, self.eof_frames(atmosphere_name), self.n_train_eof_local)
        return longest + self.n_test


PRESETS: dict[str, BattleSizes] = {
    "quick": BattleSizes(
        name="quick",
        n_test=2_000,
        n_train_pfc=10_000,
        n_train_eof=10_000,
        n_train_eof_slow=10_000,
        n_train_eof_local=10_000,
        note=(
            "quick preset: 10 000 training frames for every predictor and 2 000 test "
            "frames; the study trained the global EOF on 60 000 (90 000 at 7 m/s) frames "
            "and tested on 10 000: with 10 000 frames for 5 412 features the global EOF "
            "is data-limited, and its regularisation, chosen on the training frames, "
            "takes it towards the quasi-integrator"
        ),
    ),
    "paper": BattleSizes(
        name="paper",
        n_test=10_000,
        n_train_pfc=10_000,
        n_train_eof=60_000,
        n_train_eof_slow=90_000,
        n_train_eof_local=20_000,
        note="paper preset: the study's training and test sizes",
    ),
}


"""The battle presets by name."""


def battle_predictors(*, lag: int = 2, progress: bool = True) -> dict[str, Predictor]:
    """The battle's unfitted predictors, by report name.

    ``integrator`` is the study's quasi-integrator (the baseline), ``leaky`` a classic AO
    integrator (gain 0.5, no leak: any leak leaves a share of the large low-order
    wavefront uncorrected) replayed as its equivalent predictor, ``pfc`` the Fourier
    Kalman predictor with edge handling, ``eof`` the study's global EOF (``n_history=3``)
    and ``eof-local`` the local EOF (radius 2 pixels), both with the defaults of
    :class:`~lqgfourier.EOF`: ``alpha``, the target form and (global) the rank chosen on
    the training frames by the time-blocked hold-out.

    Parameters
    ----------
    lag : int, optional
        Frames of lag of every predictor (the study: 2).
    progress : bool, optional
        Progress bars in the fits of PFC and the EOFs.

    Returns
    -------
    dict of str to Predictor

    Examples
    --------
    >>> from lqgfourier.experiments import battle_predictors
    >>> list(battle_predictors(progress=False))
    ['integrator', 'leaky', 'pfc', 'eof', 'eof-local']
    """
    return {
        "integrator": Integrator(lag=lag),
        "leaky": LeakyIntegrator(gain=0.5, lag=lag),
        "pfc": PFC(lag=lag, progress=progress),
        "eof": EOF(lag=lag, n_history=3, progress=progress),
        "eof-local": EOF(lag=lag, n_history=3, local_radius=2, progress=progress),
    }


@dataclass(frozen=True, eq=False)
class AtmosphereOutcome:
    """Everything the battle keeps of one atmosphere.

    Attributes
    ----------
    name : str
        Atmosphere preset.
    layers : tuple of Layer
        The true layers (for the wind-identification table).
    result : ReplayResult
        Per-frame residual RMS of every predictor over the inner 7 m.
    predictors : dict of str to Predictor
        The fitted predictors.
    train_frames : dict of str to int
        Training frames used by each predictor.
    fit_seconds, replay_seconds : dict of str to float
        Wall time of each predictor's fit and of its replay.
    contrast : dict of str to ContrastCurve
        Raw contrast behind an ideal coronagraph, by predictor.
    movie : dict of str to ndarray
        A window of screens for the movie: ``"turbulence"`` and the residual of each
        predictor, each ``(movie_frames, n, n)`` float32 nm.
    train : Screens
        The training frames of the PFC (for the PSD figure).
    test : Screens
        The test frames (a memory map of the cache).
    errors : dict of str to str
        Predictors that failed to fit or replay, with the error; they are left out.
    """

    name: str
    layers: tuple[atmosphere.Layer, ...]
    result: ReplayResult
    predictors: dict[str, Predictor]
    train_frames: dict[str, int]
    fit_seconds: dict[str, float]
    replay_seconds: dict[str, float]
    contrast: dict[str, ContrastCurve]
    movie: dict[str, np.ndarray]
    train: Screens
    test: Screens
    errors: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class BattleResult:
    """The outcome of :func:`run_battle`.

    Attributes
    ----------
    sizes : BattleSizes
        The preset used.
    outcomes : dict of str to AtmosphereOutcome
        One per atmosphere.
    lag : int
        Frames of lag.
    seed : int
        Seed of the simulations.
    eval_diameter_m : float
        Diameter of the evaluation circle (7 m).
    wavelength_nm : float
        Wavelength of the Strehl and contrast columns (500 nm).
    seconds : float
        Total wall time.
    """

    sizes: BattleSizes
    outcomes: dict[str, AtmosphereOutcome]
    lag: int
    seed: int
    eval_diameter_m: float
    wavelength_nm: float
    seconds: float

    def eof_choices(self) -> dict[str, dict[str, dict[str, Any]]]:
        """What each EOF chose on its training frames, by atmosphere and predictor.

        Returns
        -------
        dict
            ``{atmosphere: {predictor: choice}}`` with ``alpha_relative`` (None for a
            numeric ``alpha``), ``group_alphas`` (per edge ring, or None), ``alpha_nm2``
            (absolute; the median over pixels for a local EOF or edge rings),
            ``target``, ``rank`` (None: dense) and ``criterion_ratio`` (the criterion's
            RMS over the quasi-integrator's on the validation block).
        """
        out: dict[str, dict[str, dict[str, Any]]] = {}
        for name, outcome in self.outcomes.items():
            for label, predictor in outcome.predictors.items():
                if isinstance(predictor, EOF):
                    out.setdefault(name, {})[label] = _eof_choice(predictor)
        return out

    def notes(self) -> str:
        """The table's notes: the EOFs' choices, and what the study's column measured."""
        lines = []
        for name, choices in self.eof_choices().items():
            for label, c in choices.items():
                alpha = (
                    f"alpha {c['alpha_nm2']:.3g} nm^2"
                    if c["alpha_relative"] is None
                    else f"alpha {c['alpha_relative']:.3g} x the mean eigenvalue "
                    f"({c['alpha_nm2']:.3g} nm^2"
                    + (" median over pixels)" if label != "eof" else ")")
                )
                if c.get("group_alphas"):
                    rings = "/".join(f"{a:.2g}" for a in c["group_alphas"])
                    alpha = f"alpha per edge ring {rings} x the mean eigenvalue (outer to inner)"
                rank = "dense" if c["rank"] is None else f"rank {c['rank']}"
                ratio = c["criterion_ratio"]
                crit = "GCV" if c.get("criterion") == "gcv" else "hold-out"
                checked = "" if ratio is None else f"; {crit} {ratio:.3f}x the integrator"
                lines.append(f"- {name} {label}: {alpha}, {c['target']} target, {rank}{checked}")
        head = "EOF choices (on the training frames only):"
        facts = " ".join(STUDY_CODE_FACTS[:2])
        study = f"The study's column: {facts} (These facts were {STUDY_CODE_PROVENANCE}.)"
        return "\n".join([head, *lines, "", study]) if lines else study

    def rows(self) -> list[dict[str, Any]]:
        """One tidy row per (atmosphere, predictor), with the study's numbers beside."""
        out = []
        for name, outcome in self.outcomes.items():
            study = STUDY_RESULTS.get(name, {})
            base = outcome.result[outcome.result.baseline] if outcome.result.baseline else None
            for row in outcome.result.summary():
                ref = study.get(row.name)
                study_ratio = None
                if ref is not None and "integrator" in study:
                    study_ratio = ref[0] / study["integrator"][0]
                out.append(
                    {
                        "atmosphere": name,
                        "predictor": row.name,
                        "train_frames": outcome.train_frames.get(row.name, 0),
                        "wfe_mean_nm": row.mean_nm,
                        "wfe_std_nm": row.std_nm,
                        "strehl": row.strehl,
                        "ratio": row.ratio,
                        "study_wfe_mean_nm": None if ref is None else ref[0],
                        "study_wfe_std_nm": None if ref is None else ref[1],
                        "study_ratio": study_ratio,
                        "fit_s": outcome.fit_seconds.get(row.name),
                        "replay_s": outcome.replay_seconds.get(row.name),
                        "baseline_mean_nm": None if base is None else base.mean_nm,
                    }
                )
        return out

    def table(self, *, notes: bool = True) -> str:
        """The study's table with ours beside it, as Markdown, and its notes below.

        Parameters
        ----------
        notes : bool, optional
            Append :meth:`notes` after a blank line (default True).

        Returns
        -------
        str
        """
        from ..core.metrics import strehl

        lines = [
            f"| atmosphere | predictor | training frames | WFE (nm) | Strehl @ "
            f"{self.wavelength_nm:g} nm | ratio to integrator | study WFE (nm) | "
            "study ratio | study Strehl (Marechal) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in self.rows():
            ours = f"{r['wfe_mean_nm']:.3g} +/- {r['wfe_std_nm']:.2g}"
            study = (
                ""
                if r["study_wfe_mean_nm"] is None
                else f"{r['study_wfe_mean_nm']:g} +/- {r['study_wfe_std_nm']:g}"
            )
            study_strehl = (
                ""
                if r["study_wfe_mean_nm"] is None
                else f"{100 * float(strehl(r['study_wfe_mean_nm'], self.wavelength_nm)):.2f} %"
            )
            lines.append(
                f"| {r['atmosphere']} | {r['predictor']} | {r['train_frames']} | {ours} | "
                f"{100 * r['strehl']:.2f} % | {r['ratio']:.3f} | {study} | "
                f"{'' if r['study_ratio'] is None else format(r['study_ratio'], '.3f')} | "
                f"{study_strehl} |"
            )
        return "\n".join(lines) + ("\n\n" + self.notes() if notes else "")


def _eof_choice(predictor: EOF) -> dict[str, Any]:
    selection = predictor.selection_
    alpha = np.median(np.atleast_1d(predictor.alpha_))
    ratio = None
    if selection is not None and selection.baseline > 0:
        ratio = float(np.sqrt(selection.score / selection.baseline))
    return {
        "alpha_relative": None if selection is None else float(selection.alpha),
        "group_alphas": (
            None
            if selection is None or selection.group_alphas is None
            else [float(a) for a in selection.group_alphas]
        ),
        "alpha_nm2": float(alpha),
        "target": predictor.target_,
        "rank": predictor.rank_,
        "criterion_ratio": ratio,
        "criterion": None if selection is None else selection.criterion,
    }


def _window(test: Screens, start: int, n_frames: int) -> slice:
    stop = min(test.n_frames, start + n_frames)
    return slice(start, stop)


def _run_atmosphere(
    name: str,
    sizes: BattleSizes,
    *,
    lag: int,
    seed: int,
    eval_diameter_m: float,
    wavelength_nm: float,
    factories: Callable[[], dict[str, Predictor]],
    progress: bool,
    log: Callable[[str], None],
) -> AtmosphereOutcome:
    total = sizes.total_frames(name)
    log(f"[{name}] simulating {total} frames (cached after the first run)")
    screens = atmosphere.simulate(name, n_frames=total, seed=seed, progress=progress)
    layers = atmosphere.profile(name, seed=seed)
    n_train = total - sizes.n_test
    test = screens[n_train:]
    wanted = {
        "pfc": sizes.n_train_pfc,
        "eof": sizes.eof_frames(name),
        "eof-local": sizes.n_train_eof_local,
    }
    predictors = factories()
    fitted: dict[str, Predictor] = {}
    train_frames: dict[str, int] = {}
    fit_seconds: dict[str, float] = {}
    errors: dict[str, str] = {}
    for label, predictor in predictors.items():
        check_stop()
        # Each predictor trains on the frames just before the test set.
        n_use = min(n_train, wanted.get(label, sizes.n_train_pfc))
        log(f"[{name}] fitting {label} on {n_use} frames")
        clock = time.perf_counter()
        try:
            fitted[label] = predictor.fit(screens[n_train - n_use : n_train])
        except (ValueError, np.linalg.LinAlgError) as error:
            errors[label] = f"fit failed: {error}"
            log(f"[{name}] {label}: {errors[label]}")
            continue
        fit_seconds[label] = time.perf_counter() - clock
        train_frames[label] = n_use

    log(f"[{name}] replaying {len(fitted)} predictors on {test.n_frames} frames")
    mask = test.inner_mask(eval_diameter_m)
    replay_seconds: dict[str, float] = {}
    results: dict[str, ReplayResult] = {}
    for label, predictor in fitted.items():
        check_stop()
        clock = time.perf_counter()
        results[label] = replay(
            {label: predictor},
            test,
            eval_mask=mask,
            wavelength_nm=wavelength_nm,
            keep_residuals=True,
            baseline=None,
        )
        replay_seconds[label] = time.perf_counter() - clock
    merged = ReplayResult(
        rms_nm={label: r.rms_nm[label] for label, r in results.items()},
        baseline="integrator" if "integrator" in results else None,
        wavelength_nm=wavelength_nm,
        unit="nm",
        dt=test.dt,
        info={
            "eval_pixels": int(mask.sum()),
            "predictors": {label: repr(p) for label, p in fitted.items()},
        },
    )

    # Contrast and the movie window need the residual screens; keep them only as long as
    # it takes to reduce them (10 000 frames x 5 predictors would be ~1 GB).
    residuals = {label: r.residuals[label] for label, r in results.items() if r.residuals}
    del results
    log(f"[{name}] contrast curves behind an ideal coronagraph at {wavelength_nm:g} nm")
    curves = contrast_curves(residuals, mask, wavelength_nm=wavelength_nm)
    warmup = max(int(np.isnan(rms).sum()) for rms in merged.rms_nm.values())
    window = _window(test, warmup, sizes.movie_frames)
    movie = {"turbulence": np.asarray(test.phase[window], dtype=np.float32)}
    movie |= {label: np.asarray(r[window], dtype=np.float32) for label, r in residuals.items()}
    del residuals

    return AtmosphereOutcome(
        name=name,
        layers=tuple(layers),
        result=merged,
        predictors=fitted,
        train_frames=train_frames,
        fit_seconds=fit_seconds,
        replay_seconds=replay_seconds,
        contrast=curves,
        movie=movie,
        train=screens[n_train - min(n_train, sizes.n_train_pfc) : n_train],
        test=test,
        errors=errors,
    )


def run_battle(
    *,
    preset: str | BattleSizes = "quick",
    atmospheres: Sequence[str] = ATMOSPHERES,
    lag: int = 2,
    seed: int = 0,
    eval_diameter_m: float = 7.0,
    wavelength_nm: float = 500.0,
    predictors: Callable[[], Mapping[str, Predictor]] | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> BattleResult:
    """Run the study's comparison on its three atmospheres.

    Parameters
    ----------
    preset : {"quick", "paper"} or BattleSizes, optional
        Training and test sizes (:data:`PRESETS`).
    atmospheres : sequence of str, optional
        Atmosphere presets (default the study's three).
    lag : int, optional
        Frames of lag (the study: 2).
    seed : int, optional
        Seed of the simulations (and of the Maunakea wind directions).
    eval_diameter_m : float, optional
        Diameter of the evaluation circle in metres (the study: the inner 7 m).
    wavelength_nm : float, optional
        Wavelength of the Strehl column and of the contrast curves (the study: 500 nm).
    predictors : callable, optional
        Returns fresh unfitted predictors by name (default :func:`battle_predictors`);
        called once per atmosphere.
    progress : bool, optional
        Progress bars for the long steps.
    log : callable, optional
        Receives one line per step (default: print to stderr).

    Returns
    -------
    BattleResult

    Raises
    ------
    ValueError
        For an unknown preset or atmosphere, or ``lag < 1``.
    """
    import sys

    sizes = PRESETS.get(preset) if isinstance(preset, str) else preset
    if sizes is None:
        raise ValueError(f"unknown battle preset {preset!r}; choose one of {', '.join(PRESETS)}")
    lag = check_int(lag, "lag", minimum=1)
    for name in atmospheres:
        atmosphere.profile(name, seed=0)  # validates the name before any long work
    if log is None:

        def log(message: str) -> None:
            print(message, file=sys.stderr, flush=True)

    def factories() -> dict[str, Predictor]:
        if predictors is None:
            return battle_predictors(lag=lag, progress=progress)
        return dict(predictors())

    clock = time.perf_counter()
    outcomes = {
        name: _run_atmosphere(
            name,
            sizes,
            lag=lag,
            seed=seed,
            eval_diameter_m=eval_diameter_m,
            wavelength_nm=wavelength_nm,
            factories=factories,
            progress=progress,
            log=log,
        )
        for name in atmospheres
    }
    return BattleResult(
        sizes=sizes,
        outcomes=outcomes,
        lag=lag,
        seed=seed,
        eval_diameter_m=eval_diameter_m,
        wavelength_nm=wavelength_nm,
        seconds=time.perf_counter() - clock,
    )
