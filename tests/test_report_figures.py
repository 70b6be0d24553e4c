"""Tests of lqgfourier.report_figures (Agg backend): artists, labels, the GIF movie."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

import lqgfourier as lf
from lqgfourier.evaluation import contrast_curves
from lqgfourier.plotting import (
    movie_frames,
    plot_contrast_curves,
    plot_residual_panels,
    plot_rms_time,
    write_residual_movie,
)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def replayed():
    """A quasi-integrator and a leaky integrator replayed on 16x16 random-walk screens."""
    rng = np.random.default_rng(0)
    n = 16
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    phase = np.cumsum(rng.normal(size=(60, n, n)), axis=0)
    screens = lf.Screens(phase, dt=5e-4, diameter=8.0, pupil=pupil)
    train, test = screens.split(20)
    predictors = {
        "integrator": lf.Integrator(lag=2).fit(train),
        "leaky": lf.LeakyIntegrator(lag=2, gain=0.5, leak=0.01).fit(train),
    }
    return test, lf.replay(predictors, test, keep_residuals=True)


def test_rms_time_from_a_replay_result(replayed):
    test, result = replayed
    ax = plot_rms_time(result, title="single-14")
    lines = ax.get_lines()
    assert [line.get_label().split(":")[0] for line in lines] == ["integrator", "leaky"]
    summary = result["integrator"]
    assert lines[0].get_label() == (f"integrator: {summary.mean_nm:.3g} ± {summary.std_nm:.2g} nm")
    x = lines[0].get_xdata()
    assert x[-1] == pytest.approx((test.n_frames - 1) * test.dt)
    assert ax.get_xlabel() == "time (s)" and ax.get_ylabel() == "residual RMS (nm)"
    assert ax.get_yscale() == "log" and ax.get_title() == "single-14"
    assert ax.get_legend() is not None


def test_rms_time_from_a_mapping_in_frames_and_a_chosen_subset():
    rms = {"a": np.array([np.nan, 2.0, 4.0]), "b": np.array([1.0, 1.0, 1.0])}
    _, ax = plt.subplots()
    out = plot_rms_time(rms, names=["a"], logy=False, ax=ax)
    assert out is ax
    (line,) = ax.get_lines()
    assert line.get_label() == "a: 3 ± 1 nm"  # NaN warm-up left out of the mean
    np.testing.assert_array_equal(line.get_xdata(), [0, 1, 2])
    assert ax.get_xlabel() == "frame" and ax.get_yscale() == "linear"
    with pytest.raises(ValueError, match="not among"):
        plot_rms_time(rms, names=["c"])
    with pytest.raises(ValueError, match="ReplayResult or a mapping"):
        plot_rms_time([1.0, 2.0])  # type: ignore[arg-type]


def test_contrast_curves_plot(replayed):
    test, result = replayed
    curves = contrast_curves(
        result.residuals,
        test.pupil,
        wavelength_nm=500.0,
        separation_range_lod=(1.0, 7.0),
        direct=True,
    )
    ax = plot_contrast_curves(curves, show_psf=True)
    labels = [line.get_label() for line in ax.get_lines()]
    strehl = 100 * curves["integrator"].strehl
    assert labels == [
        f"integrator (Strehl {strehl:.1f} %)",
        "integrator: PSF",
        f"leaky (Strehl {100 * curves['leaky'].strehl:.1f} %)",
        "leaky: PSF",
    ]
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), curves["integrator"].contrast)
    assert ax.get_lines()[1].get_linestyle() == ":"
    assert ax.get_yscale() == "log"
    assert ax.get_xlabel() == "separation (λ/D)" and ax.get_ylabel() == "raw contrast"
    assert "500 nm" in ax.get_title()
    # A sequence of curves is labelled by their names; without show_psf, one line each.
    ax2 = plot_contrast_curves(list(curves.values()))
    assert len(ax2.get_lines()) == 2
    with pytest.raises(ValueError, match="empty"):
        plot_contrast_curves({})


def test_residual_panels_still(replayed):
    test, result = replayed
    panels = {"turbulence": test.phase, **result.residuals}
    fig = plot_residual_panels(panels, 10, pupil=test.pupil, dt=test.dt)
    images = [ax.images[0] for ax in fig.axes if ax.images and ax.get_title()]
    assert [im.axes.get_title() for im in images] == ["turbulence", "integrator", "leaky"]
    assert len(fig.axes) == 6  # three panels and their three colour bars
    assert fig.get_suptitle() == "t = 5.0 ms (frame 10)"
    for im, values in zip(images, panels.values(), strict=True):
        shown = np.ma.getdata(im.get_array())
        assert np.all(np.isnan(shown[~test.pupil]))
        np.testing.assert_allclose(shown[test.pupil], values[10][test.pupil])
        low, high = im.get_clim()
        assert low == -high and high == pytest.approx(
            np.percentile(np.abs(values[10][test.pupil]), 99.5)
        )
    common = plot_residual_panels(panels, 10, pupil=test.pupil, scale="common")
    limits = {ax.images[0].get_clim() for ax in common.axes if ax.get_title()}
    assert len(limits) == 1
    with pytest.raises(ValueError, match="frame must be <"):
        plot_residual_panels(panels, 40)


def test_movie_frames_skip_warm_up_and_subsample():
    data = np.zeros((50, 8, 8))
    data[:3] = np.nan
    panels = {"a": np.zeros((50, 8, 8)), "b": data}
    np.testing.assert_array_equal(movie_frames(panels, max_frames=100), np.arange(3, 50))
    # ceil(47 / 10) = 5: frames 3, 8, ..., 48.
    np.testing.assert_array_equal(movie_frames(panels, max_frames=10), np.arange(3, 50, 5))
    np.testing.assert_array_equal(movie_frames(panels, max_frames=4, frame_step=2), [3, 5, 7, 9])


def test_residual_movie_is_a_gif_of_the_chosen_frames(tmp_path):
    n = 16
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0)
    sign = np.where(np.arange(12) % 2 == 0, 1.0, -1.0)[:, None, None]
    # Panel "b" is +1 on even frames and -1 on odd ones: red, then blue, in RdBu_r; the
    # other panels are 0 (white), so only panel b and the time label change.
    panels = {
        "a": np.zeros((12, n, n)),
        "b": sign * np.ones((12, n, n)),
        "c": np.zeros((12, n, n)),
        "d": np.zeros((12, n, n)),
    }
    panels["a"][:2] = np.nan
    path = write_residual_movie(panels, tmp_path / "movie.gif", pupil=pupil, dt=5e-4, dpi=50)
    assert path == tmp_path / "movie.gif"
    assert [p.name for p in tmp_path.iterdir()] == ["movie.gif"]  # no temporary left
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == 10  # frames 2 to 11: the first two are warm-up
        assert gif.size == (round(4 * 2.2 * 50), round(2.2 * 0.95 * 50))
        frames = []
        for i in range(2):
            gif.seek(i)
            frames.append(np.asarray(gif.convert("RGB"), dtype=int))
    changed = np.abs(frames[0] - frames[1]).max(axis=2) > 30
    assert changed.sum() > 300  # about the inside of the pupil of panel b
    red_minus_blue = [(f[..., 0] - f[..., 2])[changed].mean() for f in frames]
    assert red_minus_blue[0] > 50 and red_minus_blue[1] < -50


def test_residual_movie_frame_budget_and_bad_inputs(tmp_path):
    panels = {"x": np.random.default_rng(2).normal(size=(30, 8, 8))}
    path = write_residual_movie(panels, tmp_path / "m.gif", max_frames=4, dpi=30)
    with Image.open(path) as gif:
        assert gif.n_frames == 4
    with pytest.raises(ValueError, match=r"\.gif"):
        write_residual_movie(panels, tmp_path / "m.mp4")
    with pytest.raises(ValueError, match="does not exist"):
        write_residual_movie(panels, tmp_path / "missing" / "m.gif")
    with pytest.raises(ValueError, match="first panel"):
        write_residual_movie({"x": panels["x"], "y": panels["x"][:10]}, tmp_path / "n.gif")
    with pytest.raises(ValueError, match="non-empty mapping"):
        write_residual_movie({}, tmp_path / "n.gif")
    with pytest.raises(ValueError, match="scale"):
        write_residual_movie(panels, tmp_path / "n.gif", scale="global")  # type: ignore[arg-type]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.gif"]
