"""Free final time (minimum-time double integrator) and an active state path constraint."""

from __future__ import annotations

import numpy as np
import pytest

from musclesim.ocp import FreeFinalTime, ParameterOptimization, Problem, solve

D_TARGET, U_MAX = 1.0, 2.0
T_EXACT = 2.0 * np.sqrt(D_TARGET / U_MAX)  # bang-bang: accelerate, then brake


def _di(t, x, u):
    return np.array([x[1], u[0]])


def min_time_problem() -> Problem:
    return Problem(
        dynamics=_di, x0=[0.0, 0.0], state_names=["p", "v"], control_names=["u"],
        final_time=FreeFinalTime(lower=0.5, upper=5.0, guess=2.0),
        terminal_cost=lambda tf, xf: tf,
        terminal_equality=lambda tf, xf: np.array([xf[0] - D_TARGET, xf[1]]),
        control_bounds={"u": (-U_MAX, U_MAX)}, name="min-time double integrator",
    )


def test_min_time_switching_is_exact() -> None:
    sol = solve(min_time_problem(), ParameterOptimization(
        parameterization="switching", switches=1, first_level="upper", steps=100, tol=1e-12,
        verbose=False))
    assert sol.success, sol.message
    assert sol.tf == pytest.approx(T_EXACT, rel=1e-8)
    assert sol.z[0] == pytest.approx(0.5, abs=1e-7)  # switch half way
    assert np.max(np.abs(sol.constraints["terminal_equality"])) < 1e-8
    assert sol.trajectory["p"][-1] == pytest.approx(D_TARGET, abs=1e-8)


def test_min_time_nodal_is_close() -> None:
    sol = solve(min_time_problem(), ParameterOptimization(nodes=21, tol=1e-10, verbose=False))
    assert sol.success, sol.message
    assert T_EXACT - 1e-6 <= sol.tf <= T_EXACT * 1.03
    assert np.max(np.abs(sol.constraints["terminal_equality"])) < 1e-6


# Bryson & Ho (1975, sec. 3.11): x' = v, v' = u, x(0) = 0, v(0) = 1, x(1) = 0, v(1) = -1,
# J = 1/2 int u^2, x <= l. For l <= 1/6 the constraint is active on [3l, 1 - 3l] and
# J* = 4/(9 l); the optimal u is piecewise linear with kinks at 3l and 1 - 3l, so with
# l = 1/9 it lies exactly in the span of 7 linear nodes. Unconstrained: u = -2, max x = 1/4.
L_MAX = 1.0 / 9.0


def bryson_problem() -> Problem:
    return Problem(
        dynamics=_di, x0=[0.0, 1.0], state_names=["x", "v"], control_names=["u"],
        final_time=1.0, running_cost=lambda t, x, u: 0.5 * u[0] ** 2,
        terminal_equality=lambda tf, xf: np.array([xf[0], xf[1] + 1.0]),
        path_state_inequality=lambda t, x: np.array([x[0] - L_MAX]), name="bryson-ho",
    )


def test_active_path_constraint_nodes_mode() -> None:
    sol = solve(bryson_problem(), ParameterOptimization(
        nodes=7, steps=120, path_constraints="nodes", tol=1e-12, verbose=False))
    assert sol.success, sol.message
    assert sol.J == pytest.approx(4.0 / (9.0 * L_MAX), rel=1e-4)
    assert np.max(sol.trajectory["x"]) <= L_MAX + 1e-6
    assert np.max(sol.constraints["path"]) <= 1e-6
    # the constraint is active: the solution touches x = l on [3l, 1-3l]
    t, x = sol.trajectory.t, sol.trajectory["x"]
    on_arc = (t > 3 * L_MAX + 0.02) & (t < 1 - 3 * L_MAX - 0.02)
    np.testing.assert_allclose(x[on_arc], L_MAX, atol=1e-5)


def test_active_path_constraint_integral_mode() -> None:
    eps = 1e-7
    sol = solve(bryson_problem(), ParameterOptimization(
        nodes=7, steps=120, path_constraints="integral", path_epsilon=eps, tol=1e-12,
        verbose=False))
    assert sol.success, sol.message
    viol = np.maximum(sol.trajectory["x"] - L_MAX, 0.0)
    integral = np.trapezoid(viol**2, sol.trajectory.t)
    assert integral <= eps * 1.01  # Eq. 12 with the documented tolerance
    assert np.max(viol) < 2e-3
    assert sol.J == pytest.approx(4.0 / (9.0 * L_MAX), rel=2e-2)
    assert sol.J < 4.0 / (9.0 * L_MAX) + 1e-6  # the epsilon relaxation can only lower J
