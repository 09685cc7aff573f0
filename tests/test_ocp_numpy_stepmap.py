"""The numpy step map (musclesim.ocp.numpy_stepmap) and the one reader of both backends
(musclesim.ocp.shooting.ShootingReader), against oracles:

* closed forms read through the numpy path: x' = u with piecewise-linear u, where RK4 (Simpson's
  rule for rates of t alone) is exact, so J, the path integral's left rectangle sum (Eq. 13) and
  the sampled path rows are known to rounding; and a push-off with constant acceleration, whose
  event crossing, chord-read J and event time follow from the exact grid values;
* the casadi step map of the same problem, an independent integration: one step on random
  inputs, and J, c, trajectories, event times and gradients (exact on casadi, central
  differences on numpy) for every parameterisation, path mode and final-time kind.
"""

from __future__ import annotations

import pickle
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np
import pytest

from musclesim.errors import MusclesimError
from musclesim.ocp import (
    EventTime,
    FreeFinalTime,
    ParameterOptimization,
    Problem,
    evaluate,
    evaluate_gradient,
)
from musclesim.ocp.numpy_stepmap import NumpyStepMap
from musclesim.ocp.single_shooting import SingleShooting
from musclesim.ocp.stepmap import build_step_map


def method(**kw) -> ParameterOptimization:
    return ParameterOptimization(**{"verbose": False, "scheme": "rk4", **kw})


# ------------------------------------------------------------------ closed form: x' = u
W, N_CF, LIMIT = 4, 30, 0.3  # 4 linear nodes, 30 steps (10 per node interval), x <= 0.3


def _rate(t, x, u):
    return np.array([u[0]])


def _effort(t, x, u):
    return u[0] ** 2


def _miss(tf, xf):
    return (xf[0] - 1.0) ** 2 + 0.1 * tf


def _over(t, x):
    return np.array([x[0] - LIMIT])


def integrator_problem() -> Problem:
    return Problem(dynamics=_rate, x0=[0.0], state_names=["x"], control_names=["u"],
                   final_time=FreeFinalTime(0.5, 3.0, 1.0), running_cost=_effort,
                   terminal_cost=_miss, path_state_inequality=_over,
                   control_bounds={"u": (-3.0, 3.0)}, name="integrator")


def exact_x(a: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
    """x(t) = int_0^t u for the piecewise-linear u through (T j / (W - 1), a_j)."""
    tn = T * np.linspace(0.0, 1.0, W)
    j = np.clip(np.searchsorted(tn, t, side="right") - 1, 0, W - 2)
    at_nodes = np.concatenate([[0.0], np.cumsum(np.diff(tn) * (a[:-1] + a[1:]) / 2.0)])
    return at_nodes[j] + (t - tn[j]) * (a[j] + np.interp(t, tn, a)) / 2.0


Z_CF = np.array([0.9, -0.2, 1.4, 0.5, 1.3])


def test_closed_form_through_the_numpy_step_map():
    """J = int u^2 + (x(T) - 1)^2 + 0.1 T, the left rectangle sum of max(x - 0.3, 0)^2 at the
    grid points (Eq. 13), and x - 0.3 at the sampled points ("nodes"), all exact."""
    a, T = Z_CF[:W], Z_CF[-1]
    dt = T / (W - 1)
    J_exact = dt * np.sum(a[:-1] ** 2 + a[:-1] * a[1:] + a[1:] ** 2) / 3.0 + \
        (exact_x(a, T, np.array([T]))[0] - 1.0) ** 2 + 0.1 * T
    tk = T * np.arange(N_CF + 1) / N_CF
    xk = exact_x(a, T, tk)
    eps = 1e-6
    rect = np.sum(T / N_CF * np.maximum(xk[:-1] - LIMIT, 0.0) ** 2)
    assert rect > 1e-3  # the constraint is violated: the integral is not trivially zero
    r = evaluate(integrator_problem(), method(nodes=W, steps=N_CF, path_epsilon=eps),
                 Z_CF[None, :])
    assert r["ok"][0]
    assert r["J"][0] == pytest.approx(J_exact, rel=1e-13)
    assert r["c"][0, 0] + eps == pytest.approx(rect, rel=1e-12)
    m = method(nodes=W, steps=N_CF, path_constraints="nodes", path_points=10)
    r = evaluate(integrator_problem(), m, Z_CF[None, :])
    samples = np.arange(1, 11) * 3  # 10 of the 30 grid points
    np.testing.assert_allclose(r["c"][0], xk[samples] - LIMIT, rtol=0, atol=1e-14)
    assert r["J"][0] == pytest.approx(J_exact, rel=1e-13)
    traj = SingleShooting(integrator_problem(), m).trajectory(Z_CF)
    np.testing.assert_allclose(traj.t, tk, rtol=0, atol=1e-15)
    np.testing.assert_allclose(traj["x"], xk, rtol=0, atol=1e-14)


# ------------------------------------------------------------------ closed form: an event
MASS, F_MAX, G, LEG, Y0 = 2.0, 60.0, 9.81, 1.0, 0.6
ACC = F_MAX / MASS - G


def push_off(direction: str = "falling") -> Problem:
    sign = 1.0 if direction == "falling" else -1.0
    return Problem(
        dynamics=lambda t, x, u: np.array([x[1], u[0] * F_MAX / MASS - G]),
        x0=[Y0, 0.0], state_names=["y", "ydot"], control_names=["u"],
        final_time=EventTime(lambda t, x, u, xdot: sign * (LEG - x[0]), direction=direction,
                             horizon=0.5, name="full_extension"),
        terminal_cost=lambda tf, xf: -(xf[0] + xf[1] ** 2 / (2.0 * G)),
        running_cost=lambda t, x, u: 1.0,
        control_bounds={"u": (0.0, 1.0)}, name="push_off")


@pytest.mark.parametrize("direction", ["falling", "rising"])
def test_event_read_off_the_exact_grid_values(direction):
    """u = 1: y = y0 + a t^2 / 2 and ydot = a t on the grid (RK4 is exact); the crossing step,
    s, t_e, the chord-read J (terminal cost and running cost 1, whose state is t) and the
    trajectory's last point follow from those grid values."""
    N, T = 44, 0.5
    tk = T * np.arange(N + 1) / N
    yk, vk = Y0 + ACC * tk ** 2 / 2.0, ACC * tk
    g = LEG - yk
    k = int(np.flatnonzero((g[:-1] > 0) & (g[1:] <= 0))[0]) + 1
    s = g[k - 1] / (g[k - 1] - g[k])
    assert 0.2 < s < 0.8
    phi = -(yk + vk ** 2 / (2.0 * G))
    t_e = tk[k - 1] + s * (tk[k] - tk[k - 1])
    J_exact = phi[k - 1] + s * (phi[k] - phi[k - 1]) + t_e
    ss = SingleShooting(push_off(direction), method(nodes=5, steps=N))
    z = np.ones(5)
    J, _ = ss.evaluate(z)
    assert J == pytest.approx(J_exact, rel=1e-13)
    assert ss.shooting.event_time(z) == pytest.approx(t_e, rel=1e-14)
    traj = ss.trajectory(z)
    assert traj.t.size == k + 1 and traj.t[-1] == pytest.approx(t_e, rel=1e-14)
    np.testing.assert_allclose(traj.states[-1], [LEG, ACC * t_e], rtol=1e-13)
    np.testing.assert_allclose(traj.t[:k], tk[:k], rtol=0, atol=1e-15)


def test_no_crossing_and_failed_columns_are_reported_per_column():
    """A batch: a column without an event, one whose dynamics raise, and a good one, whose
    values equal its evaluation alone (the columns are independent)."""
    def dyn(t, x, u):
        if u[0] > 0.95:
            raise FloatingPointError("model invalid for u > 0.95")
        return np.array([x[1], u[0] * F_MAX / MASS - G])

    prob = Problem(dynamics=dyn, x0=[Y0, 0.0], state_names=["y", "ydot"], control_names=["u"],
                   final_time=push_off().final_time, terminal_cost=push_off().terminal_cost,
                   control_bounds={"u": (0.0, 1.0)}, name="push_off")
    m = method(nodes=5, steps=44)
    Z = np.array([np.full(5, 0.3), np.full(5, 0.99), np.full(5, 0.8)])
    r = evaluate(prob, m, Z)
    assert list(r["ok"]) == [False, False, True]
    assert "no falling zero crossing" in r["errors"][0] and "full_extension" in r["errors"][0]
    assert "[0, 0.5] s" in r["errors"][0]
    assert "FloatingPointError: model invalid" in r["errors"][1]
    assert r["errors"][2] is None
    alone = evaluate(prob, m, Z[2:])
    assert alone["J"][0] == r["J"][2]


# ------------------------------------------------------------------ numpy vs casadi
def twin(backend: str, final_time: str = "fixed", direction: str = "falling") -> Problem:
    """One problem with every term, as numpy or casadi functions; final_time "fixed", "free",
    "event" (0.6 - q + 0.01 w' through zero, horizon 1.5) or "event_free" (horizon in
    [1.2, 1.8])."""
    if backend == "casadi":
        V, sin = ca.vertcat, ca.sin
    else:
        V, sin = (lambda *a: np.array(a, dtype=float)), np.sin  # noqa: E731
    sign = 1.0 if direction == "falling" else -1.0
    ft = {"fixed": 1.5, "free": FreeFinalTime(0.5, 3.0, 1.5),
          "event": EventTime(lambda t, x, u, xd: sign * (0.6 - x[0] + 0.01 * xd[1]),
                             direction=direction, horizon=1.5, name="reach"),
          "event_free": EventTime(lambda t, x, u, xd: sign * (0.6 - x[0] + 0.01 * xd[1]),
                                  direction=direction, horizon=1.5, horizon_bounds=(1.2, 1.8),
                                  name="reach")}[final_time]
    return Problem(
        dynamics=lambda t, x, u: V(x[1], -sin(x[0]) + u[0] - 0.3 * u[1] * x[1]),
        x0=[0.1, 0.0], state_names=["q", "w"], control_names=["a", "b"], final_time=ft,
        running_cost=lambda t, x, u: 0.5 * u[0] ** 2 + 0.1 * x[0] ** 2 * t,
        terminal_cost=lambda tf, xf: (xf[0] - 0.8) ** 2 + 0.2 * tf,
        terminal_equality=lambda tf, xf: V(xf[1] - 0.1),
        terminal_inequality=lambda tf, xf: V(0.2 - xf[0]),
        path_state_inequality=lambda t, x: V(x[0] - 0.5, x[1] - 0.7),
        path_control_inequality=lambda t, x, u: V(u[0] + u[1] - 1.5),
        control_bounds={"a": (-1.0, 2.0), "b": (0.0, 1.0)}, backend=backend, name="twin")


NODAL = np.r_[np.linspace(1.8, 0.4, 5), np.linspace(1.0, 0.2, 5)]
PARAMS = {  # method settings and z (without the time parameter)
    "linear-integral": (dict(nodes=5, steps=60), NODAL),
    "constant-summed": (dict(parameterization="constant", nodes=5, steps=60,
                             path_constraints="summed"), NODAL),
    "linear-nodes": (dict(nodes=5, steps=60, path_constraints="nodes", path_points=12), NODAL),
    "switching": (dict(parameterization="switching", switches=2, steps=30),
                  np.array([0.55, 0.61, 0.72, 0.87])),
    "pulse": (dict(parameterization="pulse", steps=60), np.array([0.613, 0.917, 0.291, 0.804])),
}
TIMES = {"fixed": None, "free": 1.3, "event": None, "event_free": 1.55}
CASES = [(p, t) for p in PARAMS for t in TIMES if not (p == "linear-nodes" and "event" in t)]


def _z(params: str, times: str) -> np.ndarray:
    z = PARAMS[params][1]
    return z if TIMES[times] is None else np.append(z, TIMES[times])


@pytest.mark.parametrize("params,times", CASES, ids=[f"{p}-{t}" for p, t in CASES])
def test_numpy_and_casadi_backends_give_the_same_map(params, times):
    """Same J, c, trajectory and event time at the same z: two integrations (numpy arrays and
    the casadi virtual machine) of one step contract, read by one reader."""
    m = method(**PARAMS[params][0])
    z = _z(params, times)
    sn = SingleShooting(twin("numpy", times), m)
    sc = SingleShooting(twin("casadi", times), m)
    (Jn, cn), (Jc, cc) = sn.evaluate(z), sc.evaluate(z)
    assert Jn == pytest.approx(Jc, rel=1e-13)
    for name in cc:
        np.testing.assert_allclose(cn[name], cc[name], rtol=1e-12, atol=1e-15, err_msg=name)
    tn, tc = sn.trajectory(z), sc.trajectory(z)
    np.testing.assert_allclose(tn.t, tc.t, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(tn.states, tc.states, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tn.controls, tc.controls, rtol=1e-14, atol=1e-15)
    if "event" in times:
        te = sn.shooting.event_time(z)
        assert 0.3 < te < 1.2 and te == pytest.approx(sc.shooting.event_time(z), rel=1e-13)
        assert tn.t[-1] == te
    if "nodes" not in params:  # the (violated) path integrals, read where the map ends
        assert np.max(cn["path"]) + m.path_epsilon > 1e-3


@pytest.mark.parametrize("params,times", [("pulse", "fixed"), ("constant-summed", "event_free"),
                                          ("switching", "free")])
def test_numpy_central_differences_equal_casadi_exact_gradients(params, times):
    m = PARAMS[params][0]
    z = _z(params, times)
    fd = evaluate_gradient(twin("numpy", times), method(gradient="central", **m), z)
    ex = evaluate_gradient(twin("casadi", times), method(gradient="exact", **m), z)
    assert fd["ok"] and ex["ok"]
    scale = max(1.0, np.max(np.abs(ex["dJ"])))
    np.testing.assert_allclose(fd["dJ"], ex["dJ"], rtol=1e-6, atol=1e-7 * scale)
    for i in range(ex["dc"].shape[0]):
        row = max(1e-3, np.max(np.abs(ex["dc"][i])))
        np.testing.assert_allclose(fd["dc"][i], ex["dc"][i], rtol=1e-6, atol=1e-6 * row)


@pytest.mark.parametrize("path_mode", ["integral", "summed"])
def test_one_step_equals_the_casadi_step_map(path_mode):
    """The step contract itself: the same rows, y0 and sizes, and on random (y_k, c_k) the same
    y_{k+1} and o_k (every row, the terminal ones included) as the casadi step Function; a
    zero-length step is the identity."""
    m = method(nodes=5, steps=40, path_constraints=path_mode)
    trn = SingleShooting(twin("numpy", "event"), m).layout
    trc = SingleShooting(twin("casadi", "event"), m).layout
    sm_np, sm_ca = NumpyStepMap(trn), build_step_map(trc)
    assert sm_np.rows == sm_ca.rows
    assert (sm_np.ny, sm_np.nc, sm_np.no) == (sm_ca.ny, sm_ca.nc, sm_ca.no)
    np.testing.assert_array_equal(sm_np.y0, sm_ca.y0)
    rng = np.random.default_rng(5)
    B = 7
    Y = rng.uniform(-1.0, 1.0, (sm_np.ny, B))
    C = np.vstack([rng.uniform(0.0, 1.0, (1, B)), rng.uniform(0.01, 0.05, (1, B)),
                   rng.uniform(-1.0, 2.0, (sm_np.nc - 2, B))])
    Yn, O = sm_np.step(Y, C)
    for b in range(B):
        yc, oc = sm_ca.step(Y[:, b], C[:, b])
        np.testing.assert_allclose(Yn[:, b], np.asarray(yc).ravel(), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(O[:, b], np.asarray(oc).ravel(), rtol=1e-13, atol=1e-15)
    C[1] = 0.0
    np.testing.assert_array_equal(sm_np.step(Y, C)[0], Y)


# ------------------------------------------------------------------ executors, refusals
def _decay(t, x, u):
    return np.array([-x[0] + u[0] * np.sin(3.0 * t)])


def _final(tf, xf):
    return xf[0] ** 2


@pytest.mark.parametrize("kw", [dict(nodes=4), dict(parameterization="switching", switches=2),
                                dict(parameterization="pulse")],
                         ids=["nodal", "switching", "pulse"])
def test_the_numpy_shooting_pickles_without_its_executor(kw):
    prob = Problem(dynamics=_decay, x0=[1.0], state_names=["x"], control_names=["u"],
                   final_time=2.0, terminal_cost=_final, control_bounds={"u": (-1.0, 1.0)})
    with ThreadPoolExecutor(max_workers=1) as pool:  # a thread pool does not pickle
        sh = SingleShooting(prob, method(steps=40, executor=pool, **kw)).shooting
        z = sh.tr.guess + 0.05
        again = pickle.loads(pickle.dumps(sh))
    assert again.tr.method.executor is None and sh.tr.method.executor is pool
    assert again.evaluate(z[None, :]).J[0] == sh.evaluate(z[None, :]).J[0]


@pytest.mark.parametrize("kw", [dict(nlp="ipopt"), dict(engine="compiled"),
                                dict(gradient="exact")])
def test_what_the_numpy_backend_still_refuses(kw):
    with pytest.raises(MusclesimError, match="needs backend='casadi'"):
        SingleShooting(twin("numpy"), method(nodes=5, **kw))
