"""The exported OpenSim model against musclesim, evaluated in OpenSim 4.6 itself.

The model is the shipped jumper with its ``[passive_joint_moments]`` switched on, so that every
comparison includes them. Oracles at postures inside the joint ranges: the mass matrix
(``SimbodyMatterSubsystem.calcM``), the generalized gravity forces, the whole-body COM,
musculotendon lengths and moment arms (OpenSim's ``computeMomentArm`` has musclesim's sign,
r = −∂l/∂q), the heel spring, the passive joint moments, and the accelerations of full states
(muscle forces through the doubled F0, heel spring, passive moments); the coordinates clamped to
the model's ranges (OpenSim's ``setValue`` with constraints enforced stops at the range ends)
and, with ``limit_forces=True``, each CoordinateLimitForce against its law past both range ends
with the restoring sign in OpenSim's accelerations; the states file of a simulated trajectory
through ``StatesTrajectory`` (COM along it), the motion file through ``TableProcessor``; a file
re-saved by OpenSim (no musclesim comments, passive moments read from the forces) read back;
and the OpenSim files of ``write_cmj_outputs``. Measured agreement: about 1e-15 relative
(accelerations up to 7e-14 with the passive moments, exact passive moments).

OpenSim runs in a child process (:mod:`musclesim.exchange.opensim_oracle`): the ``opensim`` and
``casadi`` wheels bundle incompatible builds of one ``libcasadi.so.3.7``, so importing
``opensim`` here would break every casadi-based test run after it (and the reverse). The
module is skipped, with that reason, only when ``opensim`` is not installed.
"""

from __future__ import annotations

import importlib.util
import math
import shutil
import types

import numpy as np
import pytest
from _model_files import ASSETS, edit, postures
from lxml import etree

import musclesim as ms
from musclesim.errors import ModelFileError
from musclesim.exchange import export_osim, state_labels, write_motion, write_states
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_export import LIMIT_DAMPING, LIMIT_STIFFNESS, LIMIT_TRANSITION
from musclesim.results.io import distinct_times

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


LIMIT_PAST_DEG, LIMIT_SPEED = 5.0, 0.2  # deg past a range end (beyond the transition), rad/s


def limit_states(model) -> list[tuple[int, int, np.ndarray]]:
    """(coordinate, end -1 lower / +1 upper, state): standing, one coordinate 5 deg past one
    range end and moving further out at 0.2 rad/s."""
    q0 = model.unpack(model.standing_state()).q
    out = []
    for k, j in enumerate(model.joint_names):
        r = model.joint_ranges[j]
        for end, value in ((-1, r.lower), (+1, r.upper)):
            q, qd = q0.copy(), np.zeros(4)
            q[k] = value + end * math.radians(LIMIT_PAST_DEG)
            qd[k] = end * LIMIT_SPEED
            out.append((k, end, model.pack(q, qd, np.full(8, 0.05), np.zeros(8))))
    return out


def request(model, path, states, **files) -> dict:
    return {"model": str(path), "joints": list(model.joint_names),
            "muscles": list(model.muscle_names), "F0": [float(v) for v in model.muscles.F0],
            "states": [[float(v) for v in x] for x in states],
            **{k: str(v) for k, v in files.items()}}


@pytest.fixture(scope="module")
def shipped():
    """The shipped jumper (passive joint moments off)."""
    return ms.load_model()


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """The shipped jumper with ``[passive_joint_moments] enabled = true``."""
    dst = tmp_path_factory.mktemp("passive") / "assets"
    shutil.copytree(ASSETS, dst)
    edit(dst / "jumper.toml", 'enabled = false\nsource = "Anderson',
         'enabled = true\nsource = "Anderson')
    m = ms.load_model(dst / "jumper.toml")
    assert m.passive_moments is not None
    return m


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
              + full_states(model) + heel_states(model) + [x for *_, x in limit_states(model)])
    answer = opensim_evaluate(request(
        model, path, states,
        states_file=write_states(model, short_trajectory, out / "jump_states.sto"),
        motion_file=write_motion(model, short_trajectory, out / "jump_coordinates.mot"),
        resave=out / "resaved.osim"))
    n = N_POSTURES
    at = answer["at_states"]
    nh = 2 * n + len(HEEL_CASES)
    return types.SimpleNamespace(path=path, out=out, answer=answer, postures=at[:n],
                                 full=at[n:2 * n], heel=at[2 * n:nh], limits=at[nh:],
                                 states=states)


@pytest.fixture(scope="module")
def limit_oracle(model, tmp_path_factory):
    """The same model exported with limit forces, at the full states and the limit states."""
    path = export_osim(model, tmp_path_factory.mktemp("limits") / "jumper.osim",
                       limit_forces=True)
    lim = limit_states(model)
    answer = opensim_evaluate(request(model, path, full_states(model) + [x for *_, x in lim]))
    return types.SimpleNamespace(answer=answer, full=answer["at_states"][:N_POSTURES],
                                 limits=answer["at_states"][N_POSTURES:], cases=lim)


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
        assert c["clamped"] is True
        # OpenSim's clamp: a value 0.5 rad past either end is set to the end
        assert c["set_past_range_ends"] == [r.lower, r.upper]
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
    passive = {n: f for n, f in a["coordinate_forces"].items() if n != "heel_spring"}
    assert {f["coordinate"]: n for n, f in passive.items()} == {
        j: f"passive_moment_{j}" for j in model.joint_names}
    # the knee's law from assets/jumper.toml, legs written out
    assert passive["passive_moment_knee"]["expression"] == (
        "2*(-6.09*exp(33.94*(q-0.13))+11.03*exp(-11.33*(q+2.4)))")
    assert a["limit_forces"] == {}  # only on request


def test_disabled_passive_moments_are_not_applied(shipped, tmp_path):
    """The shipped jumper (enabled = false): no passive-moment force; the constants stay in the
    settings comment and read back disabled."""
    path = export_osim(shipped, tmp_path / "jumper.osim")
    forces = etree.parse(str(path)).getroot().find("Model/ForceSet/objects")
    assert [f.get("name") for f in forces.iter("ExpressionBasedCoordinateForce")] == [
        "heel_spring"]
    back = ms.load_model(path).description.passive_moments
    assert back == shipped.description.passive_moments and not back.enabled


def test_passive_moments_round_trip(oracle, model):
    """ms.load_model of the exported file: the same [passive_joint_moments] and dynamics."""
    back = ms.load_model(oracle.path)
    assert back.description.passive_moments == model.description.passive_moments
    for x in full_states(model):
        assert np.array_equal(back.passive_torque(x[:4]), model.passive_torque(x[:4]))
        assert rel(back.accelerations(x), model.accelerations(x)) < 1e-13


def test_passive_moment_forces_bad_input_named(oracle, tmp_path):
    tree = etree.parse(str(oracle.path))
    knee = next(f for f in tree.iter("ExpressionBasedCoordinateForce")
                if f.get("name") == "passive_moment_knee")
    twin = etree.fromstring(etree.tostring(knee))
    twin.set("name", "passive_moment_knee_2")
    knee.addnext(twin)
    path = tmp_path / "twice.osim"
    tree.write(str(path))
    line = next(n for n, ln in enumerate(path.read_text().splitlines(), start=1)
                if "passive_moment_knee_2" in ln)
    with pytest.raises(ModelFileError, match="a second passive moment on 'knee'") as info:
        ms.load_model(path)
    assert info.value.row == line
    knee.getparent().remove(twin)
    etree.SubElement(knee, "appliesForce").text = "false"
    tree.write(str(path))
    with pytest.raises(ModelFileError, match="passive moment on 'knee' has appliesForce"):
        ms.load_model(path)


@pytest.mark.parametrize("k", range(N_POSTURES))
def test_passive_moments_agree(oracle, model, k):
    """Each passive-moment force's value in OpenSim is musclesim's passive moment on its
    coordinate (Anderson & Pandy's law, both legs)."""
    x = oracle.states[N_POSTURES + k]
    ours = model.passive_torque(x[:4])
    got = oracle.full[k]["coordinate_forces"]
    for i, j in enumerate(model.joint_names):
        assert got[f"passive_moment_{j}"] == pytest.approx(ours[i], rel=1e-13, abs=1e-300)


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
    """Muscle forces (legs × F0 actuators), Coriolis terms, the heel spring and the passive
    joint moments reach the joints as in Eq. 29."""
    x = oracle.states[N_POSTURES + k]
    assert rel(oracle.full[k]["udot"], model.accelerations(x)) < TOL


def test_accelerations_test_sees_the_passive_moments(oracle, model, shipped):
    """Without the passive moments (the shipped jumper, same states) OpenSim's accelerations
    are far outside TOL: the comparison above would catch them dropped."""
    worst = max(rel(oracle.full[k]["udot"], shipped.accelerations(oracle.states[N_POSTURES + k]))
                for k in range(N_POSTURES))
    assert worst > 1e6 * TOL


def test_limit_forces_follow_their_law_past_the_range_ends(oracle, limit_oracle, model):
    """CoordinateLimitForce past each range end (5 deg, beyond the 2 deg transition, moving
    out at 0.2 rad/s): f = -K (q - q_up) - c qdot above, K (q_lo - q) - c qdot below (deg);
    the restoring moment reaches OpenSim's accelerations as M^-1 e_k f (against the same
    states without limit forces), with the restoring sign."""
    props = limit_oracle.answer["limit_forces"]
    assert sorted(props) == sorted(f"{j}_limit" for j in model.joint_names)
    for j in model.joint_names:
        p, r = props[f"{j}_limit"], model.joint_ranges[j]
        assert (p["coordinate"], p["upper_stiffness"], p["lower_stiffness"], p["damping"],
                p["transition"]) == (j, LIMIT_STIFFNESS, LIMIT_STIFFNESS, LIMIT_DAMPING,
                                     LIMIT_TRANSITION)
        assert p["upper_limit"] == pytest.approx(math.degrees(r.upper), rel=1e-15, abs=1e-15)
        assert p["lower_limit"] == pytest.approx(math.degrees(r.lower), rel=1e-15, abs=1e-15)
    for (k, end, x), with_limit, without in zip(limit_oracle.cases, limit_oracle.limits,
                                                oracle.limits, strict=True):
        j = model.joint_names[k]
        r = model.joint_ranges[j]
        q, qd = math.degrees(x[k]), math.degrees(x[4 + k])
        law = (-LIMIT_STIFFNESS * (q - math.degrees(r.upper)) if end > 0
               else LIMIT_STIFFNESS * (math.degrees(r.lower) - q)) - LIMIT_DAMPING * qd
        f = with_limit["limit_forces"][f"{j}_limit"]
        assert f == pytest.approx(law, rel=1e-12)
        assert np.sign(f) == -end  # restoring: pushed back into the range
        others = [v for n, v in with_limit["limit_forces"].items() if n != f"{j}_limit"]
        assert others == [0.0] * 3  # the other coordinates are inside their ranges
        dudot = np.array(with_limit["udot"]) - np.array(without["udot"])
        expected = np.linalg.solve(model.mass_matrix(x[:4]), np.eye(4)[k] * f)
        assert rel(dudot, expected) < TOL
        assert np.sign(dudot[k]) == -end


def test_limit_forces_are_zero_inside_the_ranges(oracle, limit_oracle):
    for k in range(N_POSTURES):
        assert set(limit_oracle.full[k]["limit_forces"].values()) == {0.0}
        assert limit_oracle.full[k]["udot"] == oracle.full[k]["udot"]


def test_limit_forces_are_not_read_back(model, tmp_path):
    """musclesim has no CoordinateLimitForce: the importer names them rather than drop them."""
    path = export_osim(model, tmp_path / "limits.osim", limit_forces=True)
    with pytest.raises(ModelFileError, match="CoordinateLimitForce"):
        ms.load_model(path)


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
    max_isometric_force, passive moments read from their forces: the doubled constants) and
    has the same dynamics."""
    back = ms.load_model(oracle.out / "resaved.osim")
    assert back.legs == 1
    assert np.array_equal(back.muscles.F0, model.legs * model.muscles.F0)
    pm = back.description.passive_moments
    assert pm.enabled and pm.constants["knee"] == ((-12.18, 33.94, 22.06, -11.33), (-2.4, 0.13))
    for x in full_states(model):
        q = x[:4]
        assert rel(back.mass_matrix(q), model.mass_matrix(q)) < 1e-12
        assert rel(back.moment_arms(q), model.moment_arms(q)) < 1e-12
        st = model.unpack(x)
        x_back = back.pack(st.q, st.qd, st.a, model.legs * st.F)
        assert rel(back.accelerations(x_back), model.accelerations(x)) < 1e-12


def test_cmj_outputs_include_the_opensim_files(shipped, tmp_path):
    """write_cmj_outputs writes jumper.osim, jump_coordinates.mot, jump_states.sto and
    moco_trajectory.sto (stand-in jump: the countermovement profile simulated to lift-off);
    OpenSim reads them."""
    from musclesim.tasks.cmj import build_problem, countermovement_profile
    from musclesim.tasks.cmj import report as cmj_report

    model = shipped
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
    assert t[-1] == traj.t[-1] == traj.events["liftoff"]  # the lift-off sample kept
    assert np.array_equal(t, traj.t[distinct_times(traj.t, traj.events)])
    assert np.min(np.diff(t)) > 1e-6
    assert np.max(np.abs(np.array(got["states_file"]["com"])[:, :2] - ours)) < 1e-6
    assert got["motion_file"]["labels"] == list(model.joint_names)
    moco = opensim_evaluate({"model": str(paths["osim_model"]),
                             "moco_trajectory": str(paths["moco_trajectory_sto"])})
    assert moco["moco_trajectory"]["compatible_with_model"] is True
    assert np.array(moco["moco_trajectory"]["states"]).shape[1] == model.nx


def test_cli_export_osim_limit_forces(tmp_path, capsys):
    from musclesim.cli import main

    out = tmp_path / "limits.osim"
    assert main(["export-osim", "--limit-forces", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    names = [f.get("name") for f in etree.parse(str(out)).iter("CoordinateLimitForce")]
    assert names == ["mtp_limit", "ankle_limit", "knee_limit", "hip_limit"]
    assert main(["export-osim", str(tmp_path / "plain.osim")]) == 0
    assert not list(etree.parse(str(tmp_path / "plain.osim")).iter("CoordinateLimitForce"))
