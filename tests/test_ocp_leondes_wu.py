"""Leondes-Wu appendix problem against the exact values of the parameterised problem."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from musclesim.ocp import ParameterOptimization, solve
from musclesim.results.io import write_csv

_spec = importlib.util.spec_from_file_location(
    "leondes_wu", Path(__file__).resolve().parents[1] / "examples" / "leondes_wu.py")
lw = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lw)


@pytest.mark.parametrize(("nodes", "expected"), [(5, 16.99), (21, 5.9886)])
def test_nodal_optimum_matches_table(nodes: int, expected: float) -> None:
    sol = solve(lw.build_problem(), ParameterOptimization(nodes=nodes, tol=1e-10, verbose=False))
    assert sol.success, sol.message
    assert sol.J == pytest.approx(expected, rel=1e-3)
    assert np.all(np.abs(sol.z) <= 0.8 + 1e-12)
    assert sol.nit > 0 and sol.nfev >= sol.nit and sol.ngev > 0


def test_casadi_backend_agrees_with_numpy() -> None:
    m = ParameterOptimization(nodes=21, tol=1e-10, verbose=False)
    sol_np = solve(lw.build_problem(), m)
    sol_ca = solve(lw.build_problem(backend="casadi"),
                   ParameterOptimization(nodes=21, tol=1e-10, gradient="exact", verbose=False))
    assert sol_ca.success
    assert sol_ca.J == pytest.approx(sol_np.J, rel=1e-8)
    # same discrete map: same J at the same z, to rounding
    sol_ip = solve(lw.build_problem(backend="casadi"),
                   ParameterOptimization(nodes=21, tol=1e-10, nlp="ipopt", gradient="exact",
                                         verbose=False))
    assert sol_ip.success, sol_ip.message
    assert sol_ip.J == pytest.approx(5.9886, rel=1e-3)


def test_switching_times_beat_the_papers_bang_bang_value() -> None:
    sol = solve(lw.build_problem(), ParameterOptimization(
        parameterization="switching", switches=1, first_level="lower", steps=1000, tol=1e-12,
        verbose=False))
    assert sol.success, sol.message
    t_switch = float(sol.z[0]) * lw.T_FINAL
    assert t_switch == pytest.approx(1.2626, abs=2e-3)
    assert sol.J == pytest.approx(5.6497, abs=2e-4)
    assert sol.J < 5.86  # the paper's J* is not the optimum of the continuous problem
    # Pontryagin: the switching function (costate lambda_2) changes sign at the switch only
    lam2 = lw.costate_switching_function(sol)
    t = sol.trajectory.t
    after = (t > t_switch + 0.02) & (t < lw.T_FINAL - 0.05)  # lambda(t_f) = 0
    assert np.all(lam2[t < t_switch - 0.02] > 0) and np.all(lam2[after] < 0)


def test_trajectory_and_controls_by_name(tmp_path) -> None:
    sol = solve(lw.build_problem(), ParameterOptimization(nodes=5, verbose=False))
    traj = sol.trajectory
    assert traj.t[0] == 0 and traj.t[-1] == pytest.approx(5.0)
    assert traj["x1"][0] == pytest.approx(0.231) and traj["x2"][0] == pytest.approx(1.126)
    assert traj.states.shape == (traj.t.size, 2) and traj.controls.shape == (traj.t.size, 1)
    np.testing.assert_allclose(traj["u"], sol.controls(traj.t)[:, 0], atol=1e-12)
    np.testing.assert_allclose(sol.controls(0.0), sol.z[:1])
    assert traj["running_cost"][-1] == pytest.approx(sol.J, rel=1e-12)
    write_csv(traj, tmp_path / "t.csv")
    # one CSV convention for every trajectory (musclesim.results.io): time first, extras last
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == "time,x1,x2,u,running_cost"
