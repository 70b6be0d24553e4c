"""The Fourier grid a predictor models, and how a screen's modes map onto it.

A predictor fitted on :class:`~lqgfourier.Screens` of ``n x n`` pixels over ``D`` metres
speaks of the screen's modes ``(k, l)``, integers in ``[-n/2, n/2)`` (cycles across the
screen's side; see the conventions page, docs/conventions.rst). Its model may live on
another grid: PFC with edge handling embeds the pupil in a periodic grid ``s`` times
larger, where the screen's mode ``(k, l)`` is the model's mode ``(s k, s l)``, the same
spatial frequency and the same temporal frequency ``-(k vx + l vy) / D``.
:class:`ModeGrid` records both grids and converts between them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..core.validation import check_int
from .fourier import mode_index

__all__ = ["GridName", "ModeGrid"]

GridName = Literal["screen", "model"]
"""Which grid a mode ``(k, l)`` names: the screen's own (default) or the model's."""


@dataclass(frozen=True)
class ModeGrid:
    """A predictor's model grid and the screen grid it was fitted on.

    Attributes
    ----------
    n : int
        Side of the screen in pixels.
    diameter_m : float
        Side of the screen in metres.
    size : int
        Side of the model's periodic grid (``n`` when the model uses the screen's grid).
    grid_diameter_m : float
        Side of the model's grid in metres.

    Examples
    --------
    >>> from lqgfourier.transforms import ModeGrid
    >>> grid = ModeGrid(n=48, diameter_m=8.0, size=96, grid_diameter_m=16.0)
    >>> grid.to_model((3, -5)), grid.to_screen((6, -10)), grid.to_screen((1, 0))
    ((6, -10), (3, -5), None)
    """

    n: int
    diameter_m: float
    size: int
    grid_diameter_m: float

    @classmethod
    def identity(cls, n: int, diameter_m: float) -> ModeGrid:
        """The grid of a model that works on the screen's own modes.

        Parameters
        ----------
        n : int
            Side of the screen in pixels.
        diameter_m : float
            Side of the screen in metres.

        Returns
        -------
        ModeGrid
        """
        return cls(n=n, diameter_m=diameter_m, size=n, grid_diameter_m=diameter_m)

    @property
    def stride(self) -> int | None:
        """``size / n`` when it is an integer (every screen mode is a model mode), else None."""
        return self.size // self.n if self.size % self.n == 0 else None

    def _check(self, mode: object, side: int, grid: str) -> tuple[int, int]:
        if not (isinstance(mode, tuple) and len(mode) == 2):
            raise ValueError(f"mode must be a Fourier mode (k, l) for Screens, got {mode!r}")
        lo, hi = -(side // 2), (side + 1) // 2
        out = []
        for name, value in zip(("k", "l"), mode, strict=True):
            value = check_int(value, name)
            if not lo <= value < hi:
                raise ValueError(
                    f"mode index {name}={value} must lie in [{lo}, {hi}) on the {grid} grid "
                    f"({side} x {side}); pass grid='model' for the model's modes, "
                    "grid='screen' (default) for the screen's"
                )
            out.append(value)
        return out[0], out[1]

    def check(self, mode: object, *, grid: GridName = "screen") -> tuple[int, int]:
        """Validate ``mode`` as a mode of ``grid``; return it as a tuple of ints.

        Parameters
        ----------
        mode : (int, int)
            The mode ``(k, l)``.
        grid : {"screen", "model"}, optional
            The grid that ``mode`` names.

        Returns
        -------
        (int, int)

        Raises
        ------
        ValueError
            For a mode outside the grid or a ``grid`` other than "screen" or "model".
        """
        if grid == "screen":
            return self._check(mode, self.n, "screen")
        if grid == "model":
            return self._check(mode, self.size, "model")
        raise ValueError(f"grid must be 'screen' or 'model', got {grid!r}")

    def to_model(self, mode: object, *, grid: GridName = "screen") -> tuple[int, int]:
        """The model grid's mode for ``mode`` given on ``grid``.

        Parameters
        ----------
        mode : (int, int)
            The mode ``(k, l)``.
        grid : {"screen", "model"}, optional
            The grid that ``mode`` names.

        Returns
        -------
        (int, int)

        Raises
        ------
        ValueError
            For a mode outside its grid, or a screen mode when ``size / n`` is not an
            integer (the screen's modes are then not modes of the model).
        """
        k, l = self.check(mode, grid=grid)
        if grid == "model":
            return k, l
        stride = self.stride
        if stride is None:
            raise ValueError(
                f"the model grid ({self.size} x {self.size}) is not a multiple of the screen "
                f"grid ({self.n} x {self.n}), so the screen's modes are not modes of the "
                "model; name the model's modes with grid='model'"
            )
        return stride * k, stride * l

    def to_screen(self, mode: tuple[int, int]) -> tuple[int, int] | None:
        """The screen's mode for a model mode, or None if the model mode is not one.

        Parameters
        ----------
        mode : (int, int)
            A mode of the model grid.

        Returns
        -------
        (int, int) or None
        """
        k, l = self.check(mode, grid="model")
        stride = self.stride
        if stride is None or k % stride or l % stride:
            return None
        return k // stride, l // stride

    def modes(self, *, grid: GridName = "screen") -> list[tuple[int, int]]:
        """Every mode of ``grid`` in numpy's FFT layout order.

        Row ``l % N``, column ``k % N``, row-major: the order of the maps of
        :mod:`lqgfourier.analysis`.

        Parameters
        ----------
        grid : {"screen", "model"}, optional
            Which grid.

        Returns
        -------
        list of (int, int)
        """
        self.check((0, 0), grid=grid)
        index = mode_index(self.n if grid == "screen" else self.size).tolist()
        return [(k, l) for l in index for k in index]
