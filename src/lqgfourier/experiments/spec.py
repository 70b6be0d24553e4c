"""One run of an experiment, fully specified: :class:`RunSpec`, its key and its table columns."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .. import atmosphere
from ..atmosphere.profiles import Layer
from ..predictors.registry import REGISTRY

__all__ = ["LAG_RANGE", "LOOPS", "METRICS", "RunSpec", "row_columns", "run_key"]


LAG_RANGE = (1, 5)


"""Smallest and largest ``lag`` of a run, in frames."""


LOOPS = ("open", "closed")


"""Replay modes of a run."""


METRICS = ("wfe_mean_nm", "wfe_std_nm", "strehl", "ratio", "fit_s", "replay_s")


"""Per-predictor columns of a row, as ``"NAME.METRIC"``."""


MATCHED = "matched"


"""A hyperparameter ``noise_var = "matched"`` is replaced by the run's noise variance
(nm^2 per pixel), so that PFC's Kalman filter knows the true noise."""


BASELINE = "integrator"


_META = ("run_key", "status", "error", "noise_sigma_nm", "n_scored", "simulate_s", "total_s")


def _plain(value: Any, where: str) -> Any:
    """A hyperparameter value as plain JSON data (bool, int, float, str, lists of them)."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{where} must be finite, got {value}")
        return value
    if isinstance(value, list | tuple):
        return [_plain(v, where) for v in value]
    raise ValueError(
        f"{where} must be a number, a string, a boolean or a list of them, got "
        f"{type(value).__name__} {value!r}"
    )


def _number(value: Any, name: str, *, minimum: float | None = None, strict: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if minimum is not None and (value <= minimum if strict else value < minimum):
        bound = ">" if strict else ">="
        raise ValueError(f"{name} must be {bound} {minimum:g}, got {value:g}")
    return value


def _integer(value: Any, name: str, *, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    value = int(value)
    if value < minimum or (maximum is not None and value > maximum):
        span = f"from {minimum} to {maximum}" if maximum is not None else f">= {minimum}"
        raise ValueError(f"{name} must be {span}, got {value}")
    return value


def _layers(value: Any) -> str | tuple[Layer, ...]:
    if isinstance(value, str):
        if value not in atmosphere.PRESETS:
            raise ValueError(
                f"atmosphere {value!r} is an unknown profile; choose one of "
                f"{', '.join(atmosphere.PRESETS)} or give a list of layers "
                "({vx, vy, cn2_weight, height_m})"
            )
        return value
    if isinstance(value, Layer):
        return (value,)
    if isinstance(value, list | tuple) and value:
        layers = []
        for i, item in enumerate(value):
            if isinstance(item, Layer):
                layers.append(item)
                continue
            if not isinstance(item, Mapping):
                raise ValueError(
                    f"atmosphere layer {i} must be a table {{vx, vy, cn2_weight, height_m}}, "
                    f"got {item!r}"
                )
            unknown = set(item) - {"vx", "vy", "cn2_weight", "height_m"}
            if unknown or not {"vx", "vy"} <= set(item):
                raise ValueError(
                    f"atmosphere layer {i} needs vx and vy (m/s) and may have cn2_weight and "
                    f"height_m, got keys {sorted(item)}"
                )
            for key, number in item.items():
                _number(number, f"atmosphere layer {i} {key}")
            layers.append(Layer(**{k: float(v) for k, v in item.items()}))
        return tuple(layers)
    raise ValueError(
        f"atmosphere must be a preset name ({', '.join(atmosphere.PRESETS)}) or a non-empty "
        f"list of layers, got {value!r}"
    )


def _predictor_table(value: Any, registry: Mapping[str, type]) -> dict[str, dict[str, Any]]:
    if not isinstance(value, Mapping) or not value:
        raise ValueError(
            "predictors must be a table of NAME -> hyperparameters, e.g. "
            '{"eof": {"n_history": 3, "alpha": 1.0}}'
        )
    out: dict[str, dict[str, Any]] = {}
    for name, params in value.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"predictor name {name!r} must be an identifier such as eof_local")
        if params is None:
            params = {}
        if not isinstance(params, Mapping):
            raise ValueError(
                f"predictors.{name} must be a table of hyperparameters, got {params!r}"
            )
        params = dict(params)
        class_name = params.get("class", name)
        if class_name not in registry:
            raise ValueError(
                f"unknown predictor {class_name!r} (predictors.{name}); available: "
                f"{', '.join(registry)}; a variant names its class, e.g. "
                '[predictors.eof_local] class = "eof"'
            )
        if name == BASELINE and class_name != BASELINE:
            raise ValueError(
                f"the name {BASELINE!r} is reserved for the quasi-integrator baseline; "
                f"give predictors.{name} another name"
            )
        accepted = _init_params(registry[class_name])
        for key in params:
            if key == "class":
                continue
            if key == "lag":
                raise ValueError(
                    f"predictors.{name}.lag: the lag is a run parameter; set lag in [base] "
                    "or [sweep], not per predictor"
                )
            if key not in accepted:
                raise ValueError(
                    f"predictors.{name} has unknown hyperparameter {key!r}; "
                    f"{registry[class_name].__name__} takes {', '.join(sorted(accepted))}"
                )
        out[name] = {
            key: _plain(v, f"predictors.{name}.{key}") for key, v in sorted(params.items())
        }
    if BASELINE not in out:
        out = {BASELINE: {}, **out}
    return out


def _init_params(cls: type) -> set[str]:
    signature = inspect.signature(cls.__init__)  # type: ignore[misc]
    return {
        name
        for name, p in signature.parameters.items()
        if name not in ("self", "lag") and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
    }


@dataclass(frozen=True)
class RunSpec:
    """Everything one experiment run depends on; two equal specs give the same numbers.

    Parameters
    ----------
    atmosphere : str or sequence of Layer (or of ``{vx, vy, cn2_weight, height_m}``)
        A preset of :data:`lqgfourier.atmosphere.PRESETS` or custom layers (m/s, with the
        wind sign of the conventions page, docs/conventions.rst).
    wind_speed : float, optional
        Override of the wind speed in m/s of a single-layer atmosphere, its direction
        kept (unless ``wind_direction_deg`` is given too).
    wind_direction_deg : float, optional
        Override of the wind direction of a single-layer atmosphere, degrees from +x
        towards +y: ``(vx, vy) = speed (cos, sin)``.
    r0 : float
        Fried parameter in metres at ``wavelength_nm`` (default 0.15).
    lag : int
        Frames between measurement and correction, 1 to 5 (default 2).
    n_train, n_test : int
        Training and test frames (defaults 4000 and 2000).
    noise_nm : float
        Standard deviation of the wavefront-sensor noise, nm per pupil pixel per frame
        (default 0).
    snr : float, optional
        Noise level as a signal-to-noise ratio instead
        (:func:`lqgfourier.evaluation.signal_rms`); then ``noise_nm`` must be 0.
    seed : int
        Seeds the atmosphere and (independently) the noise (default 0).
    predictors : mapping of str to mapping
        ``NAME -> hyperparameters``; ``NAME`` is a registry name
        (:data:`lqgfourier.predictors.registry.REGISTRY`: integrator, leaky, pfc, eof,
        ...) or any identifier with a ``"class"`` key naming one, e.g.
        ``{"eof_local": {"class": "eof", "local_radius": 2}}``. ``lag`` comes from the
        spec. ``noise_var = "matched"`` is replaced by the run's noise variance in nm^2.
        The quasi-integrator ``"integrator"`` is always added, as the baseline.
    eval_diameter : float
        Diameter in metres of the scored inner circle (default 7.0, the study's).
    n : int
        Grid side in pixels (default 48, the study's; 16 for fast tests).
    diameter, dt, L0, wavelength_nm : float
        Grid side (m), frame time (s), outer scale (m), wavelength of r0 and of the
        Strehl column (nm); defaults 8.0, 5e-4, 25.0, 500.0.
    loop : {"open", "closed"}
        Open-loop replay (default) or closed loop with ``dm_gain``.
    dm_gain : float
        DM gain of the closed loop (default 1.0; ignored in open loop).

    Raises
    ------
    ValueError
        Naming the field and the fix: an unknown profile, a lag outside 1..5, a wind
        override on a multi-layer atmosphere, an unknown predictor or hyperparameter,
        wrong types.

    Examples
    --------
    >>> from lqgfourier.experiments import RunSpec
    >>> spec = RunSpec(atmosphere="single-14", n=16, n_train=300, n_test=200,
    ...                predictors={"leaky": {"gain": 0.5}}, noise_nm=1.0)
    >>> list(spec.predictors), spec.layers()[0].vy
    (['integrator', 'leaky'], 13.5)
    >>> RunSpec(lag=7)
    Traceback (most recent call last):
    ...
    ValueError: lag must be from 1 to 5, got 7
    """

    atmosphere: str | tuple[Layer, ...] = "single-14"
    wind_speed: float | None = None
    wind_direction_deg: float | None = None
    r0: float = 0.15
    lag: int = 2
    n_train: int = 4000
    n_test: int = 2000
    noise_nm: float = 0.0
    snr: float | None = None
    seed: int = 0
    predictors: dict[str, dict[str, Any]] = field(default_factory=lambda: {BASELINE: {}})
    eval_diameter: float = 7.0
    n: int = 48
    diameter: float = 8.0
    dt: float = 5e-4
    L0: float = 25.0
    wavelength_nm: float = 500.0
    loop: str = "open"
    dm_gain: float = 1.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "atmosphere", _layers(self.atmosphere))
        for name in ("wind_speed", "wind_direction_deg"):
            value = getattr(self, name)
            if value is not None:
                minimum = 0.0 if name == "wind_speed" else None
                set_(self, name, _number(value, name, minimum=minimum, strict=False))
        if (self.wind_speed is not None or self.wind_direction_deg is not None) and len(
            self.layers(base=True)
        ) != 1:
            raise ValueError(
                "wind_speed and wind_direction_deg override a single-layer atmosphere; "
                f"{self.describe_atmosphere()} has several layers: give custom layers instead"
            )
        for name in ("r0", "eval_diameter", "diameter", "dt", "L0", "wavelength_nm", "dm_gain"):
            set_(self, name, _number(getattr(self, name), name, minimum=0.0))
        set_(self, "lag", _integer(self.lag, "lag", minimum=LAG_RANGE[0], maximum=LAG_RANGE[1]))
        set_(self, "n_train", _integer(self.n_train, "n_train", minimum=2))
        set_(self, "n_test", _integer(self.n_test, "n_test", minimum=self.lag + 1))
        set_(self, "n", _integer(self.n, "n", minimum=2))
        set_(self, "seed", _integer(self.seed, "seed", minimum=0))
        set_(self, "noise_nm", _number(self.noise_nm, "noise_nm", minimum=0.0, strict=False))
        if self.snr is not None:
            if self.snr != math.inf:
                set_(self, "snr", _number(self.snr, "snr", minimum=0.0))
            if self.noise_nm != 0.0:
                raise ValueError(
                    f"give the noise as noise_nm or as snr, not both (noise_nm={self.noise_nm:g}, "
                    f"snr={self.snr:g}); set noise_nm = 0 to use snr"
                )
        if self.loop not in LOOPS:
            raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {self.loop!r}")
        set_(self, "predictors", _predictor_table(self.predictors, REGISTRY))

    def __hash__(self) -> int:
        return hash(self.key)

    # -- derived quantities ---------------------------------------------------------------
    def layers(self, *, base: bool = False) -> tuple[Layer, ...]:
        """The atmosphere's layers, with the wind overrides applied (unless ``base``).

        For ``"maunakea"`` the directions are those :func:`~lqgfourier.atmosphere.frozen_flow`
        draws from ``seed``.

        Parameters
        ----------
        base : bool, optional
            The preset's or custom layers without the wind overrides.

        Returns
        -------
        tuple of Layer

        Examples
        --------
        >>> from lqgfourier.experiments import RunSpec
        >>> RunSpec(atmosphere="single-14", wind_speed=5.0, wind_direction_deg=0.0).layers()
        (Layer(vx=5.0, vy=0.0, cn2_weight=1.0, height_m=0.0),)
        """
        if isinstance(self.atmosphere, str):
            layers = atmosphere.profile(self.atmosphere, seed=self.seed)
        else:
            layers = self.atmosphere
        if base or (self.wind_speed is None and self.wind_direction_deg is None):
            return layers
        (layer,) = layers
        speed = layer.speed if self.wind_speed is None else self.wind_speed
        if self.wind_direction_deg is None:
            angle = math.atan2(layer.vy, layer.vx)
        else:
            angle = math.radians(self.wind_direction_deg)
        return (
            dataclasses.replace(layer, vx=speed * math.cos(angle), vy=speed * math.sin(angle)),
        )

    def describe_atmosphere(self) -> str:
        """The preset name, or ``"custom (N layers)"``."""
        if isinstance(self.atmosphere, str):
            return self.atmosphere
        return f"custom ({len(self.atmosphere)} layers)"

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain JSON data (layers as tables); ``RunSpec(**d)`` rebuilds it."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "atmosphere" and not isinstance(value, str):
                value = [dataclasses.asdict(layer) for layer in value]
            elif f.name == "predictors":
                value = {name: dict(params) for name, params in value.items()}
            out[f.name] = value
        return out

    @property
    def key(self) -> str:
        """Stable run key: 16 hex digits of the SHA-256 of :meth:`to_dict` as JSON."""
        return run_key(self)

    def replace(self, **changes: Any) -> RunSpec:
        """A copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            New values of fields of :class:`RunSpec`, by name.

        Returns
        -------
        RunSpec

        Raises
        ------
        ValueError
            If a new value is invalid (as in :class:`RunSpec`).

        Examples
        --------
        >>> from lqgfourier.experiments import RunSpec
        >>> RunSpec().replace(lag=3).lag
        3
        """
        return dataclasses.replace(self, **changes)

    def flat(self) -> dict[str, Any]:
        """The spec as CSV cells: one column per field, ``NAME.OPTION`` per hyperparameter."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "atmosphere":
                if not isinstance(value, str):
                    value = json.dumps([dataclasses.astuple(layer) for layer in value])
            elif f.name == "predictors":
                value = ",".join(value)
            out[f.name] = value
        for name, params in self.predictors.items():
            for key, value in params.items():
                out[f"{name}.{key}"] = json.dumps(value) if isinstance(value, list) else value
        return out

    def simulation_key(self) -> tuple[Any, ...]:
        """What the simulated atmosphere depends on (runs sharing it share the cache)."""
        layers = tuple(dataclasses.astuple(layer) for layer in self.layers())
        return (
            layers,
            self.seed,
            self.n_train + self.n_test,
            self.n,
            self.diameter,
            self.r0,
            self.wavelength_nm,
            self.dt,
            self.L0,
        )


def run_key(spec: RunSpec) -> str:
    """Stable key of a run: 16 hex digits of the SHA-256 of the spec as sorted JSON.

    The same spec gives the same key in every process and session, so a sweep can skip
    the runs its CSV already holds.

    Parameters
    ----------
    spec : RunSpec
        The run.

    Returns
    -------
    str
        16 hexadecimal digits.

    Examples
    --------
    >>> from lqgfourier.experiments import RunSpec, run_key
    >>> run_key(RunSpec()) == run_key(RunSpec()) != run_key(RunSpec(lag=3))
    True
    """
    text = json.dumps(spec.to_dict(), sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def row_columns(spec: RunSpec) -> list[str]:
    """The columns of :func:`run_one`'s row for ``spec``, in order.

    Parameters
    ----------
    spec : RunSpec
        The run.

    Returns
    -------
    list of str
        The spec's fields and hyperparameters, the run's metadata, then
        ``NAME.METRIC`` for every predictor and metric of :data:`METRICS`.

    Examples
    --------
    >>> from lqgfourier.experiments import RunSpec, row_columns
    >>> row_columns(RunSpec())[-2:]
    ['integrator.fit_s', 'integrator.replay_s']
    """
    columns = list(spec.flat())
    columns += list(_META)
    for name in spec.predictors:
        columns += [f"{name}.{metric}" for metric in METRICS]
    return columns
