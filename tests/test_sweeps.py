"""Compiled forward/reverse sweeps (musclesim.native.sweeps) and the native lift-off shooting.

Oracles: casadi's own evaluation of the same step (``mapaccum`` in its VM, and its reverse
derivative by ``ca.gradient`` of a seeded sum), which is independent of the C driver loops;
the lift-off shooting's native value and exact gradient against its casadi-VM path, whose
gradient is itself checked against central differences in ``test_liftoff.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

import musclesim as ms
from musclesim.native.compiled import compilation_enabled
from musclesim.tasks.cmj import countermovement_guess
from musclesim.tasks.liftoff import LiftoffShooting

pytestmark = pytest.mark.skipif(not compilation_enabled(), reason="needs a C compiler")

NODES, STEPS, T = 6, 800, 1.0


@pytest.fixture(scope="module")
def setup(liftoff_small):
    s = liftoff_small
    return s.model, s.native, s.vm, s.z0


def test_forward_and_reverse_sweeps_equal_casadi(setup):
    import casadi as ca

    model, sh, _, _ = setup
    sw = sh.sweeps
    rng = np.random.default_rng(1)
    n = 120
    C = np.column_stack([0.3 + 0.2 * rng.random((n, 2 * model.nu)), np.full(n, 1.0 / STEPS)])
    Y, O, done = sw.forward(sh.y0, C)
    assert done == n
    acc = sh.step.mapaccum(n)
    Yc, Oc = (np.asarray(v, float).T for v in acc(sh.y0, C.T))
    # not bitwise: -O3 -march=native contracts a*b+c into FMAs (last-bit differences)
    np.testing.assert_allclose(Y[1:], Yc, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(O, Oc, rtol=1e-10, atol=1e-10)

    seeds = rng.standard_normal((n, sw.no, 2))
    lam_n = rng.standard_normal((sw.ny, 2))
    Cbar, lam0 = sw.reverse(Y, C, seeds, lam=lam_n)
    y = ca.MX.sym("y", sw.ny)
    Cs = ca.MX.sym("C", sw.nc, n)
    Ys, Os = acc(y, Cs)
    for j in range(2):
        L = ca.sum1(ca.sum2(Os * ca.DM(seeds[:, :, j].T))) + ca.dot(Ys[:, -1], ca.DM(lam_n[:, j]))
        g = ca.Function("g", [y, Cs], [ca.gradient(L, Cs), ca.gradient(L, y)])
        gC, gy = (np.asarray(v, float) for v in g(sh.y0, C.T))
        np.testing.assert_allclose(Cbar[:, :, j], gC.T, rtol=1e-10, atol=1e-10 * abs(gC).max())
        np.testing.assert_allclose(lam0[:, j], gy.ravel(), rtol=1e-10, atol=1e-10 * abs(gy).max())


def test_forward_stops_one_point_after_the_first_sign_change(setup):
    _, sh, _, z0 = setup
    C = np.asarray(sh.controls(z0), float)
    _, O_all, done_all = sh.sweeps.forward(sh.y0, C)
    _, O, done = sh.sweeps.forward(sh.y0, C, stop_row=0)
    assert done_all == STEPS and done < STEPS
    fv = O_all[:, 0]
    k = int(np.flatnonzero((fv[:-1] > 0) & (fv[1:] <= 0))[0]) + 1
    assert done == k + 1
    np.testing.assert_array_equal(O[:done], O_all[:done])


def test_native_shooting_equals_the_casadi_vm_path(setup):
    _, native, vm, z0 = setup
    Jn, Pn, tn, On = native.evaluate(z0)
    Jv, Pv, tv, Ov = vm.evaluate(z0)
    assert Jn == pytest.approx(Jv, rel=1e-12)
    assert tn == pytest.approx(tv, rel=1e-12)
    assert Pn == pytest.approx(Pv, rel=1e-9, abs=1e-15)
    gJn, gPn = native.gradients(z0, On)
    gJv, gPv = vm.gradients(z0, Ov)
    np.testing.assert_allclose(gJn, gJv, rtol=1e-9, atol=1e-10 * abs(gJv).max())
    np.testing.assert_allclose(gPn, gPv, rtol=1e-7, atol=1e-9 * max(abs(gPv).max(), 1e-12))
    # a gradient at another z than the last evaluation re-runs the forward sweep
    z1 = z0.copy()
    z1[3] += 0.01
    native.evaluate(z0)
    g1 = native.gradients(z1, vm.evaluate(z1)[3])[0]
    np.testing.assert_allclose(g1, vm.gradients(z1, vm.evaluate(z1)[3])[0], rtol=1e-9,
                               atol=1e-10 * abs(g1).max())


def test_nothing_lifts_off_gives_minus_infinity(setup):
    model, native, _, _ = setup
    z = np.r_[np.full(NODES * model.nu, 0.0), 0.3]  # passive for 0.3 s: no lift-off
    J, P, t_lo, O = native.evaluate(z)
    assert J == -np.inf and np.isnan(t_lo)



def test_exact_gradient_of_the_full_cmj_map_matches_central_differences():
    """Issue 5 item 4 on the map the CMJ solve uses (21 nodes, 4200 steps, 169 variables): the
    exact reverse-sweep gradient agrees with central differences to 1e-5 relative (measured
    1.6e-8 with a 1e-6 step; a 1e-5 step can straddle the lift-off crossing moving to the next
    grid step, where J's derivative has a kink, and then differs by ~2e-3)."""
    model = ms.load_model()
    sh = LiftoffShooting(model, nodes=21, steps=4200)
    z0 = countermovement_guess(model, 21, 1.0)
    J, P, t_lo, O = sh.evaluate(z0)
    g, _ = sh.gradients(z0, O)
    eps = 1e-6
    c = np.zeros_like(z0)
    for i in range(z0.size):
        zp, zm = z0.copy(), z0.copy()
        zp[i] += eps
        zm[i] -= eps
        c[i] = (sh.evaluate(zp)[0] - sh.evaluate(zm)[0]) / (2 * eps)
    assert np.linalg.norm(c - g) / np.linalg.norm(g) < 1e-5
