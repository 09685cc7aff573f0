"""The exported OpenSim model against musclesim, evaluated in OpenSim 4.6 itself.

Oracles at postures inside the joint ranges: the mass matrix (``SimbodyMatterSubsystem.calcM``),
the generalized gravity forces, the whole-body COM, musculotendon lengths and moment arms
(OpenSim's ``computeMomentArm`` has musclesim's sign, r = −∂l/∂q), the heel spring, and the
accelerations of full states (muscle forces through the doubled F0, heel spring); the states
file of a simulated trajectory through ``StatesTrajectory`` (COM along it), the motion file
through ``TableProcessor``; a file re-saved by OpenSim (no musclesim comments) read back; and
the OpenSim files of ``write_cmj_outputs``. Measured agreement: about 1e-15 relative.

OpenSim runs in a child process (:mod:`musclesim.exchange.opensim_oracle`): the ``opensim`` and
``casadi`` wheels bundle incompatible builds of one ``libcasadi.so.3.7``, so importing
``opensim`` here would break every casadi-based test run after it (and the reverse). The
module is skipped, with that reason, only when ``opensim`` is not installed.
"""

from __future__ import annotations

import importlib.util
import types

import numpy as np
import pytest
from _model_files import postures

import musclesim as ms
from musclesim.exchange import export_osim, state_labels, write_motion, write_states
from musclesim.exchange.opensim_oracle import opensim_evaluate

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="the OpenSim oracle tests need the opensim package (pip install 'opensim>=4.6', "
    "or the extra: pip install -e '.[opensim]')")

TOL = 1e-8  # relative; measured ~1e-15
N_POSTURES = 6


def rel(a, b) -> float:
    """max |a − b| over max |b| (the scale of the quantity)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def full_states(model) -> list[np.ndarray]:
    """States with velocities, activations and tendon forces; the heel down in half."""
    out = []
    for seed, q in enumerate(postures(model, N_POSTURES, seed=20240611)):
        rng = np.random.default_rng(seed)
        q = q.copy()
        if seed % 2:
            q[0] = -0.003
        out.append(model.pack(q, rng.normal(0.0, 1.0, 4), rng.uniform(0.02, 1.0, 8),
                              rng.uniform(50.0, 2000.0, 8)))
    return out


HEEL_CASES = [(-0.004, 0.0), (-0.002, -0.3), (-0.01, 0.5), (-0.001, 0.2), (0.003, -1.0),
              (0.0, -0.5)]


def heel_states(model) -> list[np.ndarray]:
    return [model.pack([qm, 0.19, -0.33, 0.26], [qd, 0, 0, 0], np.full(8, 0.05), np.zeros(8))
            for qm, qd in HEEL_CASES]


def request(model, path, states, **files) -> dict:
    return {"model": str(path), "joints": list(model.joint_names),
            "muscles": list(model.muscle_names), "F0": [float(v) for v in model.muscles.F0],
            "states": [[float(v) for v in x] for x in states],
            **{k: str(v) for k, v in files.items()}}


@pytest.fixture(scope="module")
def model():
    return ms.load_model()


@pytest.fixture(scope="module")
def short_trajectory(model):
    """A cheap forward simulation from standing: constant excitation, 60 ms (RK4)."""
    return ms.simulate(model, model.standing_state(), 0.3, t_final=0.06, scheme="rk4",
                       dt=2e-4, record_every=10)


@pytest.fixture(scope="module")
def oracle(model, short_trajectory, tmp_path_factory):
    """One OpenSim process: the exported model at every test state, the two files, a re-save."""
    out = tmp_path_factory.mktemp("osim")
    path = export_osim(model, out / "jumper.osim")
    states = ([model.pack(q, np.zeros(4), np.full(8, 0.05), np.zeros(8))
               for q in postures(model, N_POSTURES, seed=20240611)]
              + full_states(model) + heel_states(model))
    answer = opensim_evaluate(request(
        model, path, states,
        states_file=write_states(model, short_trajectory, out / "jump_states.sto"),
        motion_file=write_motion(model, short_trajectory, out / "jump_coordinates.mot"),
        resave=out / "resaved.osim"))
    n = N_POSTURES
    at = answer["at_states"]
    return types.SimpleNamespace(path=path, out=out, answer=answer, postures=at[:n],
                                 full=at[n:2 * n], heel=at[2 * n:], states=states)


def test_exported_model_loads_and_has_musclesim_states(oracle, model):
    a = oracle.answer
    assert sorted(a["state_variables"]) == sorted(state_labels(model).values())
    assert [c["name"] for c in a["coordinates"]] == list(model.joint_names)
    assert [m["name"] for m in a["muscles"]] == list(model.muscle_names)
    assert a["gravity"] == [0.0, -9.81, 0.0]
    assert a["total_mass"] == pytest.approx(model.total_mass, rel=1e-14)


def test_coordinates_muscles_and_heel_properties(oracle, model):
    a = oracle.answer
    st = model.unpack(model.standing_state())
    for i, c in enumerate(a["coordinates"]):
        r = model.joint_ranges[c["name"]]
        assert c["range"] == [r.lower, r.upper]
        assert c["default"] == st.q[i]
    p = model.muscles
    for i, m in enumerate(a["muscles"]):
        assert m["max_isometric_force"] == model.legs * p.F0[i]  # the lumped legs
        assert m["optimal_fiber_length"] == p.lM0[i]
        assert m["tendon_slack_length"] == p.lTs[i]
        assert m["pennation_angle_at_optimal"] == p.alpha0[i]
        assert m["max_contraction_velocity"] == p.vmax[i]
        assert m["tendon_strain_at_one_norm_force"] == p.tendon_strain[i]
        assert m["default_activation"] == st.a[i]
        assert m["default_normalized_tendon_force"] == pytest.approx(st.F[i] / p.F0[i],
                                                                     rel=1e-15)
    assert a["heel_force"]["coordinate"] == "mtp"
    assert a["heel_force"]["expression"] == "max(0,-20000.0*q-260.0*qdot)*(1-step(q))"
    assert a["markers"]["heel"]["location"] == [-0.18178, 0.0, 0.0]


@pytest.mark.parametrize("k", range(N_POSTURES))
def test_dynamics_and_paths_agree_at_postures(oracle, model, k):
    got = oracle.postures[k]
    x = oracle.states[k]
    q = x[:4]
    assert rel(got["M"], model.mass_matrix(q)) < TOL
    assert rel(got["gravity"], model.gravity(q)) < TOL
    assert rel(got["com"][:2], model.center_of_mass(x)[0]) < TOL
    assert abs(got["com"][2]) < 1e-12  # the sagittal plane is OpenSim's z = 0
    assert rel(got["lengths"], model.musculotendon_lengths(q)) < TOL
    assert rel(got["moment_arms"], model.moment_arms(q)) < TOL  # OpenSim's sign: r = −∂l/∂q


@pytest.mark.parametrize("k", range(N_POSTURES))
def test_accelerations_of_full_states_agree(oracle, model, k):
    """Muscle forces (legs × F0 actuators), Coriolis terms and the heel spring reach the
    joints as in Eq. 29."""
    x = oracle.states[N_POSTURES + k]
    assert rel(oracle.full[k]["udot"], model.accelerations(x)) < TOL


@pytest.mark.parametrize("k", range(len(HEEL_CASES)))
def test_heel_spring_agrees(oracle, model, k):
    x = oracle.states[2 * N_POSTURES + k]
    ours = model.heel_torque(x[:4], x[4:8])[0]
    assert oracle.heel[k]["heel"] == pytest.approx(ours, rel=1e-12, abs=1e-12)
    if HEEL_CASES[k][0] >= 0:
        assert ours == 0.0
    else:
        assert ours > 0.0 or HEEL_CASES[k][1] > 0


def test_states_file_loads_as_states_trajectory(oracle, model, short_trajectory):
    traj = short_trajectory
    got = oracle.answer["states_file"]
    assert len(got["t"]) == len(traj.t)
    assert np.max(np.abs(np.array(got["t"]) - traj.t)) < 1e-12
    ours = np.array([model.center_of_mass(x)[0] for x in traj.x])
    com = np.array(got["com"])
    assert np.max(np.abs(com[:, :2] - ours)) < 1e-6  # m; measured ~1e-15
    assert np.max(np.abs(np.array(got["q"]) - traj.x[:, :4])) < 1e-14


def test_motion_file_maps_onto_the_coordinates(oracle, model, short_trajectory):
    got = oracle.answer["motion_file"]
    assert got["labels"] == list(model.joint_names)
    header = (oracle.out / "jump_coordinates.mot").read_text().split("endheader")[0]
    assert "inDegrees=yes" in header
    for j in model.joint_names:
        assert np.max(np.abs(np.array(got["columns"][j]) - short_trajectory[f"q/{j}"])) < 1e-12


def test_file_resaved_by_opensim_reads_back(oracle, model):
    """OpenSim drops comments: the import then lumps nothing (legs = 1, F0 = the doubled
    max_isometric_force) and has the same dynamics."""
    back = ms.load_model(oracle.out / "resaved.osim")
    assert back.legs == 1
    assert np.array_equal(back.muscles.F0, model.legs * model.muscles.F0)
    for x in full_states(model):
        q = x[:4]
        assert rel(back.mass_matrix(q), model.mass_matrix(q)) < 1e-12
        assert rel(back.moment_arms(q), model.moment_arms(q)) < 1e-12
        st = model.unpack(x)
        x_back = back.pack(st.q, st.qd, st.a, model.legs * st.F)
        assert rel(back.accelerations(x_back), model.accelerations(x)) < 1e-12


def test_cmj_outputs_include_the_opensim_files(model, tmp_path):
    """write_cmj_outputs writes jumper.osim, jump_coordinates.mot and jump_states.sto (stand-in
    jump: the countermovement profile simulated to lift-off); OpenSim reads them."""
    from musclesim.tasks.cmj import build_problem, countermovement_profile
    from musclesim.tasks.cmj import report as cmj_report

    cmj = build_problem(model)
    traj = ms.simulate(model, cmj.x0, countermovement_profile(model), 1.5)
    pos, vel = model.center_of_mass(traj.x[-1])
    J = -(pos[1] + vel[1] ** 2 / (2.0 * model.description.gravity))
    sol = types.SimpleNamespace(success=True, message="stand-in", J=J, z=np.zeros(3),
                                tf=float(traj.t[-1]), nit=0, nfev=1, ngev=0, integrations=1,
                                wall_time=0.0, max_violation=0.0, constraints={})
    result = types.SimpleNamespace(model=model, cmj=cmj, solution=sol, trajectory=traj,
                                   starts=None, stages=None, parameterization="linear")
    paths = cmj_report.write_cmj_outputs(tmp_path, result, replay_html=False)
    assert paths["osim_model"] == tmp_path / "jumper.osim"
    assert paths["jump_coordinates_mot"] == tmp_path / "jump_coordinates.mot"
    assert paths["jump_states_sto"] == tmp_path / "jump_states.sto"
    got = opensim_evaluate(request(model, paths["osim_model"], [],
                                   states_file=paths["jump_states_sto"],
                                   motion_file=paths["jump_coordinates_mot"]))
    t = np.array(got["states_file"]["t"])
    ours = np.array([model.center_of_mass(traj.x[int(np.argmin(np.abs(traj.t - ti)))])[0]
                     for ti in t])
    assert len(t) == len(np.unique(traj.t)) and t[-1] == pytest.approx(traj.t[-1], abs=1e-12)
    assert np.max(np.abs(np.array(got["states_file"]["com"])[:, :2] - ours)) < 1e-6
    assert got["motion_file"]["labels"] == list(model.joint_names)
