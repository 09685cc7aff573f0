"""The countermovement jump as an EventTime problem of the generic ocp (musclesim.tasks.cmj on the
step-map engines): the lift-off event, exact gradients, checkpoint resume and the grid signals.

Oracles: central finite differences of the map's own value (the exact gradient comes from
reverse sweeps seeded around the interpolated F_v = 0 crossing, a construction that can be
wrong in ways a value test cannot see); the crossing itself (F_v = 0 at the interpolated state,
by Pinocchio); a replayed checkpoint giving the bit-identical answer; and the model's own
(Pinocchio) functions and ``ms.simulate`` at the grid states for the step map's outputs.
"""

from __future__ import annotations

import numpy as np
import pytest

import musclesim as ms
from musclesim.ocp import evaluate, evaluate_gradient, solution_at, solve
from musclesim.tasks import cmj as C


@pytest.fixture(scope="module")
def jump(jump_small):
    return jump_small


def test_guess_lifts_off_and_the_crossing_is_on_the_ground(jump):
    model, z0 = jump.model, jump.z0
    sol = solution_at(jump.problem, jump.loop, z0)
    t_lo = sol.tf
    assert np.isfinite(sol.J) and 0.3 < t_lo < jump.T
    assert sol.info["event_time"] == t_lo and sol.info["horizon"] == jump.T
    traj = sol.trajectory
    assert traj.t[-1] == pytest.approx(t_lo, rel=1e-12)
    assert traj.events == {"liftoff": pytest.approx(t_lo, rel=1e-12)}
    fv_end = model.ground_reaction(traj.x[-1])[1] / model.body_weight
    assert abs(fv_end) < 0.05  # linear interpolation of F_v inside one 1.25 ms step
    fv_before = np.array([model.ground_reaction(x)[1] for x in traj.x[:-1:20]])
    assert np.all(fv_before > 0)
    # J and t_lo are the chord reads of Eq. 33 and t at the first fall of F_v through zero, here
    # from Pinocchio's F_v and COM at the grid states around the crossing
    sh = jump.sh_loop
    Y, _, _ = sh.engine.forward(sh.map.y0, sh.controls.values(z0))
    h = jump.T / jump.steps
    fv = np.array([model.ground_reaction(Y[k, :model.nx])[1] for k in range(jump.steps + 1)])
    k = int(np.flatnonzero((fv[:-1] > 0) & (fv[1:] <= 0))[0]) + 1
    s = fv[k - 1] / (fv[k - 1] - fv[k])
    g = model.description.gravity

    def height(x):
        pos, vel = model.center_of_mass(x)
        return pos[1] + max(vel[1], 0.0) ** 2 / (2 * g)

    H0, H1 = height(Y[k - 1, :model.nx]), height(Y[k, :model.nx])
    assert t_lo == pytest.approx((k - 1 + s) * h, rel=1e-9)
    assert -sol.J == pytest.approx(H0 + s * (H1 - H0), rel=1e-9)

def test_exact_gradient_matches_central_differences(jump):
    z0 = jump.z0
    r = evaluate_gradient(jump.problem, jump.loop, z0)
    assert r["ok"]
    gJ, gP = r["dJ"], r["dc"][2]  # c = [|F_h(t_f)| rows (2), path integral - eps]
    active = np.flatnonzero(np.abs(gJ[:-1]) > 1e-3 * np.abs(gJ).max())  # nodes before lift-off
    assert active.size >= 10
    eps = 1e-6
    idx = list(active[::3]) + [z0.size - 1]  # a spread of controls, and T
    Z = np.concatenate([z0 + eps * np.eye(z0.size)[idx], z0 - eps * np.eye(z0.size)[idx]])
    ev = evaluate(jump.problem, jump.loop, Z)
    assert np.all(ev["ok"])
    n = len(idx)
    fdJ = (ev["J"][:n] - ev["J"][n:]) / (2 * eps)
    fdP = (ev["c"][:n, 2] - ev["c"][n:, 2]) / (2 * eps)
    for a, i in enumerate(idx):
        assert gJ[i] == pytest.approx(fdJ[a], rel=2e-3, abs=1e-6 * np.abs(gJ).max()), i
        assert gP[i] == pytest.approx(fdP[a], rel=2e-3, abs=1e-6 * np.abs(gP).max()), i


def test_checkpoint_resume_replays_the_same_answer(jump, tmp_path):
    z = jump.clipped_z0()
    ck = str(tmp_path / "cmj.json")
    r1 = solve(jump.problem, jump.method("loop", max_iter=4, checkpoint=ck), z0=z)
    assert r1.nit > 0 and r1.info["replayed"] == 0
    r2 = solve(jump.problem, jump.method("loop", max_iter=4, checkpoint=ck, resume=True), z0=z)
    np.testing.assert_array_equal(r1.z, r2.z)
    assert r1.J == r2.J and r1.tf == r2.tf
    assert r2.info["replayed"] > 0
    assert r2.integrations <= 1  # replayed from the file (at most the final re-evaluation)


def test_grid_signals_are_the_models_at_the_grid_states(model):
    """The step map's outputs at each grid point (F_v from the rate the scheme evaluated at each
    step's start; at the last grid point from the zero-length last step) equal the model's own
    functions there: F_v/BW (Model.ground_reaction, Pinocchio), -(Eq. 33) from
    Model.center_of_mass, and the scaled path rows (Model.limits.rows); and the grid states
    equal ms.simulate with the same fixed steps."""
    from musclesim.ocp.transcription import transcribe

    cmj = C.build_problem(model).with_horizon(0.2)
    _t = transcribe(cmj.problem, C.method(model, nodes=4, steps=200, verbose=False,
                                         engine="loop"))
    _, sh = _t.layout, _t.shooting
    z = np.r_[np.full(4 * model.nu, 0.05), 0.2]
    Cm = sh.controls.values(z)
    Y, O, done = sh.engine.forward(sh.map.y0, Cm)
    assert done == 201 and Y.shape[0] == 202  # 200 steps and the zero-length one
    rows, nx, nq, bw = sh.map.rows, model.nx, model.nq, model.body_weight
    g = model.description.gravity
    for k in (0, 1, 100, 199, 200):
        x = Y[k, :nx]
        grf = model.ground_reaction(x)
        assert O[k, rows["signal"]][0] == pytest.approx(grf[1] / bw, rel=1e-9, abs=1e-12), k
        pos, vel = model.center_of_mass(x)
        H = pos[1] + max(vel[1], 0.0) ** 2 / (2 * g)
        assert O[k, rows["cost"]][0] == pytest.approx(-H, rel=1e-12), k
        ref = C.PATH_SCALE * np.asarray(model.limits.rows(x[:nq], grf, bw,
                                                          l_norm=model.fibre_lengths(x),
                                                          heel=model.heel_force(x)), float)
        np.testing.assert_allclose(O[k, rows["path"]], ref, rtol=1e-9, atol=1e-10)
    tr = ms.simulate(model, model.standing_state(), np.full(model.nu, 0.05), 0.2, dt=1e-3,
                     stop_at_liftoff=False)
    np.testing.assert_allclose(Y[200, :nx], tr.x[-1], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(Y[201], Y[200])  # the zero-length last step
