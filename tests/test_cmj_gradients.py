"""Gradients of the paper's countermovement-jump shooting map (free t_f, Eq. 35 as a terminal
equality; 169 variables) at the lift-off guess.

* forward differences on SIMD lanes (:mod:`musclesim.native.lane_fd`: all perturbations
  integrated together, each block of lanes restarted from the base trajectory where its
  perturbations first differ) give the same numbers as serial forward differences with the
  same steps, one integration per perturbation in casadi's VM, to the rounding floor of forward
  differences;
* the exact (adjoint) gradient agrees with central differences to 1e-5 relative, for the paper's
  problem with the diagonal-W Rosenbrock scheme and with the exact-Jacobian one.

400 steps keep the test short. At 400 steps (h ≈ 1.25 ms) the diagonal-W map z -> J is strongly
curved in t_f (it fails to integrate 1 ms away), so the central step is 1e-6 there (the default
6e-6 leaves a 2e-5 truncation error on dJ/dt_f). The exact-Jacobian scheme's step uses ∂f/∂x,
which jumps where f has a kink, so its map z -> J has small jumps: at this guess J jumps by
~2e-6 within z_i + (4e-6 .. 1.6e-5) for i = 0, 1 (the first muscle's first nodes, on the bound
u = 0: one-sided differences over h and 2h) and within t_f - (1e-6 .. 1e-5), which the default
step 6e-6 straddles; 1e-6 does not. (The step map's first step equals
``exact_rosenbrock_step`` bitwise; the removed CasadiShooting's differed from it by 2.6e-4 in
the states, cause not investigated, and its map happened to be smooth there at 6e-6.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from musclesim.integrate.exact_rosenbrock import ExactRosenbrockW2
from musclesim.native.compiled import compilation_enabled
from musclesim.ocp import Adjoint, CentralDifferences, ForwardDifferences, evaluate_gradient
from musclesim.tasks import cmj as C

STEPS = 400


@pytest.fixture(scope="module")
def jump(model):
    task = C.build_paper_problem(model)
    z = C.liftoff_guess(model, C.countermovement_profile(model))
    assert z.size == 169
    return model, task, z


def _method(model, gradient, engine: str = "loop", **kw):
    m = C.method(model, steps=STEPS, gradient=gradient, verbose=False, engine=engine)
    return dataclasses.replace(m, **kw) if kw else m


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """‖a − b‖ / ‖b‖ (absolute below 1e-12 · ‖b‖ when b vanishes, e.g. an inactive constraint)."""
    nb = float(np.linalg.norm(b))
    return float(np.linalg.norm(a - b)) / (nb if nb > 1e-12 else 1.0)


@pytest.mark.skipif(not compilation_enabled(), reason="needs a C compiler")
def test_lane_fd_equals_serial(jump) -> None:
    """Forward differences on SIMD lanes (prefix sharing) against serial forward differences
    with the same steps, one VM integration per perturbation: equal to the rounding floor of
    forward differences, ~1e-13 of J over a sqrt(eps) step (measured: 8.7e-6 on dJ, 2.5e-4 of
    22.6 on the F_v(t_f) row; serial differences on the compiled engine are as far from the VM's,
    8.3e-6 and 2.4e-4). Not bitwise as the removed batched_fd was: a lane's controls are
    C(z) + h dC/dz_i, not C(z + h e_i), and the kernel is compiled with -ffast-math. A wrong
    restart state or control window would be O(1) wrong on its columns."""
    from musclesim.native.lane_fd import LaneFD
    from musclesim.ocp.transcription import transcribe

    model, task, z = jump
    serial = evaluate_gradient(task.problem, _method(model, ForwardDifferences()), z)
    assert serial["ok"] and serial["integrations"] == 170  # the base and 169 perturbations
    compiled = evaluate_gradient(task.problem, _method(model, ForwardDifferences(),
                                                       engine="compiled"), z)
    meth = _method(model, ForwardDifferences(lanes=8), engine="compiled")
    lanes = evaluate_gradient(task.problem, meth, z)
    assert lanes["ok"] and lanes["integrations"] == 171  # + the base again, as lane 0
    for other in (lanes, compiled):
        np.testing.assert_allclose(other["dJ"], serial["dJ"], rtol=0, atol=5e-5)
        for i in range(serial["dc"].shape[0]):
            np.testing.assert_allclose(other["dc"][i], serial["dc"][i], rtol=0,
                                       atol=5e-5 * np.abs(serial["dc"][i]).max(), err_msg=i)
    # nodes j >= 2 start at tau_{j-1}: blocks of lanes sorted by their first differing row skip
    # that prefix (t_f changes every row: its lane runs in full); measured 43 % saved
    cache = transcribe(task.problem, meth).shooting._cache  # the kernels of (problem, method)
    (lane_fd,) = [v for v in cache.values() if isinstance(v, LaneFD)]
    full = 8 * int(np.ceil(170 / 8)) * (STEPS + 1)
    saved = 1.0 - lane_fd.lane_steps / full
    assert 0.35 < saved < 0.50, saved


@pytest.mark.parametrize("scheme", ["diagonal", "exact"])
def test_exact_gradient_matches_central_differences(jump, scheme: str) -> None:
    model, task, z = jump
    kw = {"scheme": ExactRosenbrockW2(model)} if scheme == "exact" else {}
    exact = evaluate_gradient(task.problem, _method(model, Adjoint(), **kw), z)
    central = evaluate_gradient(task.problem, _method(model, CentralDifferences(step=1e-6),
                                                      **kw), z)
    assert exact["ok"] and central["ok"]
    assert central["integrations"] == 1 + 2 * z.size
    assert _rel(central["dJ"], exact["dJ"]) < 1e-5
    for i in range(exact["dc"].shape[0]):
        assert _rel(central["dc"][i], exact["dc"][i]) < 1e-5, i
