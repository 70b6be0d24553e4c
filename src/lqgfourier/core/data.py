"""The data model: :class:`Screens` (phase screens) and :class:`Modes` (modal telemetry)."""

from __future__ import annotations

import dataclasses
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
    # np.asarray keeps a numpy memmap as it is, so that 90 000-frame sets stay on disk.
    out = np.asarray(array)
    if out.dtype == bool or not (
        np.issubdtype(out.dtype, np.number)
        and (allow_complex or not np.issubdtype(out.dtype, np.complexfloating))
    ):
        kind = "real or complex" if allow_complex else "real"
        raise ValueError(f"{name} must be a {kind} numeric array, got dtype {out.dtype}")
    if np.issubdtype(out.dtype, np.integer):
        out = out.astype(np.float64)
    elif not out.dtype.isnative:
        # Telemetry often arrives big-endian; numerical code expects native order.
        out = out.astype(out.dtype.newbyteorder("="))
    return out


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
    if isinstance(n_train, float) and not n_train.is_integer():
        if not 0 < n_train < 1:
            raise ValueError(f"n_train as a fraction must lie in (0, 1), got {n_train}")
        index = round(n_train * n_frames)
    else:
        index = check_int(int(n_train), "n_train", minimum=1)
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
        A ``numpy.memmap`` is kept on disk, not loaded.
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
            Number of training frames, or a fraction in (0, 1) of the frames.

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
        the data's own unit (nm for wavefronts, arcsec for Keck tip/tilt).
    dt : float
        Time between frames in seconds.
    names : sequence of str, optional
        One name per mode (default ``"mode0"``, ``"mode1"``, ...).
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
        if self.names is None:
            names = tuple(f"mode{i}" for i in range(values.shape[1]))
        else:
            names = tuple(str(name) for name in self.names)
            if len(names) != values.shape[1]:
                raise ValueError(
                    f"names must give one name per mode ({values.shape[1]}), got {len(names)}"
                )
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
            Number of training frames, or a fraction in (0, 1) of the frames.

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


DataSet = Screens | Modes


"""Either data container; predictors accept both."""
