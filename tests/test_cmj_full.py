"""The full default jump solve (3 stages, 169 variables) and the bang-bang comparator.

Marked slow (``make test-slow``, ``make test-all``; ``.ci/run`` runs them after ``make test``):
about 65 s warm, the bang-bang comparator 50 of them. Oracles: an independent integrator (scipy
Radau, rtol 1e-9) on the optimal excitations (same jump within 5 mm, F_v ≥ 0 before lift-off),
the constraints themselves, the stage logic (the kept solution is the best feasible stage),
and the physical-validity audit of both.
"""

from __future__ import annotations

import numpy as np
import pytest

from musclesim.audit import audit
from musclesim.native.compiled import compilation_enabled
from musclesim.tasks.cmj import VIOLATION_TOL, solve_bang_bang_event, solve_cmj, verify_with_radau

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not compilation_enabled(),
                                 reason="the full solve takes minutes in the casadi VM")]


@pytest.fixture(scope="module")
def nodal():
    return solve_cmj(verbose=False)


def test_full_solve_converges_and_radau_confirms_it(nodal):
    sol = nodal.solution
    assert sol.success, sol.message
    assert sol.max_violation <= VIOLATION_TOL
    names = [st["stage"] for st in nodal.stages]
    assert names == ["event-1", "event-2", "event-3"]
    feasible = [st["J_m"] for st in nodal.stages if st["max_violation"] <= VIOLATION_TOL]
    assert -sol.J == pytest.approx(max(feasible), abs=1e-12)
    assert sol.tf < sol.info["horizon"]  # lift-off inside the horizon, not bounded by it
    check = verify_with_radau(nodal)
    assert check["radau_success"]
    assert abs(check["difference_at_tf_m"]) <= 0.005
    assert check["Fv_min_before_tf_radau_bw"] >= -1e-3
    # the reported jump is Eq. 33 at lift-off relative to standing; the trajectory interpolates
    # the state inside the crossing step, J the height signal: equal to O(h²) (~3e-6 m)
    assert check["jump_height_optimizer_m"] == pytest.approx(
        -sol.J - nodal.cmj.standing_com_height, abs=2e-5)
    assert 0.30 < check["jump_height_optimizer_m"] < 0.60
    # and the jump is one a person could do: inside every joint range, within friction, ...
    report = audit(nodal.model, nodal.trajectory, radau=check)
    assert report.passed, report.table()
    assert nodal.audit.passed and nodal.radau["within_5mm"]  # solve_cmj audits what it returns


def test_bang_bang_comparator_is_confirmed_by_radau(nodal):
    bb = solve_bang_bang_event(nodal.model, nodal, verbose=False)
    assert bb.parameterization == "switching"
    assert bb.solution.max_violation <= VIOLATION_TOL and np.isfinite(bb.solution.J)
    check = verify_with_radau(bb)
    assert abs(check["difference_at_tf_m"]) <= 0.005
    report = audit(bb.model, bb.trajectory, radau=check)
    assert report.passed, report.table()
    assert bb.audit.passed  # the comparator keeps the best result that passes its audit
