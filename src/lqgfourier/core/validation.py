"""Argument checks shared by every module: one clear ``ValueError`` per bad input."""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import TypeVar

import numpy as np

__all__ = [
    "SeedLike",
    "as_generator",
    "check_finite",
    "check_finite_array",
    "check_int",
    "check_mask",
    "check_positive",
    "options_from",
]


SeedLike = int | np.random.Generator | None


# Finite checks on a memory-mapped 90 000-frame screen set would otherwise load it
# whole; this many elements at a time keeps the check under ~80 MB of temporaries.
_FINITE_CHUNK = 10_000_000


def check_int(value: object, name: str, *, minimum: int | None = None) -> int:
    """Return ``value`` as an ``int``, or raise a ``ValueError`` naming ``name``.

    Parameters
    ----------
    value : object
        The value to check; booleans are refused.
    name : str
        Argument name quoted in the message.
    minimum : int, optional
        Smallest accepted value.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If ``value`` is not an integer or is below ``minimum``.

    Examples
    --------
    >>> from lqgfourier.core import check_int
    >>> check_int(3, "lag", minimum=1)
    3
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def check_positive(value: object, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite positive ``float``, or raise a ``ValueError``.

    Parameters
    ----------
    value : object
        The value to check; booleans are refused.
    name : str
        Argument name quoted in the message.
    allow_zero : bool, optional
        Accept 0 as well.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If ``value`` is not a finite real number ``> 0`` (``>= 0`` with ``allow_zero``).

    Examples
    --------
    >>> from lqgfourier.core import check_positive
    >>> check_positive(5e-4, "dt")
    0.0005
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {value}")
    return value


def check_finite(value: object, name: str) -> float:
    """Return ``value`` as a finite ``float`` (any sign), or raise a ``ValueError``.

    NumPy scalars (``np.float32(3)``) are accepted like Python numbers.

    Parameters
    ----------
    value : object
        The value to check; booleans and strings are refused.
    name : str
        Argument name quoted in the message.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If ``value`` is not a finite real number.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.core.validation import check_finite
    >>> check_finite(np.float32(-2.5), "vx")
    -2.5
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    out = float(value)
    if not np.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def check_finite_array(array: np.ndarray, name: str) -> None:
    """Raise a ``ValueError`` if ``array`` holds NaN or infinity.

    Works chunk by chunk along the first axis so a memory-mapped array is never
    loaded whole.

    Parameters
    ----------
    array : ndarray
        The array to check, frames along the first axis.
    name : str
        Argument name quoted in the message.

    Raises
    ------
    ValueError
        If an element is not finite; the message gives the first such frame.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.core import check_finite_array
    >>> check_finite_array(np.array([[0.0], [np.nan]]), "phase")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: phase contains NaN or infinite values (first at frame 1); ...
    """
    if array.size == 0:
        return
    per_row = max(1, array.size // max(1, array.shape[0]))
    step = max(1, _FINITE_CHUNK // per_row)
    for start in range(0, array.shape[0], step):
        block = np.asarray(array[start : start + step])
        if not np.all(np.isfinite(block)):
            bad = start + int(
                np.flatnonzero(~np.isfinite(block).reshape(len(block), -1).all(1))[0]
            )
            raise ValueError(
                f"{name} contains NaN or infinite values (first at frame {bad}); "
                "remove or interpolate those frames before building the data set"
            )


def check_mask(mask: object, name: str, shape: tuple[int, ...], *, hint: str = "") -> np.ndarray:
    """Return ``mask`` as a boolean array of ``shape`` with a pixel set, or raise.

    Parameters
    ----------
    mask : array_like of bool or 0/1
        The mask to check.
    name : str
        Argument name quoted in the message.
    shape : tuple of int
        Required shape.
    hint : str, optional
        Appended to the shape error (e.g. how to build a mask).

    Returns
    -------
    ndarray of bool, shape ``shape``

    Raises
    ------
    ValueError
        For the wrong shape, values other than 0 and 1, or no pixel set.

    Examples
    --------
    >>> from lqgfourier.core import check_mask
    >>> check_mask([[0, 1], [1, 1]], "pupil", (2, 2)).tolist()
    [[False, True], [True, True]]
    """
    out = np.asarray(mask)
    if out.shape != shape:
        raise ValueError(
            f"{name} must have the frame shape {shape}, got {out.shape}"
            + (f"; {hint}" if hint else "")
        )
    if out.dtype != bool:
        if not np.all((out == 0) | (out == 1)):
            raise ValueError(f"{name} must be boolean (or 0/1); got other values")
        out = out.astype(bool)
    if not out.any():
        raise ValueError(f"{name} is empty (no pixel set); pass a mask with pixels set")
    return out


def as_generator(seed: SeedLike) -> np.random.Generator:
    """Turn ``seed`` into a :class:`numpy.random.Generator`.

    Parameters
    ----------
    seed : int, numpy.random.Generator or None
        A Generator is returned as it is; an int or None seeds a new one.

    Returns
    -------
    numpy.random.Generator

    Raises
    ------
    ValueError
        If ``seed`` is of another type or a negative integer.

    Examples
    --------
    >>> from lqgfourier.core import as_generator
    >>> float(as_generator(0).random()) == float(as_generator(0).random())
    True
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral)):
        raise ValueError(f"seed must be an int, a numpy Generator or None, got {seed!r}")
    if seed is not None and int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}; seeds are non-negative integers")
    return np.random.default_rng(None if seed is None else int(seed))


_Options = TypeVar("_Options")


def options_from(
    value: object, options: type[_Options], *, name: str, see: str
) -> _Options | None:
    """The options record an on/off-or-options argument stands for (e.g. ``adapt``).

    Parameters
    ----------
    value : None, bool, mapping or an options record
        None or False: off; True: the default options; a mapping: options by name (as
        sweep files give them); an instance of ``options``: itself.
    options : class
        The options record (a dataclass whose fields all have defaults).
    name : str
        The argument's name, for messages.
    see : str
        Where the options are documented, for messages (e.g. ``"lf.pfc.Adaptation"``).

    Returns
    -------
    options instance or None

    Raises
    ------
    ValueError
        For any other value, or options the record refuses.

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Opts:
    ...     period: int = 10
    >>> options_from({"period": 5}, Opts, name="adapt", see="Opts").period
    5
    >>> options_from(False, Opts, name="adapt", see="Opts") is None
    True
    """
    if value is None or value is False:
        return None
    if value is True:
        return options()
    if isinstance(value, options):
        return value
    if isinstance(value, Mapping):
        try:
            return options(**dict(value))
        except TypeError as error:
            raise ValueError(f"{name}: {error}; see {see}") from None
    raise ValueError(f"{name} must be None, True, a mapping of options or {see}, got {value!r}")
