"""Fixed-step schemes through the FixedStepScheme protocol, on both backends, and executors."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from musclesim.integrate.schemes import FixedStepScheme
from musclesim.ocp import ParameterOptimization, Problem, evaluate_gradient, solve


@dataclass(frozen=True)
class Midpoint:
    """A user-written scheme: explicit midpoint rule (order 2)."""

    name: str = "midpoint"
    stage_fractions: tuple[float, ...] = (0.0, 0.5)

    def step(self, f, t, x, u_stages, h, xp):
        k1 = f(t, x, u_stages[0])
        return x + h * f(t + h / 2, x + (h / 2) * k1, u_stages[1])


def _decay(backend: str) -> Problem:
    if backend == "casadi":
        import casadi as ca

        dyn = lambda t, x, u: ca.vertcat(-x[0] + u[0] * ca.sin(3 * t))  # noqa: E731
    else:
        dyn = lambda t, x, u: np.array([-x[0] + u[0] * np.sin(3 * t)])  # noqa: E731
    return Problem(dynamics=dyn, x0=[1.0], state_names=["x"], control_names=["u"],
                   final_time=2.0, terminal_cost=lambda tf, xf: xf[0], backend=backend)


def _exact(a: float) -> float:
    # x' = -x + a sin 3t, x(0) = 1
    t = 2.0
    return np.exp(-t) + a * (np.sin(3 * t) - 3 * np.cos(3 * t) + 3 * np.exp(-t)) / 10.0


@pytest.mark.parametrize("backend", ["numpy", "casadi"])
@pytest.mark.parametrize(("scheme", "order"),
                         [("euler", 1), ("heun", 2), (Midpoint(), 2), ("rk4", 4)])
def test_scheme_order(backend: str, scheme, order: int) -> None:
    assert isinstance(Midpoint(), FixedStepScheme)
    a = 0.7
    errs = []
    for steps in (40, 80):
        m = ParameterOptimization(parameterization="constant", nodes=1, steps=steps,
                                  scheme=scheme, verbose=False)
        out = evaluate_gradient(_decay(backend), m, np.array([a]))
        errs.append(abs(out["J"] - _exact(a)))
    assert np.log2(errs[0] / errs[1]) == pytest.approx(order, abs=0.3)


def test_dask_client_executor_equals_serial() -> None:
    distributed = pytest.importorskip("distributed")
    spec = importlib.util.spec_from_file_location(
        "leondes_wu", Path(__file__).resolve().parents[1] / "examples" / "leondes_wu.py")
    lw = importlib.util.module_from_spec(spec)
    sys.modules["leondes_wu"] = lw
    spec.loader.exec_module(lw)
    z = np.linspace(-0.5, 0.5, 11)
    serial = evaluate_gradient(lw.build_problem(batched=False),
                               ParameterOptimization(nodes=11, verbose=False), z)
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2,
                            dashboard_address=None) as client:
        m = ParameterOptimization(nodes=11, executor=client.get_executor(), verbose=False)
        via_dask = evaluate_gradient(lw.build_problem(batched=False), m, z)
        sol = solve(lw.build_problem(batched=False), ParameterOptimization(
            nodes=5, executor=client.get_executor(), verbose=False))
    np.testing.assert_array_equal(via_dask["dJ"], serial["dJ"])
    assert sol.success and sol.J == pytest.approx(16.99, rel=1e-3)
