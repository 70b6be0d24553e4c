"""Predictors behind one protocol: the template base class, the registry and the
implementations (:class:`Integrator`, :class:`LeakyIntegrator`, :class:`PFC`,
:class:`EOF`). A new predictor subclasses :class:`BasePredictor`, implements ``_fit``,
``_predict``, ``_step`` and ``_transfer_function``, and takes one entry in
:data:`registry.REGISTRY`.
"""

from . import registry
from .base import BasePredictor, ModeLike, NotFittedError, Predictor
from .eof import EOF
from .integrator import Integrator
from .leaky import LeakyIntegrator, leaky_integrator_coefficients
from .pfc import PFC

__all__ = [
    "EOF",
    "PFC",
    "BasePredictor",
    "Integrator",
    "LeakyIntegrator",
    "ModeLike",
    "NotFittedError",
    "Predictor",
    "leaky_integrator_coefficients",
    "registry",
]
