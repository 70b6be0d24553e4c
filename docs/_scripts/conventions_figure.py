"""Draw ``docs/figures/wind_sign.png``: the wind sign and the Fourier convention.

Run from the repository root (a few seconds, no hcipy, deterministic)::

    MPLBACKEND=Agg python docs/_scripts/conventions_figure.py

Left: a periodic random screen and the same screen ``s`` seconds later under a wind
``(vx, vy)``, built from the rule of docs/conventions.rst,
``phi(x, y, t + s) = phi(x - vx s, y - vy s, t)`` (an exact shift of the periodic
screen), with the brightest feature marked in both: it moves towards +x/+y. Right: the
two-sided Welch PSD of the coefficient ``c[k, l](t)`` of one mode, computed with
:func:`lqgfourier.transforms.decompose` (numpy's ``fft2`` sign) from a sub-pixel frozen
flow (exact Fourier shift), and of its conjugate partner ``(-k, -l)``: the peaks sit at
:func:`lqgfourier.transforms.wind_frequency_hz`,
``nu = -(k vx + l vy) / D``, and at ``-nu``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import scipy.signal

import lqgfourier as lf

OUT = Path(__file__).resolve().parents[1] / "figures" / "wind_sign.png"
N, D, DT = 32, 8.0, 2e-3  # pixels, metres, seconds
VX, VY = 4.0, 10.0  # m/s
MODE = (1, -4)
DELAY_S = 0.2  # between the two frames shown: (0.8, 2.0) m, i.e. (3.2, 8) pixels


def random_screen(rng: np.random.Generator) -> np.ndarray:
    """A smooth periodic screen: white noise filtered by a steep power law."""
    k = np.fft.fftfreq(N)
    k2 = k[None, :] ** 2 + k[:, None] ** 2
    spectrum = (k2 + (1.0 / N) ** 2) ** (-11 / 12)
    return np.fft.ifft2(np.fft.fft2(rng.normal(size=(N, N))) * spectrum).real


def shifted(screen: np.ndarray, sx_m: float, sy_m: float) -> np.ndarray:
    """``phi(x - sx, y - sy)``: the screen moved by (sx, sy) metres (exact, periodic)."""
    k = np.fft.fftfreq(N, d=D / N)  # cycles per metre
    phase = np.exp(-2j * np.pi * (k[None, :] * sx_m + k[:, None] * sy_m))
    return np.fft.ifft2(np.fft.fft2(screen) * phase).real


def main() -> None:
    rng = np.random.default_rng(7)
    screen = random_screen(rng)

    # Left: the screen DELAY_S seconds later.
    s = DELAY_S
    later = shifted(screen, VX * s, VY * s)
    # An integer shift checks the sign of ``shifted``: content moves towards +x/+y.
    pixel = D / N
    assert np.allclose(shifted(screen, 2 * pixel, 3 * pixel), np.roll(screen, (3, 2), (0, 1)))

    # Right: frozen flow frame by frame (sub-pixel shifts), then one mode's PSD.
    n_frames = 8192
    frames = np.stack([shifted(screen, VX * DT * t, VY * DT * t) for t in range(n_frames)])
    frames += 1e-3 * rng.normal(size=frames.shape)  # a noise floor for the log plot
    coeffs = lf.transforms.decompose(frames)  # coeffs[t, l % N, k % N], numpy's sign
    k, l = MODE
    series = {
        f"mode (k, l) = ({k}, {l})": coeffs[:, l % N, k % N],
        f"conjugate (-k, -l) = ({-k}, {-l})": coeffs[:, -l % N, -k % N],
    }
    nu = float(lf.transforms.wind_frequency_hz(k, l, VX, VY, D))

    fig, axes = plt.subplots(1, 3, figsize=(12.5, 3.9), constrained_layout=True)
    # The darkest feature (away from the edges the shift would wrap it over), and the
    # darkest pixel of the later frame within 4 pixels of where the wind should have
    # carried it (measured, not assumed).
    region = screen[:22, :27]
    y0, x0 = np.unravel_index(np.argmin(region), region.shape)
    ex, ey = x0 + VX * s / pixel, y0 + VY * s / pixel
    yy, xx = np.mgrid[:N, :N]
    near = np.where(np.hypot(xx - ex, yy - ey) <= 4, later, np.inf)
    y1, x1 = np.unravel_index(np.argmin(near), near.shape)
    limit = np.abs(screen).max()
    for ax, image, title, (x, y) in [
        (axes[0], screen, "phase at t", (x0, y0)),
        (axes[1], later, f"phase at t + {s * 1e3:.1f} ms", (x1, y1)),
    ]:
        ax.imshow(image, origin="lower", cmap="RdBu_r", vmin=-limit, vmax=limit)
        ax.plot(x, y, "+", color="orange", ms=14, mew=2.5)
        ax.set_title(title)
        ax.set_xlabel("x (pixels, last array axis)")
    axes[0].set_ylabel("y (pixels)")
    axes[1].plot(x0, y0, "+", color="0.4", ms=14, mew=2.5)
    axes[1].annotate(
        "",
        xy=(x1, y1),
        xytext=(x0, y0),
        arrowprops={"arrowstyle": "->", "color": "orange", "lw": 2},
    )
    axes[1].text(
        0.03,
        0.86,
        f"wind (vx, vy) = ({VX:g}, {VY:g}) m/s:\ncontent moves towards +x, +y",
        transform=axes[1].transAxes,
        fontsize=8.5,
        bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none"},
    )

    ax = axes[2]
    for label, values in series.items():
        freqs, psd = scipy.signal.welch(
            values,
            fs=1 / DT,
            window="hamming",
            nperseg=1024,
            detrend=False,
            return_onesided=False,
        )
        order = np.argsort(freqs)
        ax.semilogy(freqs[order], psd[order], lw=1, label=label)
    ax.axvline(nu, color="k", ls=":", lw=1)
    ax.axvline(-nu, color="0.5", ls=":", lw=1)
    ax.text(
        nu + 0.4,
        0.5,
        f"nu = -(k vx + l vy) / D\n   = {nu:.2f} Hz",
        transform=ax.get_xaxis_transform(),
        fontsize=8.5,
    )
    ax.set_xlim(-12, 12)
    ax.set_xlabel("temporal frequency (Hz)")
    ax.set_ylabel("PSD of c[k, l] (per Hz)")
    ax.set_title("one Fourier mode: where the layer's peak sits")
    ax.legend(fontsize=8, loc="lower center")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=100)
    print(f"wrote {OUT} (nu = {nu:.4f} Hz)")


if __name__ == "__main__":
    main()
