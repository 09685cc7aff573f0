"""The nodal controls' affine map z -> C (t_k, h_k, every stage's controls), built from the
weights in numpy, equals casadi's Jacobian of the same map written as an MX expression
(``mx_control_map``), for linear and constant controls, fixed and free final times, and
schemes with one to four stages; and C at a random z matches the controls evaluated directly."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from musclesim.ocp import FreeFinalTime, ParameterOptimization, Problem
from musclesim.ocp.layout import Dims, build_layout
from musclesim.ocp.stepmap import ControlMap, mx_control_map, nodal_affine_map


def _layout(kind: str, nodes: int, steps: int, scheme: str, free: bool):
    problem = Problem(dynamics=lambda t, x, u: np.array([x[1], u[0] - u[1]]), x0=(0.0, 0.0),
                      state_names=["p", "v"], control_names=["a", "b"],
                      final_time=FreeFinalTime(0.5, 2.0, 1.2) if free else 1.7,
                      running_cost=lambda t, x, u: u[0] ** 2,
                      control_bounds={"a": (-1.0, 2.0), "b": (0.0, 1.0)})
    method = ParameterOptimization(parameterization=kind, nodes=nodes, steps=steps,
                                   scheme=scheme, verbose=False)
    return build_layout(problem, method, Dims(p=0, k=0, r=0, q=0))


CASES = [("linear", 5, 40, "rk4", True), ("linear", 21, 4200, "rk4", True),
         ("constant", 4, 12, "rk4", False), ("linear", 3, 7, "euler", False),
         ("linear", 6, 25, "heun", True), ("constant", 7, 21, "rk4", True)]


@pytest.mark.parametrize("kind,nodes,steps,scheme,free", CASES)
def test_affine_map_equals_the_mx_jacobian(kind, nodes, steps, scheme, free):
    tr = _layout(kind, nodes, steps, scheme, free)
    M, b = nodal_affine_map(tr)
    z, C = mx_control_map(tr)
    vecCt = ca.vec(C.T)
    jac = ca.Function("j", [z], [ca.jacobian(vecCt, z)])(np.zeros(tr.nz)).sparse()
    b_ref = np.asarray(ca.Function("f", [z], [vecCt])(np.zeros(tr.nz))).ravel()
    assert M.shape == jac.shape
    assert abs(M - jac).max() < 1e-14
    np.testing.assert_allclose(b, b_ref, rtol=0, atol=1e-14)
    # and the map at a random point against the parameterisation's own control values
    rng = np.random.default_rng(nodes)
    zz = rng.uniform(0.1, 0.9, tr.nz)
    cm = ControlMap(tr)
    Cz = cm.values(zz)  # (N + 1, nc)
    N = tr.steps_per_arc
    T = zz[-1] if free else 1.7
    np.testing.assert_allclose(Cz[:, 0], T * np.arange(N + 1) / N, atol=1e-14)
    np.testing.assert_allclose(Cz[:N, 1], T / N, atol=1e-14)
    fractions = tuple(tr.scheme.stage_fractions)
    stages = tr.params.stage_weights(N, fractions) @ zz[:tr.params.n_params].reshape(2, nodes).T
    m, S = 2, len(fractions)
    for s in range(S):
        np.testing.assert_allclose(Cz[:N, 2 + s * m: 2 + (s + 1) * m], stages[s::S], atol=1e-13)


@pytest.mark.parametrize("kind,nodes,steps,scheme,free", CASES[:3])
def test_symbolic_map_equals_the_values(kind, nodes, steps, scheme, free):
    tr = _layout(kind, nodes, steps, scheme, free)
    cm = ControlMap(tr)
    z = ca.MX.sym("z", tr.nz)
    f = ca.Function("f", [z], [cm.symbolic(z)])
    zz = np.random.default_rng(3).uniform(0.1, 0.9, tr.nz)
    np.testing.assert_allclose(np.asarray(f(zz)), cm.values(zz), rtol=0, atol=1e-14)
