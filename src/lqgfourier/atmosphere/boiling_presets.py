"""Presets for the boiling and non-stationary generator, and schedules on preset layers."""

from __future__ import annotations

from collections.abc import Sequence

from ..core.validation import SeedLike, check_positive
from .boiling_layer import BoilingLayer, EddyTurnover, TauLike
from .profiles import PRESETS, Layer, profile
from .schedule import Schedule, WindChange

__all__ = [
    "BOILING_PRESETS",
    "PRESET_BOILING",
    "PRESET_TURN_DEG",
    "boiling_profile",
    "with_schedule",
]


BOILING_PRESETS = (
    "single-7-boiling",
    "single-14-boiling",
    "maunakea-boiling",
    "single-14-wind-change",
    "maunakea-wind-change",
)


"""Names accepted by :func:`boiling_profile` and :func:`simulate_boiling`, besides the
frozen-flow presets of :func:`lqgfourier.atmosphere.profile`."""


PRESET_BOILING = EddyTurnover(u_rms=1.0, L0=25.0)


"""The boiling time of every layer of the ``*-boiling`` presets (an assumption, see
:class:`EddyTurnover`)."""


PRESET_TURN_DEG = 150.0


"""The wind turn of the ``*-wind-change`` presets, degrees (the angle of issue 13's trial)."""


def boiling_profile(
    name: str,
    *,
    seed: SeedLike = None,
    change_time_s: float | None = None,
    tau_s: TauLike | None = None,
) -> tuple[BoilingLayer, ...]:
    """Layers of a preset for :func:`lqgfourier.atmosphere.simulate_boiling`.

    - ``"single-7-boiling"``, ``"single-14-boiling"``, ``"maunakea-boiling"``: the
      study's atmospheres (:func:`lqgfourier.atmosphere.profile`), every layer boiling
      with ``tau_s`` (default :data:`PRESET_BOILING`).
    - ``"single-14-wind-change"``, ``"maunakea-wind-change"``: the frozen-flow layers,
      whose winds all turn by :data:`PRESET_TURN_DEG` (150 degrees) at once at
      ``change_time_s``.
    - ``"single-7"``, ``"single-14"``, ``"maunakea"``: the frozen-flow layers as they are.

    Parameters
    ----------
    name : str
        Preset name, one of :data:`BOILING_PRESETS` or of
        :data:`lqgfourier.atmosphere.PRESETS`.
    seed : int, Generator or None
        Draws the wind directions of the Maunakea presets, as
        :func:`lqgfourier.atmosphere.profile` does (the same seed gives the same
        directions).
    change_time_s : float or None, optional
        Time of the turn of the ``*-wind-change`` presets, seconds; required for them,
        refused for the others.
    tau_s : float, callable or None, optional
        Boiling time of the ``*-boiling`` presets, as in
        :class:`~lqgfourier.atmosphere.BoilingLayer`; None gives :data:`PRESET_BOILING`.
        Refused for the other presets.

    Returns
    -------
    tuple of BoilingLayer

    Raises
    ------
    ValueError
        For an unknown name, ``change_time_s`` missing for a wind-change preset or given
        for another one, or ``tau_s`` given for a preset that does not boil.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> (layer,) = lf.atmosphere.boiling_profile("single-14-wind-change", change_time_s=2.5)
    >>> layer.vx, layer.vy, layer.schedule.wind[0].turn_deg
    (2.0, 13.5, 150.0)
    """
    if name in PRESETS:
        stem, kind = name, "frozen"
    elif name in BOILING_PRESETS:
        suffix = "-boiling" if name.endswith("-boiling") else "-wind-change"
        stem, kind = name.removesuffix(suffix), suffix[1:]
    else:
        raise ValueError(
            f"unknown atmosphere profile {name!r}; choose one of "
            f"{', '.join(BOILING_PRESETS + PRESETS)}, or pass a list of "
            "lf.atmosphere.BoilingLayer"
        )
    if (kind == "wind-change") != (change_time_s is not None):
        raise ValueError(
            f"change_time_s is required for the wind-change presets and only for them; "
            f"got change_time_s={change_time_s!r} for {name!r}"
        )
    if tau_s is not None and kind != "boiling":
        raise ValueError(f"tau_s applies to the *-boiling presets only, not to {name!r}")
    layers = profile(stem, seed=seed)
    if kind == "boiling":
        tau = PRESET_BOILING if tau_s is None else tau_s
        return tuple(BoilingLayer.from_layer(layer, tau_s=tau) for layer in layers)
    if kind == "wind-change":
        time_s = check_positive(change_time_s, "change_time_s", allow_zero=True)
        turn = Schedule(wind=(WindChange(time_s, turn_deg=PRESET_TURN_DEG),))
        return with_schedule(layers, turn)
    return tuple(BoilingLayer.from_layer(layer) for layer in layers)


def with_schedule(
    layers: Sequence[Layer | BoilingLayer], schedule: Schedule | Sequence[Schedule | None]
) -> tuple[BoilingLayer, ...]:
    """The layers with a schedule attached: one for all, or one per layer.

    Parameters
    ----------
    layers : sequence of Layer or BoilingLayer
        The layers; frozen-flow :class:`~lqgfourier.atmosphere.Layer` records become
        non-boiling :class:`BoilingLayer`, boiling ones keep their ``tau_s``.
    schedule : Schedule or sequence of (Schedule or None)
        One schedule for every layer, or one per layer (None: stationary).

    Returns
    -------
    tuple of BoilingLayer

    Raises
    ------
    ValueError
        If the sequence of schedules does not have one entry per layer.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> layers = lf.atmosphere.boiling_profile("maunakea-boiling", seed=1)
    >>> turn = lf.atmosphere.Schedule(wind=[lf.atmosphere.WindChange(1.0, turn_deg=90.0)])
    >>> turned = lf.atmosphere.with_schedule(layers, turn)
    >>> len(turned), turned[0].schedule == turn, turned[0].tau_s == layers[0].tau_s
    (7, True, True)
    """
    layers = tuple(layers)
    schedules = (schedule,) * len(layers) if isinstance(schedule, Schedule) else tuple(schedule)
    if len(schedules) != len(layers):
        raise ValueError(
            f"schedule must be one Schedule or one per layer ({len(layers)}), got {len(schedules)}"
        )
    out = []
    for layer, sched in zip(layers, schedules, strict=True):
        tau = layer.tau_s if isinstance(layer, BoilingLayer) else float("inf")
        out.append(BoilingLayer.from_layer(layer, tau_s=tau, schedule=sched))
    return tuple(out)
