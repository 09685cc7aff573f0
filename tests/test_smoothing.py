"""The smoothed twin (direct collocation's dynamics) converges to the exact model as the
smoothing widths -> 0, and each smoothed kink is C1 where the exact one is not."""

import casadi as ca
import numpy as np
import pytest

from musclesim.model.backend import CA, NP, smooth_casadi


def test_smooth_operations_converge_to_exact():
    x = np.linspace(-2.0, 2.0, 401)
    xs = ca.SX.sym("x")
    for f in (1.0, 0.1, 0.01):
        ns = smooth_casadi(f)
        relu = ca.Function("r", [xs], [ns.relu(xs, 0.1)])
        step = ca.Function("s", [xs], [ns.step(xs, 0.1)])
        r = np.asarray(relu(x)).ravel()
        # |relu_w - relu| <= w / 2, attained at 0
        assert np.max(np.abs(r - NP.relu(x, 0.1))) == pytest.approx(0.05 * f, rel=1e-9)
        s = np.asarray(step(x)).ravel()
        far = np.abs(x) > 0.5
        assert np.max(np.abs(s - NP.step(x, 0.1))[far]) < (0.1 * f / 0.5) ** 2
    # the exact casadi namespace is the numpy one
    fn = ca.Function("c", [xs], [CA.clip(xs, -0.5, 0.7, 1.0), CA.floor(xs, 0.2, 1.0)])
    c, fl = (np.asarray(v).ravel() for v in fn(x))
    assert np.array_equal(c, NP.clip(x, -0.5, 0.7, 1.0))
    assert np.array_equal(fl, NP.floor(x, 0.2, 1.0))


def test_smoothed_model_converges_to_the_exact_model(model):
    """ẋ of the smoothed twin -> ẋ of the exact one, linearly in the factor, at states that
    sit on every kink's smooth side and at states on the kinks (heel just touching, a slack
    tendon, a stretched fibre)."""
    rng = np.random.default_rng(3)
    x0 = model.standing_state()
    states = [x0]
    for _ in range(4):
        x = x0.copy()
        x[model.slices["q"]] += rng.normal(0, 0.1, model.nq)
        x[model.slices["qdot"]] += rng.normal(0, 1.0, model.nq)
        x[model.slices["activation"]] = rng.uniform(0.05, 1.0, model.nu)
        x[model.slices["tendon_force"]] *= rng.uniform(0.5, 1.5, model.nu)
        states.append(x)
    on_kink = x0.copy()
    on_kink[model.contact_index] = 0.0  # the heel exactly at the floor
    on_kink[model.slices["tendon_force"].start] = 0.0  # a slack tendon
    states.append(on_kink)
    u = np.full(model.nu, 0.3)
    exact = np.array([model.symbolic.rhs_numpy(0, x, u) for x in states])
    assert np.allclose(exact, [model.rhs(0, x, u) for x in states], rtol=1e-9, atol=1e-6)
    scale = np.maximum(1.0, np.abs(exact))  # rad/s, rad/s², 1/s; tendon-force rates in F0/s
    scale[:, model.slices["tendon_force"]] += model.muscles.F0
    errs = []
    for f in (1.0, 0.1, 0.01):
        sm = np.array([model.smoothed(f).rhs_numpy(0, x, u) for x in states])
        errs.append(np.max(np.abs(sm - exact) / scale))
    assert errs[0] < 0.1
    assert errs[1] < 0.2 * errs[0] and errs[2] < 0.2 * errs[1]
    assert errs[2] < 1e-3


def test_smoothed_heel_law_is_differentiable(model):
    """With the heel moving down, the exact heel torque jumps by c |qd| at q_mtp = 0 (the
    damper switches on) and its slope by k; the smoothed one changes by a few per cent of its
    range between samples 50 times finer than the width."""
    q = ca.SX.sym("q")
    qd = -0.5  # heel moving down: the damper is on inside the contact
    ns = smooth_casadi(1.0)
    tau = model.heel.torque(q, qd, ns)
    dtau = ca.Function("d", [q], [ca.jacobian(tau, q)])
    qs = np.linspace(-2e-3, 2e-3, 2001)
    d = np.asarray(dtau(qs)).ravel()
    assert np.max(np.abs(np.diff(d))) < 0.05 * np.max(np.abs(d))
    exact = ca.Function("e", [q], [model.heel.torque(q, qd, CA)])
    te = np.asarray(exact(qs)).ravel()
    assert np.max(np.abs(np.diff(te))) == pytest.approx(model.heel.damping * 0.5, rel=1e-2)
    smooth = ca.Function("s", [q], [tau])
    ts = np.asarray(smooth(qs)).ravel()
    assert np.max(np.abs(np.diff(ts))) < 0.05 * model.heel.damping * 0.5
