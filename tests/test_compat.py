"""The old flat module paths keep working for one release, with a DeprecationWarning."""

from __future__ import annotations

import importlib

import pytest

import lqgfourier as lf
from lqgfourier._compat import MOVED

# Old path -> a public name it had, and where that name lives now.
CASES = [
    ("spectra", "fit_peaks", lf.pfc.fit_peaks),
    ("wind", "identify_layers", lf.pfc.identify_layers),
    ("statespace", "real_form", lf.core.real_form),
    ("fourier", "wind_frequency_hz", lf.transforms.wind_frequency_hz),
    ("edge", "edge_transform", lf.transforms.edge_transform),
    ("regression", "solve_ridge", lf.eof.solve_ridge),
    ("replay", "ReplayResult", lf.ReplayResult),
    ("closed_loop_replay", "replay_closed_loop", lf.replay_closed_loop),
    ("sweeps", "plot_sweep", lf.plotting.plot_sweep),
    ("report_figures", "plot_rms_time", lf.plotting.plot_rms_time),
    ("data", "Screens", lf.Screens),
]


@pytest.mark.parametrize(("old", "name", "new"), CASES)
def test_old_paths_resolve_and_warn(old: str, name: str, new: object) -> None:
    if old != "replay":  # lf.replay is the function, as it always was
        with pytest.warns(DeprecationWarning, match=f"lqgfourier.{old} is deprecated.*{name}"):
            assert getattr(getattr(lf, old), name) is new
    with pytest.warns(DeprecationWarning):
        module = importlib.import_module(f"lqgfourier.{old}")
        assert getattr(module, name) is new
    with pytest.warns(DeprecationWarning):
        exec(f"from lqgfourier.{old} import {name} as imported", namespace := {})
    assert namespace["imported"] is new


def test_every_old_public_name_is_reachable() -> None:
    for old, targets in MOVED.items():
        module = importlib.import_module(f"lqgfourier.{old}")
        assert set(dir(module)) >= {
            n for t in targets for n in importlib.import_module(f"lqgfourier.{t}").__all__
        }
        with pytest.raises(AttributeError, match="deprecated"):
            module.no_such_name  # noqa: B018


def test_the_replay_function_survives_importing_the_old_replay_module() -> None:
    importlib.import_module("lqgfourier.replay")
    assert callable(lf.replay) and lf.replay.__module__ == "lqgfourier.evaluation.open_loop"
