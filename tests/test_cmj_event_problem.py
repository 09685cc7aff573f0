"""The lift-off event shooting of the jump (musclesim.tasks.liftoff): gradients and resume.

Oracles: central finite differences of the map's own value (the exact gradient comes from
reverse sweeps seeded around the interpolated F_v = 0 crossing, a construction that can be
wrong in ways a value test cannot see); the crossing itself (F_v = 0 at the interpolated state);
and a replayed checkpoint giving the bit-identical answer.
"""

from __future__ import annotations

import numpy as np
import pytest

import musclesim as ms
from musclesim.tasks.liftoff import LiftoffShooting, liftoff_trajectory, solve_liftoff

NODES, STEPS, T = 6, 800, 1.0


@pytest.fixture(scope="module")
def setup(liftoff_small):
    return liftoff_small.model, liftoff_small.vm, liftoff_small.z0


def test_guess_lifts_off_and_the_crossing_is_on_the_ground(setup):
    model, sh, z0 = setup
    J, P, t_lo, O = sh.evaluate(z0)
    assert np.isfinite(J) and 0.3 < t_lo < T
    traj = liftoff_trajectory(model, sh, z0)
    assert traj.t[-1] == pytest.approx(t_lo)
    fv_end = model.ground_reaction(traj.x[-1])[1] / model.body_weight
    assert abs(fv_end) < 0.05  # linear interpolation of F_v inside one 1.25 ms step
    fv_before = np.array([model.ground_reaction(x)[1] for x in traj.x[:-1:20]])
    assert np.all(fv_before > 0)


def test_exact_gradient_matches_central_differences(setup):
    _, sh, z0 = setup
    J, P, t_lo, O = sh.evaluate(z0)
    gJ, gP = sh.gradients(z0, O)
    active = np.flatnonzero(np.abs(gJ[:-1]) > 1e-3 * np.abs(gJ).max())  # nodes before lift-off
    assert active.size >= 10
    eps = 1e-6
    for i in list(active[::3]) + [z0.size - 1]:  # a spread of controls, and T
        zp, zm = z0.copy(), z0.copy()
        zp[i] += eps
        zm[i] -= eps
        fd = (sh.evaluate(zp)[0] - sh.evaluate(zm)[0]) / (2 * eps)
        assert gJ[i] == pytest.approx(fd, rel=2e-3, abs=1e-6 * np.abs(gJ).max()), i


def test_checkpoint_resume_replays_the_same_answer(setup, tmp_path):
    model, sh, z0 = setup
    z = z0.copy()
    z[:-1] = np.clip(z[:-1], 0.0, 1.0)
    ck = str(tmp_path / "lo.json")
    r1, _ = solve_liftoff(model, z, nodes=NODES, steps=STEPS, horizon_bounds=(T, T), max_iter=4,
                          verbose=False, checkpoint=ck, shooting=sh)
    n_before = sh.nfev
    r2, _ = solve_liftoff(model, z, nodes=NODES, steps=STEPS, horizon_bounds=(T, T), max_iter=4,
                          verbose=False, checkpoint=ck, resume=True, shooting=sh)
    np.testing.assert_array_equal(r1.z, r2.z)
    assert r1.J == r2.J
    assert sh.nfev - n_before <= 1  # replayed from the cache (at most the final re-evaluation)


def test_grid_signals_are_the_models_at_the_grid_states():
    """F_v on the grid (taken from the rate the scheme evaluated at each step's start, and at the
    last state from one extra evaluation) equals Model.ground_reaction (Pinocchio) there, and the
    grid states equal ms.simulate with the same fixed steps."""
    model = ms.load_model()
    sh = LiftoffShooting(model, nodes=4, steps=200, compile=False)
    z = np.r_[np.full(4 * model.nu, 0.05), 0.2]
    X, _ = (np.asarray(v) for v in sh.states(z))
    O = np.asarray(sh.F(z))
    for k in (0, 1, 100, 199, 200):
        fv = model.ground_reaction(X[:, k])[1] / model.body_weight
        assert O[0, k] == pytest.approx(fv, rel=1e-9, abs=1e-12), k
    tr = ms.simulate(model, model.standing_state(), np.full(model.nu, 0.05), 0.2, dt=1e-3,
                     stop_at_liftoff=False)
    np.testing.assert_allclose(X[:, -1], tr.x[-1], rtol=1e-9, atol=1e-9)
