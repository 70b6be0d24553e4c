"""The data model: :class:`Screens` (phase screens) and :class:`Modes` (modal telemetry)."""

from __future__ import annotations

import dataclasses
import mmap
import numbers
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from .validation import check_finite_array, check_int, check_mask, check_positive

__all__ = ["DataSet", "Modes", "Screens", "circular_mask", "require_frames"]


def circular_mask(n: int, diameter_m: float, *, grid_diameter_m: float) -> np.ndarray:
    """Boolean mask of the pixels whose centres lie inside a centred circle.

    Parameters
    ----------
    n : int
        Side of the square grid in pixels.
    diameter_m : float
        Diameter of the circle in metres.
    grid_diameter_m : float
        Side of the grid in metres; pixel ``i`` has its centre at
        ``(i + 0.5 - n / 2) * grid_diameter_m / n``.

    Returns
    -------
    mask : ndarray of bool, shape (n, n)
        ``mask[y, x]`` is True inside the circle.

    Raises
    ------
    ValueError
        If ``n < 1`` or a diameter is not positive.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> int(lf.circular_mask(48, 8.0, grid_diameter_m=8.0).sum())
    1804
    """
    n = check_int(n, "n", minimum=1)
    diameter_m = check_positive(diameter_m, "diameter_m")
    grid_diameter_m = check_positive(grid_diameter_m, "grid_diameter_m")
    centres = (np.arange(n) + 0.5 - n / 2) * (grid_diameter_m / n)
    return np.hypot(centres[None, :], centres[:, None]) <= diameter_m / 2


def require_frames(data: Screens | Modes, n_needed: int, *, what: str) -> None:
    """Raise a ``ValueError`` unless ``data`` has at least ``n_needed`` frames.

    Parameters
    ----------
    data : Screens or Modes
        The data set to check.
    n_needed : int
        Minimum number of frames.
    what : str
        What needs them, quoted in the message (e.g. ``"PFC with nperseg=1024"``).

    Raises
    ------
    ValueError
        If ``data.n_frames < n_needed``.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> data = lf.Modes(np.zeros((10, 1)), dt=1e-3)
    >>> lf.require_frames(data, 20, what="this fit")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: this fit needs at least 20 frames, got 10; ...
    """
    if data.n_frames < n_needed:
        raise ValueError(
            f"{what} needs at least {n_needed} frames, got {data.n_frames}; "
            "pass a longer data set or reduce the method's window/history"
        )


def _as_float_array(array: Any, name: str, *, allow_complex: bool) -> np.ndarray:
    """``array`` as a read-only numeric array that the caller cannot change afterwards."""
    # np.asarray keeps a numpy memmap as it is, so that 90 000-frame sets stay on disk.
    out = np.asarray(array)
    if out.dtype == bool or not (
        np.issubdtype(out.dtype, np.number)
        and (allow_complex or not np.issubdtype(out.dtype, np.complexfloating))
    ):
        kind = "real or complex" if allow_complex else "real"
        raise ValueError(f"{name} must be a {kind} numeric array, got dtype {out.dtype}")
    copied = False
    if np.issubdtype(out.dtype, np.integer):
        out, copied = out.astype(np.float64), True
    elif not out.dtype.isnative:
        # Telemetry often arrives big-endian; numerical code expects native order.
        out, copied = out.astype(out.dtype.newbyteorder("=")), True
    return _frozen(out, copied=copied)


def _memory_chain(array: np.ndarray) -> list[object]:
    """``array`` and the objects whose memory it views, outermost first."""
    chain: list[object] = [array]
    while isinstance(chain[-1], np.ndarray) and chain[-1].base is not None:
        chain.append(chain[-1].base)
    return chain


def _frozen(array: np.ndarray, *, copied: bool) -> np.ndarray:
    """A read-only view of ``array``, copied first if the caller could still write to it.

    A validated data set must not change after its checks: an in-memory array the caller
    can write to (directly or through a base array) is copied. Memory-mapped files are
    kept on disk, not copied (their file is the caller's to keep unchanged), and so is an
    array that is already read-only all the way down: pass one to avoid the copy.
    """
    chain = _memory_chain(array)
    on_disk = any(isinstance(obj, np.memmap | mmap.mmap) for obj in chain)
    writable = any(
        obj.flags.writeable if isinstance(obj, np.ndarray) else not isinstance(obj, bytes)
        for obj in chain
    )
    if writable and not on_disk and not copied:
        array = array.copy()
    view = array.view()  # the caller's own array keeps its flags
    view.flags.writeable = False
    return view


def _frame_slice(n_frames: int, key: object) -> slice:
    if not isinstance(key, slice):
        raise ValueError(
            f"frames are selected with a slice such as data[1000:5000], got {key!r}; "
            "use data.array[t] for a single frame"
        )
    start, stop, step = key.indices(n_frames)
    if step != 1:
        raise ValueError(
            "frame slices must be contiguous (step 1): predictors rely on a constant dt"
        )
    return slice(start, stop)


def _sliced(data: Any, key: object) -> Any:
    """A frame slice of validated data, without validating (and scanning) it again."""
    frames = data.array[_frame_slice(data.array.shape[0], key)]
    if frames.shape[0] == 0:
        raise ValueError(f"the frame slice {key!r} selects no frames")
    out = object.__new__(type(data))
    for f in dataclasses.fields(data):
        object.__setattr__(out, f.name, getattr(data, f.name))
    object.__setattr__(out, "phase" if isinstance(data, Screens) else "values", frames)
    return out


def _split_index(n_frames: int, n_train: int | float) -> int:
    if isinstance(n_train, bool) or not isinstance(n_train, numbers.Real):
        raise ValueError(
            f"n_train must be a number of frames (int) or a fraction in (0, 1), got {n_train!r}"
        )
    if isinstance(n_train, numbers.Integral):
        index = check_int(n_train, "n_train", minimum=1)
    else:
        # A float is a fraction, even a whole one: split(1.0) would train on one frame.
        fraction = float(n_train)
        if not 0 < fraction < 1:
            hint = (
                f"; for {fraction:g} frames pass the int {int(fraction)}"
                if (np.isfinite(fraction) and fraction >= 1 and fraction.is_integer())
                else ""
            )
            raise ValueError(f"n_train as a fraction must lie in (0, 1), got {fraction}{hint}")
        index = round(fraction * n_frames)
    if not 0 < index < n_frames:
        raise ValueError(
            f"n_train must leave frames on both sides of the split, got {index} of "
            f"{n_frames} frames"
        )
    return index


@dataclass(frozen=True, eq=False)
class Screens:
    """Phase screens: optical path difference on a square grid, in nanometres.

    Parameters
    ----------
    phase : array_like, shape (n_frames, n, n)
        Optical path difference ``phase[t, y, x]`` in nm (``x`` along the last axis).
        Stored read-only: an array the caller could still write to is copied, so the
        validated frames cannot change; a ``numpy.memmap`` is kept on disk, not loaded
        (and a read-only array is not copied).
    dt : float
        Time between frames in seconds.
    diameter : float
        Side of the square grid in metres (the ``D`` of ``nu = -(k vx + l vy) / D``).
    pupil : array_like of bool, shape (n, n), optional
        Pixels where the wavefront is measured. Defaults to the whole grid.

    Raises
    ------
    ValueError
        For a ``phase`` that is not 3-D with square frames, holds NaN or infinity, or
        is not real; ``dt <= 0``; ``diameter <= 0``; a ``pupil`` of the wrong shape or
        with no pixel set.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> phase = np.zeros((100, 16, 16), dtype=np.float32)
    >>> s = lf.Screens(phase, dt=5e-4, diameter=8.0)
    >>> train, test = s.split(60)
    >>> train.n_frames, test.n_frames, s.n, s.pixel_scale_m
    (60, 40, 16, 0.5)
    """

    phase: np.ndarray
    dt: float
    diameter: float
    pupil: np.ndarray = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        phase = _as_float_array(self.phase, "phase", allow_complex=False)
        if phase.ndim != 3:
            raise ValueError(
                f"phase must be 3-D (n_frames, n, n), got shape {phase.shape}; "
                "a single frame needs phase[None]"
            )
        if phase.shape[1] != phase.shape[2] or phase.shape[1] < 2:
            raise ValueError(
                f"phase frames must be square with side >= 2, got {phase.shape[1:]}; "
                "pad or crop the screens to n x n"
            )
        if phase.shape[0] < 1:
            raise ValueError("phase has no frames; pass at least one frame")
        check_finite_array(phase, "phase")
        dt = check_positive(self.dt, "dt")
        diameter = check_positive(self.diameter, "diameter")
        n = phase.shape[1]
        if self.pupil is None:
            pupil = np.ones((n, n), dtype=bool)
        else:
            pupil = check_mask(
                self.pupil, "pupil", (n, n), hint="build it with lf.circular_mask(n, ...)"
            )
            pupil = pupil.copy()
        pupil.flags.writeable = False
        object.__setattr__(self, "phase", phase)
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "diameter", diameter)
        object.__setattr__(self, "pupil", pupil)

    @property
    def array(self) -> np.ndarray:
        """The frames, ``phase`` (shared name with :attr:`Modes.array`)."""
        return self.phase

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.phase.shape[0])

    @property
    def n(self) -> int:
        """Side of the grid in pixels."""
        return int(self.phase.shape[1])

    @property
    def frame_shape(self) -> tuple[int, ...]:
        """Shape of one frame, ``(n, n)``."""
        return (self.n, self.n)

    @property
    def pixel_scale_m(self) -> float:
        """Pixel pitch in metres, ``diameter / n``."""
        return self.diameter / self.n

    @property
    def duration_s(self) -> float:
        """Length of the data set in seconds, ``n_frames * dt``."""
        return self.n_frames * self.dt

    def inner_mask(self, diameter_m: float) -> np.ndarray:
        """Pupil pixels inside a centred circle of ``diameter_m`` metres.

        The reference study evaluates the residual over the inner 7 m of the 8 m pupil:
        ``screens.inner_mask(7.0)``.

        Parameters
        ----------
        diameter_m : float
            Diameter of the circle in metres.

        Returns
        -------
        mask : ndarray of bool, shape (n, n)

        Examples
        --------
        >>> import numpy as np
        >>> import lqgfourier as lf
        >>> s = lf.Screens(np.zeros((1, 4, 4)), dt=1e-3, diameter=4.0)
        >>> int(s.inner_mask(2.0).sum())  # the 4 centre pixels
        4
        """
        return self.pupil & circular_mask(self.n, diameter_m, grid_diameter_m=self.diameter)

    def with_array(self, phase: Any) -> Screens:
        """A copy with other frames on the same grid, ``dt`` and pupil.

        Parameters
        ----------
        phase : array_like, shape (n_frames, n, n)
            The new frames in nm.

        Returns
        -------
        Screens
        """
        return dataclasses.replace(self, phase=phase)

    def __getitem__(self, key: slice) -> Screens:
        return _sliced(self, key)

    def split(self, n_train: int | float) -> tuple[Self, Self]:
        """Split into consecutive training and test sets.

        Parameters
        ----------
        n_train : int or float
            Number of training frames (an int), or a fraction in (0, 1) of the frames
            (a float: ``1.0`` is refused, not read as one frame).

        Returns
        -------
        train, test : Screens
            Frames ``[:n_train]`` and ``[n_train:]``.

        Raises
        ------
        ValueError
            If the split leaves no frame on one side.
        """
        index = _split_index(self.n_frames, n_train)
        return self[:index], self[index:]  # type: ignore[return-value]

    def __repr__(self) -> str:
        return (
            f"Screens(n_frames={self.n_frames}, n={self.n}, dt={self.dt:g} s, "
            f"diameter={self.diameter:g} m, pupil={int(self.pupil.sum())} px, "
            f"dtype={self.phase.dtype})"
        )


@dataclass(frozen=True, eq=False)
class Modes:
    """Modal time series, such as tip/tilt telemetry or a few Fourier coefficients.

    Parameters
    ----------
    values : array_like, shape (n_frames, n_modes)
        Coefficient ``values[t, m]`` of mode ``m`` at frame ``t``, real or complex, in
        the data's own unit (nm for wavefronts, arcsec for Keck tip/tilt). Stored
        read-only, copied as ``Screens.phase`` is.
    dt : float
        Time between frames in seconds.
    names : sequence of str, optional
        One different name per mode (default ``"mode0"``, ``"mode1"``, ...); a bare
        string is refused (it is not a sequence of names).
    unit : str, optional
        Unit of ``values``, quoted in reports (default ``"nm"``).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> m = lf.Modes(np.zeros((1000, 2)), dt=1e-3, names=("tip", "tilt"), unit="arcsec")
    >>> m.n_frames, m.n_modes, m[:10].n_frames
    (1000, 2, 10)
    """

    values: np.ndarray
    dt: float
    names: tuple[str, ...] = field(default=None)  # type: ignore[arg-type]
    unit: str = "nm"

    def __post_init__(self) -> None:
        values = _as_float_array(self.values, "values", allow_complex=True)
        if values.ndim != 2:
            raise ValueError(
                f"values must be 2-D (n_frames, n_modes), got shape {values.shape}; "
                "a single series needs values[:, None]"
            )
        if values.shape[0] < 1 or values.shape[1] < 1:
            raise ValueError(f"values needs at least one frame and one mode, got {values.shape}")
        check_finite_array(values, "values")
        dt = check_positive(self.dt, "dt")
        names = _mode_names(self.names, values.shape[1])
        if not isinstance(self.unit, str):
            raise ValueError(f"unit must be a string such as 'nm' or 'arcsec', got {self.unit!r}")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "unit", str(self.unit))

    @property
    def array(self) -> np.ndarray:
        """The frames, ``values`` (shared name with :attr:`Screens.array`)."""
        return self.values

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.values.shape[0])

    @property
    def n_modes(self) -> int:
        """Number of modes (columns)."""
        return int(self.values.shape[1])

    @property
    def frame_shape(self) -> tuple[int, ...]:
        """Shape of one frame, ``(n_modes,)``."""
        return (self.n_modes,)

    @property
    def duration_s(self) -> float:
        """Length of the data set in seconds, ``n_frames * dt``."""
        return self.n_frames * self.dt

    def with_array(self, values: Any) -> Modes:
        """A copy with other frames, the same ``dt``, names and unit.

        Parameters
        ----------
        values : array_like, shape (n_frames, n_modes)
            The new frames.

        Returns
        -------
        Modes
        """
        return dataclasses.replace(self, values=values)

    def __getitem__(self, key: slice) -> Modes:
        return _sliced(self, key)

    def split(self, n_train: int | float) -> tuple[Self, Self]:
        """Split into consecutive training and test sets.

        Parameters
        ----------
        n_train : int or float
            Number of training frames (an int), or a fraction in (0, 1) of the frames
            (a float: ``1.0`` is refused, not read as one frame).

        Returns
        -------
        train, test : Modes
            Frames ``[:n_train]`` and ``[n_train:]``.

        Raises
        ------
        ValueError
            If the split leaves no frame on one side.
        """
        index = _split_index(self.n_frames, n_train)
        return self[:index], self[index:]  # type: ignore[return-value]

    def __repr__(self) -> str:
        return (
            f"Modes(n_frames={self.n_frames}, n_modes={self.n_modes}, dt={self.dt:g} s, "
            f"names={self.names}, unit={self.unit!r}, dtype={self.values.dtype})"
        )


def _mode_names(names: Any, n_modes: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"mode{i}" for i in range(n_modes))
    if isinstance(names, str | bytes):
        # tuple("ab") would be two modes named "a" and "b".
        raise ValueError(
            f"names must be a sequence of strings, one per mode, got the string {names!r}; "
            f"for one mode write names=({names!r},)"
        )
    try:
        out = tuple(names)
    except TypeError:
        raise ValueError(
            f"names must be a sequence of strings, one per mode, got {names!r}"
        ) from None
    bad = [name for name in out if not isinstance(name, str)]
    if bad:
        raise ValueError(f"names must be strings, got {bad[0]!r} ({type(bad[0]).__name__})")
    if len(out) != n_modes:
        raise ValueError(f"names must give one name per mode ({n_modes}), got {len(out)}")
    if len(set(out)) != len(out):
        twice = next(name for name in out if out.count(name) > 1)
        raise ValueError(f"names must be different, got {twice!r} twice")
    return tuple(str(name) for name in out)


DataSet = Screens | Modes


"""Either data container; predictors accept both."""
