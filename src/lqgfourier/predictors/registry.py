"""The predictor registry: ``--predictors`` and sweep names -> predictor classes.

The command line, the sweeps and the experiments look predictors up here and nowhere
else, so adding a predictor is one class and one entry in :data:`REGISTRY` (or one call
of :func:`register` from outside the package).
"""

from __future__ import annotations

from .base import BasePredictor
from .eof import EOF
from .integrator import Integrator
from .leaky import LeakyIntegrator
from .pfc import PFC

__all__ = ["REGISTRY", "predictor_class", "predictor_names", "register"]

REGISTRY: dict[str, type[BasePredictor]] = {
    "integrator": Integrator,
    "leaky": LeakyIntegrator,
    "pfc": PFC,
    "eof": EOF,
}
"""Name -> predictor class."""


def predictor_names() -> tuple[str, ...]:
    """The registered names, in registration order."""
    return tuple(REGISTRY)


def predictor_class(name: str) -> type[BasePredictor]:
    """The class registered under ``name``.

    Parameters
    ----------
    name : str
        A registered name, e.g. ``"pfc"``.

    Returns
    -------
    type

    Raises
    ------
    ValueError
        For a name that is not registered; the message lists the registered ones.

    Examples
    --------
    >>> from lqgfourier.predictors import registry
    >>> registry.predictor_class("pfc").__name__
    'PFC'
    """
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown predictor {name!r}; registered: {', '.join(REGISTRY)}"
        ) from None


def register(name: str, predictor_class: type[BasePredictor]) -> type[BasePredictor]:
    """Register a predictor class under ``name`` (replacing an earlier entry of that name).

    Parameters
    ----------
    name : str
        A Python identifier, the name used by ``--predictors`` and sweep files.
    predictor_class : type
        A :class:`~lqgfourier.predictors.BasePredictor` subclass.

    Returns
    -------
    type
        ``predictor_class``.

    Raises
    ------
    ValueError
        If ``name`` is not an identifier or ``predictor_class`` is not a predictor class.
    """
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"name must be a Python identifier, got {name!r}")
    if not (isinstance(predictor_class, type) and issubclass(predictor_class, BasePredictor)):
        raise ValueError(
            f"predictor_class must be a BasePredictor subclass, got {predictor_class!r}"
        )
    REGISTRY[name] = predictor_class
    return predictor_class
