"""Failed integrations are failed evaluations the optimiser backs off from (Fig. 1 step 6)."""

from __future__ import annotations

import numpy as np
import pytest

from musclesim.errors import MusclesimError
from musclesim.ocp import FreeFinalTime, ParameterOptimization, Problem, solve

TARGET = 2.5
U_OPT = TARGET / 1.1  # minimiser of (x(1) - 2.5)^2 + 0.1 int u^2 with x' = u: constant u
J_OPT = (U_OPT - TARGET) ** 2 + 0.1 * U_OPT**2


def _fragile(t, x, u):
    """xdot = u, but the 'model' breaks down for |u| > 3: it raises, or overflows to inf."""
    if abs(u[0]) > 4.0:
        raise FloatingPointError("model invalid for |u| > 4")
    if abs(u[0]) > 3.0:
        return np.array([np.exp(800.0 * abs(u[0]))])  # inf
    return np.array([u[0]])


def fragile_problem(**kw) -> Problem:
    return Problem(dynamics=_fragile, x0=[0.0], state_names=["x"], control_names=["u"],
                   final_time=1.0, terminal_cost=lambda tf, xf: (xf[0] - TARGET) ** 2,
                   running_cost=lambda t, x, u: 0.1 * u[0] ** 2,
                   control_bounds={"u": (-10.0, 10.0)}, **kw)


@pytest.mark.parametrize("nlp", ["slsqp", "trust-constr"])
def test_blow_up_for_large_controls_is_backed_off(nlp: str) -> None:
    sol = solve(fragile_problem(), ParameterOptimization(nodes=3, steps=20, nlp=nlp, tol=1e-10,
                                                         verbose=False))
    assert sol.success, sol.message
    assert sol.J == pytest.approx(J_OPT, rel=1e-7)
    np.testing.assert_allclose(sol.z, U_OPT, rtol=1e-4)
    assert sol.info["rejected"] >= 1  # the first full step (to u = 10) was rejected


def test_initial_guess_that_does_not_integrate_is_reported() -> None:
    sol = solve(fragile_problem(), ParameterOptimization(nodes=3, steps=20, verbose=False),
                z0=[5.0, 5.0, 5.0])
    assert not sol.success
    assert "initial guess does not integrate" in sol.message and "FloatingPointError" in sol.message
    assert sol.trajectory is None


def test_safeguard_rejects_steps_through_intermediate_path_constraints() -> None:
    # intermediate constraint x <= 2.7 on the path; the optimum x(1) = 2.27 satisfies it
    prob = fragile_problem(path_state_inequality=lambda t, x: np.array([x[0] - 2.7]))
    margin = 0.05
    sol = solve(prob, ParameterOptimization(nodes=3, steps=20, tol=1e-10, safeguard_margin=margin,
                                            verbose=False))
    assert sol.success, sol.message
    assert sol.J == pytest.approx(J_OPT, rel=1e-6)
    for it in sol.history:  # no accepted iterate went beyond the margin
        u = np.asarray(it["z"])
        assert np.max(np.cumsum(np.interp(np.linspace(0, 1, 21)[:-1] + 0.025,
                                          [0, 0.5, 1], u)) / 20) <= 2.7 + margin + 1e-9
    assert sol.info["rejected"] >= 1


def test_nan_in_a_min_time_problem_with_free_final_time() -> None:
    def f(t, x, u):  # a 'muscle' whose model returns NaN beyond 1.5 s
        return np.array([x[1], u[0] if t < 1.5 else np.nan])

    prob = Problem(dynamics=f, x0=[0.0, 0.0], state_names=["p", "v"], control_names=["u"],
                   final_time=FreeFinalTime(lower=0.5, upper=5.0, guess=1.2),
                   terminal_cost=lambda tf, xf: tf,
                   terminal_equality=lambda tf, xf: np.array([xf[0] - 0.25, xf[1]]),
                   control_bounds={"u": (-1.0, 1.0)})
    sol = solve(prob, ParameterOptimization(parameterization="switching", steps=60, tol=1e-10,
                                            verbose=False))
    assert sol.success, sol.message
    assert sol.tf == pytest.approx(1.0, rel=1e-6)


def test_validation_errors_are_clear() -> None:
    with pytest.raises(MusclesimError, match="did you mean 'u'"):
        Problem(dynamics=_fragile, x0=[0.0], state_names=["x"], control_names=["u"],
                control_bounds={"uu": (0, 1)})
    with pytest.raises(MusclesimError, match="x0 has 2 entries"):
        Problem(dynamics=_fragile, x0=[0.0, 1.0], state_names=["x"], control_names=["u"])
    with pytest.raises(MusclesimError, match="lower <= guess <= upper"):
        FreeFinalTime(lower=2.0, upper=1.0, guess=1.5)
    with pytest.raises(MusclesimError, match="one of forward, central, exact"):
        ParameterOptimization(gradient="backward")
    with pytest.raises(MusclesimError, match="finite control_bounds"):
        solve(Problem(dynamics=_fragile, x0=[0.0], state_names=["x"], control_names=["u"],
                      terminal_cost=lambda tf, xf: xf[0] ** 2),
              ParameterOptimization(parameterization="switching", verbose=False))
    with pytest.raises(MusclesimError, match="needs backend='casadi'"):
        solve(fragile_problem(), ParameterOptimization(gradient="exact", verbose=False))
