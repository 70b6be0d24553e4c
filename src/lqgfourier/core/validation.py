"""Argument checks shared by every module: one clear ``ValueError`` per bad input."""

from __future__ import annotations

import numbers

import numpy as np

__all__ = [
    "SeedLike",
    "as_generator",
    "check_finite_array",
    "check_int",
    "check_mask",
    "check_positive",
]


SeedLike = int | np.random.Generator | None


# Finite checks on a memory-mapped 90 000-frame screen set would otherwise load it
# whole; this many elements at a time keeps the check under ~80 MB of temporaries.
_FINITE_CHUNK = 10_000_000


def check_int(value: object, name: str, *, minimum: int | None = None) -> int:
    """Return ``value`` as an ``int``, or raise a ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def check_positive(value: object, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite positive ``float``, or raise a ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {value}")
    return value


def check_finite_array(array: np.ndarray, name: str) -> None:
    """Raise a ``ValueError`` if ``array`` holds NaN or infinity.

    Works chunk by chunk along the first axis so a memory-mapped array is never
    loaded whole.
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

    Accepts booleans or 0/1 values; ``hint`` ends the shape error (e.g. how to build one).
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
    """Turn ``seed`` (int, Generator or None) into a :class:`numpy.random.Generator`."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral)):
        raise ValueError(f"seed must be an int, a numpy Generator or None, got {seed!r}")
    return np.random.default_rng(seed)
