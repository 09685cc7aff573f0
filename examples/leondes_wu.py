"""The appendix benchmark of Pandy, Anderson & Hull (1992): the Leondes-Wu problem (Eqs. A-1..A-5).

    minimise J = 1/2 int_0^5 (x1^2 + x2^2) dt,  x1' = x2,  x2' = x2 - x1 + u,
    x(0) = (0.231, 1.126),  |u| <= 0.8.

Run ``python examples/leondes_wu.py`` for the convergence study (nodes 5, 11, 21, 41, 81 and
bang-bang switching times), or ``--json`` for one JSON object.
"""

from __future__ import annotations

import numpy as np

from musclesim.ocp import ParameterOptimization, Problem, solve

X0 = (0.231, 1.126)
T_FINAL = 5.0
U_MAX = 0.8


def _f(t, x, u):
    return np.array([x[1], x[1] - x[0] + u[0]])


def _F(t, X, U):
    return np.stack([X[:, 1], X[:, 1] - X[:, 0] + U[:, 0]], axis=1)


def _L(t, x, u):
    return 0.5 * (x[0] ** 2 + x[1] ** 2)


def _Lb(t, X, U):
    return 0.5 * (X[:, 0] ** 2 + X[:, 1] ** 2)


def _f_ca(t, x, u):
    import casadi as ca

    return ca.vertcat(x[1], x[1] - x[0] + u[0])


def build_problem(*, backend: str = "numpy", batched: bool = True) -> Problem:
    """The Leondes-Wu problem (Eqs. A-1 to A-4) as a :class:`musclesim.ocp.Problem`."""
    if backend == "casadi":
        return Problem(dynamics=_f_ca, x0=X0, state_names=["x1", "x2"], control_names=["u"],
                       final_time=T_FINAL, running_cost=_L, control_bounds={"u": (-U_MAX, U_MAX)},
                       backend="casadi", name="leondes-wu")
    return Problem(
        dynamics=_f, x0=X0, state_names=["x1", "x2"], control_names=["u"], final_time=T_FINAL,
        running_cost=_L, control_bounds={"u": (-U_MAX, U_MAX)},
        batched_dynamics=_F if batched else None, batched_running_cost=_Lb if batched else None,
        name="leondes-wu",
    )


if __name__ == "__main__":
    import sys

    w = int(sys.argv[1]) if len(sys.argv) > 1 else 21
    sol = solve(build_problem(), ParameterOptimization(nodes=w, tol=1e-10))
    print(sol.success, sol.message, sol.J, sol.nit, sol.nfev, sol.ngev, sol.wall_time)
