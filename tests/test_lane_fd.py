"""Forward differences on SIMD lanes (musclesim.native.lane_fd, ``ForwardDifferences(lanes=8)``)
of the countermovement jump's step map.

Oracle: the exact reverse-sweep gradient (itself checked against central differences in
test_cmj_event_problem.py and against casadi in test_sweeps.py); and exact zeros where a
perturbation starts after lift-off.
"""

from __future__ import annotations

import numpy as np
import pytest

from musclesim.errors import MusclesimError
from musclesim.native.compiled import compilation_enabled
from musclesim.native.lane_fd import LaneFD
from musclesim.ocp import Adjoint, ForwardDifferences, evaluate, evaluate_gradient, solve
from musclesim.ocp.transcription import transcribe
from musclesim.tasks import cmj as C

pytestmark = pytest.mark.skipif(not compilation_enabled(), reason="needs a C compiler")


@pytest.fixture(scope="module")
def jump(jump_small):
    return jump_small


def test_lane_finite_differences_match_the_exact_gradient(jump):
    """Forward differences on SIMD lanes (prefix sharing, per-lane lift-off) against the exact
    reverse-sweep gradient: forward-difference error O(h) + O(eps/h) ~ 1e-6 relative."""
    model, z0, NODES, T = jump.model, jump.z0, jump.nodes, jump.T
    meth = jump.method("compiled", gradient=ForwardDifferences(lanes=8))
    ex = evaluate_gradient(jump.problem, jump.compiled, z0)
    fd = evaluate_gradient(jump.problem, meth, z0)
    assert ex["ok"] and fd["ok"]
    gJ, fJ = ex["dJ"], fd["dJ"]
    assert np.linalg.norm(fJ - gJ) / np.linalg.norm(gJ) < 1e-4
    # the path integral (joint ranges, friction): its value carries ~1e-12 of rounding noise (a
    # sum over the steps of squared violations), which the sqrt(eps) step turns into ~1e-4
    # relative (measured 7.6e-5 on the lanes, 1.2e-4 by serial forward differences)
    gP, fP = ex["dc"][2], fd["dc"][2]  # c = [|F_h(t_f)| rows (2), path integral]
    assert np.linalg.norm(fP - gP) / np.linalg.norm(gP) < 5e-4
    # the |F_h(t_f)| rows, read at the interpolated lift-off (measured 3.1e-5)
    for i in (0, 1):
        g, f = ex["dc"][i], fd["dc"][i]
        assert np.linalg.norm(f - g) / np.linalg.norm(g) < 2e-4
    # the lanes ran: the base point and one lane run of base + nz perturbations (a base event
    # missed on the lanes falls back to serial differences: nz more integrations)
    assert fd["integrations"] == z0.size + 2
    sh = transcribe(jump.problem, meth).shooting  # the step map and kernels built for meth (cached)
    lane_fds = [v for v in sh._cache.values() if isinstance(v, LaneFD) and v.lanes == 8]
    assert len(lane_fds) == 1
    lanes = lane_fds[0]
    # nodes whose support starts after lift-off change nothing before it: exactly zero
    t_lo = sh.event_time(z0)
    tau = np.linspace(0.0, 1.0, NODES)
    late = np.flatnonzero(tau[:-1] * T > t_lo + 1e-9) + 1  # node j acts from tau[j-1] on
    assert late.size
    for j in late:
        assert np.all(fJ[j:NODES * model.nu:NODES] == 0.0)
        assert np.all(fd["dc"][:, j:NODES * model.nu:NODES] == 0.0)
    # the fast-math kernel is linked without -ffast-math: no flush-to-zero for the process
    assert np.float64(1e-300) * np.float64(1e-10) > 0.0
    assert 0 < lanes.lane_steps < (NODES * model.nu + 2) * jump.steps  # prefix sharing


def test_solve_with_lane_fd_follows_the_exact_gradient_solve(jump):
    """SLSQP iterations with forward differences (the paper's Fig. 1 step 4) take the same path
    as with the exact gradient, to the FD error: the first step to 1e-6 in z (measured 7e-8);
    after 3 iterations J to 1e-5 (measured 3e-7). z itself is not compared after 3: from the
    second QP on, one excitation sits on a flat direction of J (z[4] at its bound 1.0 with the
    exact gradient, 0.99 with FD; J differs by 2e-7), so the bound's activity, not the
    gradient's accuracy, decides it (seen with scipy 1.17's SLSQP)."""
    z = jump.clipped_z0()
    # without the |F_h(t_f)| rows: violated by 0.3 BW at this start, they steer the first SLSQP
    # steps, and their forward differences (3e-5 relative, checked above) then move the path
    # by ~1e-4; the point here is that the same NLP on FD gradients follows the exact one
    problem = C.build_problem(jump.model, liftoff_fore_aft=False).with_horizon(jump.T).problem

    def run(gradient, k):
        return solve(problem, jump.method("compiled", gradient=gradient, max_iter=k), z0=z)

    one_ex, one_fd = run(Adjoint(), 1), run(ForwardDifferences(lanes=8), 1)
    np.testing.assert_allclose(one_fd.z, one_ex.z, rtol=0, atol=1e-6)
    r_ex, r_fd = run(Adjoint(), 3), run(ForwardDifferences(lanes=8), 3)
    J0 = evaluate(problem, jump.compiled, z[None, :])["J"][0]
    assert r_fd.nit == r_ex.nit == 3
    assert r_fd.J < one_fd.J < J0  # minimises -height: higher than the start, step by step
    assert r_fd.J == pytest.approx(r_ex.J, abs=1e-5)
    # the lanes are a kernel of the compiled engine
    with pytest.raises(MusclesimError, match="compiled"):
        jump.method("loop", gradient=ForwardDifferences(lanes=8))
