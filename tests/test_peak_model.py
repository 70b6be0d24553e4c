"""The batched Levenberg-Marquardt solver of the PSD peak fits."""

from __future__ import annotations

import numpy as np

from lqgfourier.pfc import peak_model


def _linear_problem() -> tuple[object, np.ndarray, np.ndarray]:
    # A linear model: its least-squares solution is known in closed form (the truth).
    rng = np.random.default_rng(3)
    jacobian = rng.normal(size=(2, 12, 3))
    truth = rng.normal(size=(2, 3))
    target = np.einsum("rpk,rk->rp", jacobian, truth)

    def evaluate(p: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.einsum("rpk,rk->rp", jacobian[rows], p), jacobian[rows]

    return evaluate, target, truth


def test_batched_lm_solves_a_linear_problem():
    evaluate, target, truth = _linear_problem()
    params, ok, _ = peak_model._batch_lm(
        evaluate, np.zeros((2, 3)), target, np.ones_like(target), np.zeros((2, 3), bool)
    )
    np.testing.assert_allclose(params, truth, atol=1e-8)
    assert ok.all()


def test_a_singular_row_does_not_end_the_batch(monkeypatch):
    # numpy's batched solve raises for the whole batch when one matrix is singular (as a
    # 128 x 128 PFC fit met); the solver then takes least-norm steps for every row.
    def singular(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        raise np.linalg.LinAlgError("Singular matrix")

    evaluate, target, truth = _linear_problem()
    monkeypatch.setattr(peak_model.np.linalg, "solve", singular)
    params, ok, _ = peak_model._batch_lm(
        evaluate, np.zeros((2, 3)), target, np.ones_like(target), np.zeros((2, 3), bool)
    )
    np.testing.assert_allclose(params, truth, atol=1e-8)
    assert ok.all()
