"""
Fourier modes on a circular pupil
=================================

Predictive Fourier control works on the spatial Fourier modes of the wavefront. This
example decomposes simulated screens on the study's 8 m circular pupil (48 x 48 pixels)
with :func:`lqgfourier.transforms.decompose <lqgfourier.transforms.fourier.decompose>`,
shows the Hermitian half that carries all the information of a real screen, draws one
mode's shape on the pupil, checks the round trip through
:func:`lqgfourier.transforms.reconstruct <lqgfourier.transforms.fourier.reconstruct>`, and
finds a frozen-flow layer's peak in a mode's temporal spectrum at the wind frequency
``nu = -(k vx + l vy) / D``, with that sign.

The convention (:doc:`/conventions`: numpy's ``fft2`` sign, ``k`` along x, the last array
axis):
``c[k, l](t) = sum phi(x, y, t) exp(-2 pi i (k x + l y) / N)``, stored in numpy's FFT
layout ``coeffs[..., l % N, k % N]``.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf

screens = lf.atmosphere.simulate("single-14", n_frames=6000, seed=1, progress=False)
n, pupil = screens.n, screens.pupil
(layer,) = lf.atmosphere.profile("single-14")
print(f"{n}x{n} grid over {screens.diameter} m, {int(pupil.sum())} pupil pixels")
print(f"wind (vx, vy) = ({layer.vx}, {layer.vy}) m/s")

# %%
# The decomposition and the Hermitian half
# ----------------------------------------
# The coefficients of the masked screens (left: their mean power, centred on mode
# (0, 0)). A real screen gives ``c[-k, -l] = conj(c[k, l])``, so the modes of
# :func:`lqgfourier.transforms.hermitian_half <lqgfourier.transforms.fourier.hermitian_half>`
# (right) carry everything: PFC fits only those and gives each partner the conjugate model.

coeffs = lf.transforms.decompose(screens.phase[:2000], pupil)  # (2000, 48, 48) complex, nm
kk, ll = lf.transforms.mode_grid(n)  # k and l of every cell of the FFT layout
partner = coeffs[:, (-ll) % n, (-kk) % n]  # the coefficient of (-k, -l) in each cell
print(
    f"max |c[-k, -l] - conj(c[k, l])| / max |c| = "
    f"{np.abs(partner - coeffs.conj()).max() / np.abs(coeffs).max():.1e}"
)
half = lf.transforms.hermitian_half(n)
print(f"Hermitian half: {int(half.sum())} of {n * n} modes")

power = np.fft.fftshift(np.mean(np.abs(coeffs) ** 2, axis=0))
extent = (-n / 2 - 0.5, n / 2 - 0.5, -n / 2 - 0.5, n / 2 - 0.5)
fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
shown = axes[0].imshow(np.log10(power), origin="lower", extent=extent, cmap="magma")
fig.colorbar(shown, ax=axes[0], label="log10 mean |c|^2 (nm^2)")
axes[0].set_title("mean power of the masked-FFT modes")
axes[1].imshow(np.fft.fftshift(half), origin="lower", extent=extent, cmap="Greys")
axes[1].set_title("Hermitian half (black): one per conjugate pair")
for ax in axes:
    ax.set_xlabel("k (cycles per 8 m, along x)")
    ax.set_ylabel("l (cycles per 8 m, along y)")

# %%
# A mode's shape, and the round trip
# ----------------------------------
# Mode ``(k, l)`` is the plane wave ``exp(+2 pi i (k x + l y) / N)``: its real part is a
# ripple of ``k`` cycles across the grid along x and ``l`` along y. Reconstructing the
# masked screens from all their coefficients gives them back to rounding (the study
# quotes a 1e-12 round trip).

mode = (3, -2)
y, x = np.indices((n, n))
shape = np.exp(2j * np.pi * (mode[0] * x + mode[1] * y) / n)
one = np.zeros((n, n), complex)
one[lf.transforms.fft_position(*mode, n)] = n * n  # the inverse FFT divides by N^2
assert np.allclose(lf.transforms.reconstruct(one, pupil), shape.real * pupil)
back = lf.transforms.reconstruct(coeffs, pupil).real
masked = np.asarray(screens.phase[:2000], dtype=float) * pupil
error = np.abs(back - masked).max() / np.abs(masked).max()
print(f"round trip of 2000 masked screens: max relative error {error:.1e}")

fig, axes = plt.subplots(1, 2, figsize=(9, 4), constrained_layout=True)
inside = np.where(pupil, 1.0, np.nan)
for ax, part, title in [
    (axes[0], shape.real, "real part"),
    (axes[1], shape.imag, "imaginary part"),
]:
    ax.imshow(part * inside, origin="lower", cmap="RdBu_r", vmin=-1, vmax=1)
    ax.set_title(f"mode (k, l) = {mode}: {title}")
    ax.set_xlabel("x (pixels)")
axes[0].set_ylabel("y (pixels)")

# %%
# The wind frequency and its sign
# -------------------------------
# A layer moving at ``(vx, vy)`` turns coefficient ``c[k, l]`` by
# ``exp(-2 pi i (k vx + l vy) dt / D)`` per frame, a tone at
# ``nu = -(k vx + l vy) / D`` Hz (:func:`~lqgfourier.transforms.fourier.wind_frequency_hz`,
# :doc:`/conventions`). Left: that frequency for every mode under the 14 m/s wind. Right:
# the Welch PSD of the study's mode (-19, -15) and of its conjugate (19, 15), each with its
# own ``nu`` dotted in its colour: (-19, -15) peaks at +30 Hz, where ``-(k vx + l vy) / D``
# puts it, and its conjugate at -30 Hz. The strong 0 Hz peak is the masked FFT's leakage of
# the large low-order turbulence into every mode.

nu_map = lf.transforms.wind_frequency_hz(kk, ll, layer.vx, layer.vy, screens.diameter)
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
limit = np.abs(nu_map).max()
shown = axes[0].imshow(
    np.fft.fftshift(nu_map), origin="lower", extent=extent, cmap="RdBu_r", vmin=-limit, vmax=limit
)
fig.colorbar(shown, ax=axes[0], label="nu (Hz)")
axes[0].set_title("wind frequency -(k vx + l vy) / D")
axes[0].set_xlabel("k")
axes[0].set_ylabel("l")

pair = [(-19, -15), (19, 15)]
series = lf.transforms.fourier_modes(screens, pair)  # Modes: complex c[k, l](t), nm
psd = lf.pfc.mode_psd(series.values, dt=screens.dt, nperseg=1024)
for j, (k, l) in enumerate(pair):
    nu = float(lf.transforms.wind_frequency_hz(k, l, layer.vx, layer.vy, screens.diameter))
    line = axes[1].semilogy(psd.freqs_hz, psd.psd[j], lw=0.9, label=f"mode ({k}, {l})")[0]
    axes[1].axvline(nu, color=line.get_color(), ls=":", lw=1.2)
    peak = psd.freqs_hz[np.argmax(np.where(np.abs(psd.freqs_hz) > 5, psd.psd[j], 0))]
    print(f"mode ({k:3d}, {l:3d}): expected nu = {nu:+.2f} Hz, PSD peak at {peak:+.2f} Hz")
axes[1].set_xlim(-80, 80)
axes[1].set_xlabel("temporal frequency (Hz)")
axes[1].set_ylabel("PSD (nm^2 / Hz)")
axes[1].set_title("a layer's peak sits at nu, its conjugate's at -nu")
axes[1].legend()
plt.show()
