"""Fitted predictors pickle, in the middle of a ``step`` run, and carry on unchanged.

Process pools (``experiments.executors``) and the latency benchmark send fitted predictors
to other processes by pickle; the reference is the same predictor left in this process.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from test_causality import N_FRAMES, PREDICTOR_FACTORIES, _screens

import lqgfourier as lf

FACTORIES = {
    **{name: PREDICTOR_FACTORIES[name] for name in ("integrator", "pfc", "eof", "supervised")},
    # the step paths of the local filter on the grid and of the low-rank filter
    "eof-local-2": lambda lag: lf.EOF(lag=lag, n_history=3, local_radius=2),
    "eof-low-rank": lambda lag: lf.EOF(lag=lag, n_history=2, rank=8),
}


@pytest.fixture(scope="module")
def screens() -> lf.Screens:
    return _screens(seed=31)


@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_a_pickled_predictor_steps_on_like_the_original(name: str, screens: lf.Screens) -> None:
    train, test = screens[: N_FRAMES - 60], screens[N_FRAMES - 60 :]
    original = FACTORIES[name](2).fit(train)
    frames = np.asarray(test.phase)
    for frame in frames[:30]:
        original.step(frame)
    copy = pickle.loads(pickle.dumps(original))
    for frame in frames[30:]:
        np.testing.assert_array_equal(copy.step(frame), original.step(frame))
    np.testing.assert_array_equal(copy.predict(test), original.predict(test))
