"""Gradients (Fig. 1 step 4): finite differences vs an independent sensitivity solution,
casadi AD vs central differences, and batched / executor evaluation vs serial."""

from __future__ import annotations

import importlib.util
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from musclesim.ocp import FreeFinalTime, ParameterOptimization, Problem, evaluate_gradient

# ---------------------------------------------------------------- linear-quadratic problem
A = np.array([[0.0, 1.0], [-1.0, -0.5]])
B = np.array([0.0, 1.0])
Q = np.diag([1.0, 0.5])
R = 0.1
P = np.diag([2.0, 0.0])
T, W = 2.0, 6
X0 = np.array([1.0, -0.5])


def lq_problem() -> Problem:
    return Problem(
        dynamics=lambda t, x, u: A @ x + B * u[0], x0=X0, state_names=["x1", "x2"],
        control_names=["u"], final_time=T,
        running_cost=lambda t, x, u: 0.5 * (x @ Q @ x + R * u[0] ** 2),
        terminal_cost=lambda tf, xf: 0.5 * xf @ P @ xf,
    )


def hat(j: int, t: float) -> float:
    nodes = np.linspace(0.0, T, W)
    e = np.zeros(W)
    e[j] = 1.0
    return float(np.interp(t, nodes, e))


def analytic_gradient(a: np.ndarray) -> np.ndarray:
    """dJ/da from the sensitivity equations s_j' = A s_j + B phi_j, integrated by DOP853."""
    nodes = np.linspace(0.0, T, W)

    def u(t):
        return float(np.interp(t, nodes, a))

    def rhs(t, y):
        x = y[:2]
        S = y[2:2 + 2 * W].reshape(W, 2)
        dS = S @ A.T + np.outer([hat(j, t) for j in range(W)], B)
        dg = S @ (Q @ x) + R * u(t) * np.array([hat(j, t) for j in range(W)])
        return np.concatenate([A @ x + B * u(t), dS.ravel(), dg])

    y = np.concatenate([X0, np.zeros(2 * W + W)])
    for t0, t1 in zip(nodes[:-1], nodes[1:], strict=True):  # kinks of u at the nodes
        y = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    xf, Sf, g = y[:2], y[2:2 + 2 * W].reshape(W, 2), y[2 + 2 * W:]
    return g + Sf @ (P @ xf)


A_TEST = np.array([0.3, -0.2, 0.5, 0.1, -0.4, 0.2])


@pytest.mark.parametrize(("kind", "rtol"), [("forward", 2e-6), ("central", 1e-8)])
def test_finite_differences_match_analytic_gradient(kind: str, rtol: float) -> None:
    g_exact = analytic_gradient(A_TEST)
    out = evaluate_gradient(lq_problem(), ParameterOptimization(
        nodes=W, steps=500, gradient=kind, scaling=False, verbose=False), A_TEST)
    np.testing.assert_allclose(out["dJ"], g_exact, rtol=rtol, atol=rtol * np.max(abs(g_exact)))
    assert out["integrations"] == 1 + (W if kind == "forward" else 2 * W)


def test_step_at_a_bound_stays_inside() -> None:
    prob = Problem(dynamics=lq_problem().dynamics, x0=X0, state_names=["x1", "x2"],
                   control_names=["u"], final_time=T, running_cost=lq_problem().running_cost,
                   terminal_cost=lq_problem().terminal_cost, control_bounds={"u": (-0.4, 0.5)})
    g_exact = analytic_gradient(A_TEST)
    for kind, rtol in (("forward", 2e-6), ("central", 1e-7)):
        out = evaluate_gradient(prob, ParameterOptimization(
            nodes=W, steps=500, gradient=kind, verbose=False), A_TEST)
        np.testing.assert_allclose(out["dJ"], g_exact, rtol=rtol,
                                   atol=rtol * np.max(abs(g_exact)))


# ---------------------------------------------------------------- casadi exact vs central
def _ca_problem(path_mode: str) -> tuple[Problem, ParameterOptimization]:
    import casadi as ca

    prob = Problem(
        dynamics=lambda t, x, u: ca.vertcat(x[1], -ca.sin(x[0]) - 0.2 * x[1] + u[0] * x[2],
                                            -x[2] + u[1]),
        x0=[0.2, 0.0, 1.0], state_names=["q", "w", "a"], control_names=["tau", "e"],
        final_time=FreeFinalTime(lower=0.5, upper=3.0, guess=1.5),
        running_cost=lambda t, x, u: x[0] ** 2 + 0.1 * u[0] ** 2 + 0.05 * u[1] ** 2,
        terminal_cost=lambda tf, xf: 0.3 * tf,
        terminal_equality=lambda tf, xf: xf[1],
        terminal_inequality=lambda tf, xf: 0.5 - xf[0] ** 2,
        path_state_inequality=lambda t, x: ca.vertcat(x[0] - 0.25, -x[2]),
        control_bounds={"tau": (-2.0, 2.0), "e": (0.0, 1.0)}, backend="casadi",
    )
    return prob, ParameterOptimization(nodes=5, steps=80, path_constraints=path_mode,
                                       verbose=False)


@pytest.mark.parametrize("path_mode", ["integral", "nodes"])
def test_casadi_exact_gradient_matches_central_differences(path_mode: str) -> None:
    prob, m = _ca_problem(path_mode)
    rng = np.random.default_rng(3)
    z = np.concatenate([rng.uniform(-1.5, 1.5, 5), rng.uniform(0.2, 0.8, 5), [1.3]])
    ex = evaluate_gradient(prob, replace(m, gradient="exact"), z)
    fd = evaluate_gradient(prob, replace(m, gradient="central"), z)
    assert ex["ok"] and fd["ok"]
    np.testing.assert_allclose(ex["dJ"], fd["dJ"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ex["dc"], fd["dc"], rtol=1e-5, atol=1e-6)
    assert np.any(ex["dc"] != 0) and np.isfinite(ex["dc"]).all()


def test_casadi_switching_gradient() -> None:
    prob, m = _ca_problem("nodes")
    base = replace(m, parameterization="switching", switches=2)
    z = np.array([0.1, 0.2, 0.5, 0.7, 1.2])
    ex = evaluate_gradient(prob, replace(base, gradient="exact"), z)
    fd = evaluate_gradient(prob, replace(base, gradient="central"), z)
    np.testing.assert_allclose(ex["dJ"], fd["dJ"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ex["dc"], fd["dc"], rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------- batched / executor
def _load_lw():
    spec = importlib.util.spec_from_file_location(
        "leondes_wu", Path(__file__).resolve().parents[1] / "examples" / "leondes_wu.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["leondes_wu"] = mod  # so that process-pool workers can unpickle its functions
    spec.loader.exec_module(mod)
    return mod


def test_batched_and_executor_equal_serial() -> None:
    lw = _load_lw()
    z = np.linspace(-0.7, 0.7, 21)
    for kind in ("forward", "central"):
        m = ParameterOptimization(nodes=21, gradient=kind, verbose=False)
        serial = evaluate_gradient(lw.build_problem(batched=False), m, z)
        batched = evaluate_gradient(lw.build_problem(batched=True), m, z)
        np.testing.assert_allclose(batched["dJ"], serial["dJ"], rtol=1e-9, atol=1e-12)
        with ProcessPoolExecutor(max_workers=2) as pool:
            mp = ParameterOptimization(nodes=21, gradient=kind, executor=pool, verbose=False)
            pooled = evaluate_gradient(lw.build_problem(batched=False), mp, z)
        np.testing.assert_array_equal(pooled["dJ"], serial["dJ"])  # same columns, same order
