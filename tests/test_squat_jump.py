"""The squat jump example (examples/squat_jump.py): a second task through the same front door.

* its initial state is static: the squat of ``SQUAT_DEG`` held by activations >= 0.05 with
  every acceleration zero (model.equilibrium.static_state), the whole-body COM below standing;
* its extra path row forbids sinking: a control history that lets the body drop (all
  excitations off, so the activations decay and the squat gives way) violates it, and so does
  nothing else in the problem (the jump's own rows are met at the first grid points);
* the Radau check of every jump starts from the problem's own initial state (it once started
  from standing whatever the task, and failed the squat jump by 191 m).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from musclesim.ocp import solution_at
from musclesim.tasks import cmj as C

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import squat_jump as SJ  # noqa: E402


@pytest.fixture(scope="module")
def sj(model):
    return SJ.build(model)


def test_the_squat_is_static_and_below_standing(model, sj) -> None:
    x0 = np.asarray(sj.x0)
    q = x0[: model.nq]
    for name, deg in SJ.SQUAT_DEG.items():
        assert np.degrees(q[model.joint_index[name]]) == pytest.approx(deg, abs=1e-12)
    assert np.max(np.abs(model.accelerations(x0))) < 1e-8
    a = x0[model.state_names.index(f"activation/{model.muscle_names[0]}"):][: model.nu]
    assert np.all(a >= 0.05 - 1e-9)
    assert float(model.center_of_mass(x0)[0][1]) < sj.standing_com_height - 0.1


def test_sinking_violates_the_extra_path_row(model, sj) -> None:
    meth = C.method(model, nodes=5, steps=1000, engine="loop", verbose=False)
    T = 0.6
    off = solution_at(sj.with_horizon(T).problem, meth, np.append(np.zeros(5 * model.nu), T))
    same_without = solution_at(C.build_problem(model, x0=sj.x0).with_horizon(T).problem, meth,
                               np.append(np.zeros(5 * model.nu), T))
    # with every excitation off the squat collapses; the jump's own rows do not see that
    # (or see less), the no-sinking row does
    P_sj = C.penalty(off) if np.isfinite(off.J) else np.inf
    P_cmj = C.penalty(same_without) if np.isfinite(same_without.J) else 0.0
    assert P_sj > P_cmj + 1e-3


def test_radau_check_starts_from_the_problems_state(model, sj) -> None:
    meth = C.method(model, nodes=5, steps=1000, engine="loop", verbose=False)
    T = 0.6
    z = SJ.guess(model, 5, T)
    sol = solution_at(sj.with_horizon(T).problem, meth, z)
    assert np.isfinite(sol.tf) and sol.tf < T
    result = C.CMJResult(model=model, cmj=sj, solution=sol, trajectory=sol.trajectory,
                         stages=[], starts=[])
    check = C.verify_with_radau(result)
    # 1000 steps over 0.6 s (0.6 ms): the fixed-step height agrees with Radau to a few mm
    assert abs(check["difference_at_tf_m"]) < 0.01
    assert check["liftoff_time_radau_s"] == pytest.approx(sol.tf, abs=5e-3)
