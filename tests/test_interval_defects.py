"""The interval-wise verification (exact model, Radau from each node to the next) against
oracles: a motion that *is* a solution of the exact model has defects at the integration
error of the motion, and a node moved by d shows a defect of d in that interval only."""

from __future__ import annotations

import numpy as np
import pytest

import musclesim as ms
from musclesim.audit import INTERVAL_ANGLE_TOL, audit
from musclesim.integrate.reference import interval_defects


@pytest.fixture(scope="module")
def motion(model):
    x0 = model.standing_state()
    traj = ms.simulate(model, x0, 0.05, t_final=0.3, dt=1e-4, stop_at_liftoff=False)
    every = 300  # nodes every 30 ms
    return traj.t[::every], traj.x[::every].copy()


def test_a_solution_of_the_exact_model_has_small_defects(model, motion):
    t, X = motion
    iv = interval_defects(model, t, X, lambda tt: np.full((np.size(tt), model.nu), 0.05))
    assert iv["intervals"] == t.size - 1
    assert iv["max_q"] < 1e-4  # the fixed-step motion's own error (0.1 ms Rosenbrock-W steps)
    assert iv["max_com_height_m"] < 1e-5
    assert iv["max_tendon_force_F0"] < 1e-4
    tr = iv["trajectory"]
    assert tr.t[0] == 0.0 and tr.t[-1] == pytest.approx(t[-1])


def test_a_moved_node_shows_its_displacement(model, motion):
    t, X = motion
    k = 5
    X = X.copy()
    X[k, model.joint_index["knee"]] += 0.01
    iv = interval_defects(model, t, X, lambda tt: np.full((np.size(tt), model.nu), 0.05))
    i = model.joint_index["knee"]
    D = iv["defects"]
    assert D[k - 1, i] == pytest.approx(-0.01, rel=1e-3)  # lands where the node was
    assert abs(D[k, i]) > 0.005  # and the next interval starts from the moved node
    others = np.delete(np.abs(D[:, :model.nq]), [k - 1, k], axis=0)
    assert others.max() < 1e-4
    assert iv["worst_q"]["state"] == "q/knee" and iv["worst_q"]["interval"] in (k - 1, k)
    # the audit fails it, and says it used the interval check instead of the whole motion's
    a = audit(model, ms.Trajectory(t, X, np.full((t.size, model.nu), 0.05), model.state_names,
                                   model.control_names), intervals=iv)
    chk = a["interval_defects/joint_angle"]
    assert chk.failed and chk.value > INTERVAL_ANGLE_TOL
    assert "in place of the whole-motion Radau check" in chk.note
