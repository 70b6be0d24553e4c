"""The von Karman phase structure function in closed form."""

from __future__ import annotations

import numpy as np

from ..core.validation import check_positive

__all__ = ["von_karman_structure_function"]


def von_karman_structure_function(
    r_m: float, *, r0: float = 0.15, L0: float = 25.0, wavelength_nm: float = 500.0
) -> float:
    """Phase structure function of von Karman turbulence, in nm^2 of optical path.

    With the von Karman phase PSD ``Phi(f) = c (f^2 + 1/L0^2)^(-11/6)``,
    ``c = 0.023 r0^(-5/3)`` (rad^2 m^2 at ``wavelength_nm``), the structure function
    ``D(r) = 2 int_0^inf Phi(f) (1 - J0(2 pi f r)) 2 pi f df`` is, in closed form,

    ``D(r) = 2 [c (6 pi / 5) L0^(5/3) - 2 pi c (pi r L0)^(5/6) K_(5/6)(2 pi r / L0)
    / Gamma(11/6)]``

    (the first term is the phase variance, the second the Hankel transform
    ``int_0^inf x J0(b x) (x^2 + a^2)^(-11/6) dx = (b / 2a)^(5/6) K_(5/6)(a b) /
    Gamma(11/6)``). It tends to Kolmogorov's ``6.88 (r / r0)^(5/3)`` for ``r << L0``; the
    difference of two terms of size ``(L0 / r0)^(5/3)`` limits it to ``L0 / r`` below about
    1e6 in double precision.

    Parameters
    ----------
    r_m : float
        Separation in metres.
    r0 : float, optional
        Fried parameter in metres at ``wavelength_nm``.
    L0 : float, optional
        Outer scale in metres.
    wavelength_nm : float, optional
        Wavelength of ``r0``, nm.

    Returns
    -------
    float
        ``D(r_m)`` in nm^2.

    Raises
    ------
    ValueError
        If ``r_m < 0`` or ``r0``, ``L0`` is not positive.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> round(lf.atmosphere.von_karman_structure_function(8 / 48) ** 0.5, 1)  # one pixel
    194.0
    """
    from scipy.special import gamma, kv

    r_m = check_positive(r_m, "r_m", allow_zero=True)
    r0 = check_positive(r0, "r0")
    L0 = check_positive(L0, "L0")
    if r_m == 0.0:
        return 0.0
    c = 0.023 * r0 ** (-5 / 3)
    # int Phi 2 pi f df (the phase variance) and the J0 term, both closed forms.
    variance = c * np.pi * (6 / 5) * L0 ** (5 / 3)
    correlation = (
        c
        * 2
        * np.pi
        * (np.pi * r_m * L0) ** (5 / 6)
        * kv(5 / 6, 2 * np.pi * r_m / L0)
        / gamma(11 / 6)
    )
    rad2 = 2 * (variance - correlation)
    return float(rad2 * (wavelength_nm / (2 * np.pi)) ** 2)
