"""Gradients of the countermovement-jump shooting map (169 variables) at the lift-off guess.

* batched finite differences (all perturbations in one mapped call, each restarted from the base
  trajectory where it first differs: :class:`musclesim.native.batched_fd.PrefixShooting`) give
  the same numbers as serial forward differences, one integration per call;
* the exact (AD) gradient agrees with central differences to 1e-5 relative, for the paper's
  problem with the diagonal-W Rosenbrock scheme and with the exact-Jacobian one.

400 steps keep the test short. At 400 steps (h ≈ 1.25 ms) the diagonal-W map z -> J is strongly
curved in t_f (it fails to integrate 1 ms away), so the central step is 1e-6 there (the default
6e-6 leaves a 2e-5 truncation error on dJ/dt_f); the exact-Jacobian scheme's map is smooth
enough for the default step.
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest
from musclesim.native.batched_fd import PrefixShooting, fd_gradient

import musclesim as ms
from musclesim.exact_rosenbrock import ExactRosenbrockW2
from musclesim.ocp import evaluate_gradient
from musclesim.tasks import cmj as C

STEPS = 400


@pytest.fixture(scope="module")
def jump():
    model = ms.load_model()
    task = C.build_problem(model)
    z = C.liftoff_guess(model, C.countermovement_profile(model))
    assert z.size == 169
    return model, task, z


def _method(model, gradient: str, **kw):
    extra = {"compile": False} if "compile" in inspect.signature(C.method).parameters else {}
    m = C.method(model, steps=STEPS, gradient=gradient, verbose=False, **extra)
    return dataclasses.replace(m, **kw) if kw else m


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """‖a − b‖ / ‖b‖ (absolute below 1e-12 · ‖b‖ when b vanishes, e.g. an inactive constraint)."""
    nb = float(np.linalg.norm(b))
    return float(np.linalg.norm(a - b)) / (nb if nb > 1e-12 else 1.0)


def test_batched_fd_equals_serial(jump) -> None:
    model, task, z = jump
    m = _method(model, "forward")
    serial = fd_gradient(task.problem, m, z, evaluator="serial")
    batched = fd_gradient(task.problem, m, z, evaluator="prefix")
    assert serial["ok"] and batched["ok"]
    assert serial["integrations"] == batched["integrations"] == 170
    np.testing.assert_allclose(batched["dJ"], serial["dJ"], rtol=1e-10, atol=0)
    np.testing.assert_allclose(batched["dc"], serial["dc"], rtol=1e-10,
                               atol=1e-10 * np.abs(serial["dc"]).max())
    sh = batched["shooting"]
    assert isinstance(sh, PrefixShooting) and sh.enabled
    # nodes j >= 2 start at tau_{j-1}: about 45 % of the 169 x 400 perturbed steps are skipped
    assert 0.40 < sh.steps_saved / (169 * STEPS) < 0.50


@pytest.mark.parametrize("scheme", ["diagonal", "exact"])
def test_exact_gradient_matches_central_differences(jump, scheme: str) -> None:
    model, task, z = jump
    kw = {"scheme": ExactRosenbrockW2(model)} if scheme == "exact" else {}
    exact = evaluate_gradient(task.problem, _method(model, "exact", **kw), z)
    central = fd_gradient(task.problem, _method(
        model, "central", fd_step=None if scheme == "exact" else 1e-6, **kw), z)
    assert exact["ok"] and central["ok"]
    assert _rel(central["dJ"], exact["dJ"]) < 1e-5
    for i in range(exact["dc"].shape[0]):
        assert _rel(central["dc"][i], exact["dc"][i]) < 1e-5, i
