"""Predictors behind one protocol: the template base class, the registry and the
implementations (:class:`Integrator`, :class:`LeakyIntegrator`, :class:`PFC`,
:class:`EOF`, and :class:`Supervised`, a safety supervisor over any of them). A new
predictor subclasses :class:`BasePredictor`, implements ``_fit``, ``_predict``, ``_step``
and ``_transfer_function``, and takes one entry in :data:`registry.REGISTRY`.
"""

from . import registry
from .base import BasePredictor, ModeLike, NotFittedError, Predictor
from .eof import EOF
from .integrator import Integrator
from .leaky import LeakyIntegrator, leaky_integrator_coefficients
from .pfc import PFC
from .supervised import (
    FALLBACK,
    NO_ESTIMATE,
    PREDICTOR,
    Supervised,
    SupervisorDecisions,
    supervise,
)

# Supervised looks its predictors up in the registry, so the registry cannot import it:
# it registers here, where both are loaded.
registry.register("supervised", Supervised)

__all__ = [
    "EOF",
    "FALLBACK",
    "NO_ESTIMATE",
    "PFC",
    "PREDICTOR",
    "BasePredictor",
    "Integrator",
    "LeakyIntegrator",
    "ModeLike",
    "NotFittedError",
    "Predictor",
    "Supervised",
    "SupervisorDecisions",
    "leaky_integrator_coefficients",
    "registry",
    "supervise",
]
