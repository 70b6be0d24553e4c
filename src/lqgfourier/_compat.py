"""Deprecated module paths of lqgfourier 0.1, kept for one release.

``lqgfourier.spectra``, ``lqgfourier.wind``, ... were flat modules; their contents now
live in the packages listed in :data:`MOVED`. Each old path is an alias module whose
attributes resolve to the new locations and warn with a :class:`DeprecationWarning`
naming the new path.
"""

from __future__ import annotations

import importlib
import sys
import types
import warnings
from typing import Any

__all__ = ["MOVED", "install"]

MOVED: dict[str, tuple[str, ...]] = {
    "_validation": ("core.validation",),
    "battle": ("experiments.battle", "experiments.telemetry_battle"),
    "battle_report": ("reporting.battle_report",),
    "bounds": ("evaluation.bounds",),
    "closed_loop_replay": ("evaluation.closed_loop",),
    "contrast": ("evaluation.contrast",),
    "data": ("core.data",),
    "edge": ("transforms.edge",),
    "eof_training": ("experiments.learning_curve", "plotting.training"),
    "fourier": ("transforms.fourier",),
    "metrics": ("core.metrics",),
    "noise": ("evaluation.noise",),
    "regression": (
        "eof.products",
        "eof.normal_equations",
        "eof.geometry",
        "eof.ridge",
        "eof.cvxpy_form",
    ),
    "replay": ("evaluation.open_loop",),
    "report": ("reporting.report",),
    "report_figures": ("plotting.time_domain", "plotting.movie"),
    "spectra": ("pfc.psd", "pfc.peaks", "pfc.peak_model", "pfc.peak_fitting", "pfc.noise_floor"),
    "statespace": ("core.realform", "kalman.models", "kalman.gains"),
    "sweeps": (
        "experiments.sweep_config",
        "experiments.sweep",
        "experiments.curves",
        "plotting.sweeps",
    ),
    "wind": ("pfc.wind", "pfc.layer_terms", "pfc.identification"),
}
"""Old module name -> the modules that now hold its public names."""


class _MovedModule(types.ModuleType):
    """An old module path whose attributes come, with a warning, from the new modules."""

    def __init__(self, package: str, old: str, targets: tuple[str, ...]) -> None:
        super().__init__(f"{package}.{old}", f"Deprecated alias of {', '.join(targets)}.")
        self._package = package
        self._old = old
        self._targets = targets

    def _modules(self) -> list[types.ModuleType]:
        return [importlib.import_module(f"{self._package}.{t}") for t in self._targets]

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        for module in self._modules():
            if hasattr(module, name):
                warnings.warn(
                    f"{self._package}.{self._old} is deprecated and will be removed in the "
                    f"next release; import {name} from {module.__name__}",
                    DeprecationWarning,
                    stacklevel=2,
                )
                return getattr(module, name)
        raise AttributeError(
            f"module {self._package}.{self._old} (deprecated) has no attribute {name!r}"
        )

    def __dir__(self) -> list[str]:
        names: set[str] = set()
        for module in self._modules():
            names.update(getattr(module, "__all__", ()))
        return sorted(names)


def install(package: str) -> dict[str, types.ModuleType]:
    """Register every old path in :data:`sys.modules`; return the alias modules by name.

    Registering them up front (rather than through an import hook) keeps ``import
    lqgfourier.replay`` from replacing the function ``lqgfourier.replay`` with a module.
    """
    aliases: dict[str, types.ModuleType] = {}
    for old, targets in MOVED.items():
        module = _MovedModule(package, old, targets)
        sys.modules.setdefault(f"{package}.{old}", module)
        aliases[old] = module
    return aliases
