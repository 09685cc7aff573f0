"""musclesim.exchange.osim_contact (contact spheres on an OpenSim skeleton) against OpenSim 4.6.

In the OpenSim child (:mod:`musclesim.exchange.opensim_oracle`, ``sphere_contacts`` request),
gait10dof18musc.osim gets four ContactSpheres of radius 3 cm (heels on calcn_r/calcn_l, toes on
toes_r/toes_l), a ContactHalfSpace on ground at orientation (0, 0, -π/2) (outward normal +y,
the model's up: its gravity is -y) and one SmoothSphereHalfSpaceForce per sphere with
non-default parameters (two parameter sets); every other force (the muscles) is switched off.
The file OpenSim saves is read back by :func:`read_osim_contacts` and
:func:`read_osim_skeleton`.

At 6 states (joint angles random in moderate ranges, pelvis_ty set so that the lowest sphere
is 1-10 mm into the ground, the others in or out of contact; N(0, 0.5) speeds, the pelvis
moving forward at ~1 m/s so the spheres slip) OpenSim reports, and we compare:

- every sphere centre's position and velocity and its body's angular velocity in ground;
- every force's ``getRecordValues`` (force and torque on the sphere's body about its origin,
  on ground about the ground origin) against ours from the force F and contact point P;
- the generalised forces of the contact forces alone, in Simbody's mobilities: the system's
  rigid-body forces with the contact forces on minus off (``setAppliesForce`` in the state),
  mapped by ``multiplyBySystemJacobianTranspose``; by ``calcTreeEquivalentMobilityForces``
  minus the same call with zero body forces (it contains velocity terms); and as
  M (udot_on - udot_off). Projected to the independent coordinates (Pᵀ τ_u, P = ∂u/∂v_i as
  tests/test_osim_skeleton.py does), against τ_contact = Σ J_Pᵀ F.

Errors are max |x - ref| / max |ref| per state and quantity; asserted 1e-10 (measured values are
printed with ``-s``).
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from musclesim.errors import ModelFileError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_contact import (
    SphereContact,
    body_point_kinematics,
    read_osim_contacts,
    sphere_contact_forces,
    sphere_contact_forces_casadi,
)
from musclesim.exchange.osim_skeleton import OsimSkeleton, read_osim_skeleton
from musclesim.model.contact_sphere import ContactSphere, GroundPlane

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
MODEL = Path(__file__).resolve().parents[1] / "assets" / "opensim_models" / "gait10dof18musc.osim"
TOL = 1e-10
N_STATES = 6
RADIUS = 0.03

SPHERES = [  # name, body, centre in the body [m]
    ("heel_r", "calcn_r", (0.03, 0.01, -0.005)),
    ("toe_r", "toes_r", (0.03, -0.005, -0.01)),
    ("heel_l", "calcn_l", (0.03, 0.01, 0.005)),
    ("toe_l", "toes_l", (0.03, -0.005, 0.01)),
]
PARAMS_A = {"stiffness": 2e6, "dissipation": 1.5, "static_friction": 0.9,
            "dynamic_friction": 0.6, "viscous_friction": 0.3, "transition_velocity": 0.05,
            "constant_contact_force": 2e-5, "hertz_smoothing": 250.0,
            "hunt_crossley_smoothing": 40.0}
PARAMS_B = {"stiffness": 8e5, "dissipation": 0.8, "static_friction": 1.1,
            "dynamic_friction": 0.7, "viscous_friction": 0.05, "transition_velocity": 0.1,
            "constant_contact_force": 1e-6, "hertz_smoothing": 400.0,
            "hunt_crossley_smoothing": 60.0}
HALF_SPACE = {"name": "floor", "location": (0.0, 0.0, 0.0),
              "orientation": (0.0, 0.0, -math.pi / 2.0)}
PLANE = GroundPlane(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))
#: moderate joint-angle ranges of the random states [rad]
RANGES = {"pelvis_tilt": (-0.15, 0.15), "hip_flexion_r": (-0.4, 0.5),
          "knee_angle_r": (-0.8, 0.0), "ankle_angle_r": (-0.3, 0.3),
          "hip_flexion_l": (-0.4, 0.5), "knee_angle_l": (-0.8, 0.0),
          "ankle_angle_l": (-0.3, 0.3), "lumbar_extension": (-0.2, 0.2),
          "pelvis_tx": (-0.5, 0.5)}


def rel(x, ref) -> float:
    """max |x − ref| over max |ref|."""
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    assert x.shape == ref.shape, (x.shape, ref.shape)
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def own_contacts() -> list[SphereContact]:
    """The contacts as the test defines them (what the file should read back as)."""
    out = []
    for k, (name, body, loc) in enumerate(SPHERES):
        params = PARAMS_A if k % 2 == 0 else PARAMS_B
        sphere = ContactSphere(name=name, frame=body, location=loc, radius=RADIUS,
                               stribeck_smoothing=0.0, **params)
        out.append(SphereContact(f"contact_{name}", sphere, PLANE))
    return out


def lowest_height(sk: OsimSkeleton, qi: np.ndarray) -> float:
    """The lowest sphere centre's height above the plane (y)."""
    return min(float(body_point_kinematics(sk, qi, body, loc)[0][1])
               for _, body, loc in SPHERES)


def make_states(sk: OsimSkeleton, seed: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(q_i, v_i, indentation of the lowest sphere) per state (module doc)."""
    rng = np.random.default_rng(seed)
    names = sk.coordinate_names
    out = []
    for _ in range(N_STATES):
        qi = np.array([rng.uniform(*RANGES[c]) if c in RANGES else 0.0 for c in names])
        iy = names.index("pelvis_ty")
        qi[iy] = 0.0
        depth = rng.uniform(0.001, 0.01)
        qi[iy] = RADIUS - depth - lowest_height(sk, qi)  # pelvis_ty translates along y
        assert abs(RADIUS - lowest_height(sk, qi) - depth) < 1e-12
        vi = 0.5 * rng.normal(size=len(names))
        vi[names.index("pelvis_tx")] += 1.0
        out.append((qi, vi, depth))
    return out


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> dict:
    if not HAS_OPENSIM:
        pytest.skip("opensim is not installed")
    tmp = tmp_path_factory.mktemp("contact")
    saved = tmp / "gait10dof18musc_contact.osim"
    sk0 = read_osim_skeleton(MODEL)
    states = make_states(sk0, seed=2026)
    rows = []
    for qi, vi, _ in states:
        q, v = sk0.mobility_state(qi, vi)
        u = sk0.opensim_speed_matrix(q) @ v
        rows.append({"q": dict(zip(sk0.mobility_names, q.tolist(), strict=True)),
                     "u": dict(zip(sk0.mobility_names, u.tolist(), strict=True))})
    job = {
        "spheres": [{"name": n, "body": b, "location": list(loc), "radius": RADIUS}
                    for n, b, loc in SPHERES],
        "half_space": {k: (list(v) if isinstance(v, tuple) else v)
                       for k, v in HALF_SPACE.items()},
        "forces": [{"name": f"contact_{n}", "sphere": n,
                    "params": PARAMS_A if k % 2 == 0 else PARAMS_B}
                   for k, (n, _, _) in enumerate(SPHERES)],
        "save": str(saved), "states": rows}
    answer = opensim_evaluate({"model": str(MODEL), "sphere_contacts": job})["sphere_contacts"]
    sk = read_osim_skeleton(saved)
    return {"sk": sk, "states": states, "answer": answer, "saved": saved,
            "contacts": read_osim_contacts(saved),
            "u": [answer["u_index"][c] for c in sk.mobility_names]}


def _report(what: str, errors: list[float], tol: float = TOL) -> None:
    worst = max(errors)
    print(f"gait10dof18musc contact: {what} {worst:.1e}")
    assert worst <= tol, f"{what}: relative error {worst:.3g} > {tol:g}"


def test_read_contacts_from_the_saved_file(case):
    """The saved .osim reads back as the contacts the test defined (parameters exactly,
    locations and the plane to round-off of OpenSim's printing)."""
    got = case["contacts"]
    want = own_contacts()
    assert [c.name for c in got] == [c.name for c in want]
    for g, w in zip(got, want, strict=True):
        assert g.body == w.body and g.applies_force
        assert g.sphere.radius == w.sphere.radius
        for key in PARAMS_A:
            assert getattr(g.sphere, key) == getattr(w.sphere, key), key
        np.testing.assert_allclose(g.sphere.location, w.sphere.location, atol=1e-15)
        np.testing.assert_allclose(g.plane.normal, w.plane.normal, atol=1e-15)
        np.testing.assert_allclose(g.plane.point, w.plane.point, atol=1e-15)


def test_states_are_in_contact(case):
    """Every state has its lowest sphere 1-10 mm in the ground and a contact force above 1 N
    (a few N where that sphere separates fast, up to hundreds of N)."""
    for (qi, vi, depth), _row in zip(case["states"], case["answer"]["states"], strict=True):
        res = sphere_contact_forces(case["sk"], case["contacts"], qi, vi)
        delta = [c.sphere.indentation(x, plane=c.plane)
                 for c, x in zip(case["contacts"], res.centres, strict=True)]
        assert max(delta) == pytest.approx(depth, abs=1e-12)
        assert 0.001 <= max(delta) <= 0.01
        print(f"indentation {1e3 * max(delta):.1f} mm, largest force "
              f"{np.max(np.linalg.norm(res.forces, axis=1)):.3g} N")
        assert np.max(np.linalg.norm(res.forces, axis=1)) > 1.0


def test_sphere_kinematics(case):
    """Sphere centres, their velocities and their bodies' angular velocities in ground."""
    errs: dict[str, list[float]] = {"centre": [], "velocity": [], "omega": []}
    for (qi, vi, _), row in zip(case["states"], case["answer"]["states"], strict=True):
        res = sphere_contact_forces(case["sk"], case["contacts"], qi, vi)
        for key, mine in (("centre", res.centres), ("velocity", res.velocities),
                          ("omega", res.omegas)):
            theirs = np.array([row["spheres"][c.sphere.name][key] for c in case["contacts"]])
            errs[key].append(rel(mine, theirs))
    for key, e in errs.items():
        _report(key, e)


def test_record_values(case):
    """Every force's twelve record values (force, torque about the body origin; ground's)."""
    assert case["answer"]["labels"][:3] == [f"contact_heel_r.Sphere.force.{a}" for a in "XYZ"]
    errs = []
    for (qi, vi, _), row in zip(case["states"], case["answer"]["states"], strict=True):
        res = sphere_contact_forces(case["sk"], case["contacts"], qi, vi)
        mine, theirs = [], []
        for k, c in enumerate(case["contacts"]):
            F, P = res.forces[k], res.points[k]
            origin = np.asarray(row["spheres"][c.sphere.name]["origin"])
            mine.append(np.concatenate([F, np.cross(P - origin, F), -F, np.cross(P, -F)]))
            theirs.append(row["record"][c.name])
        errs.append(rel(mine, theirs))
    _report("record values", errs)


@pytest.mark.parametrize("which", ["jacobian_transpose", "tree_equivalent", "mass_udot"])
def test_generalised_forces(case, which):
    """τ_contact = Σ J_Pᵀ F in the independent coordinates against OpenSim's, three ways."""
    sk = case["sk"]
    errs = []
    for (qi, vi, _), row in zip(case["states"], case["answer"]["states"], strict=True):
        q, _ = sk.mobility_state(qi, vi)
        T = sk.opensim_speed_matrix(q)
        G = np.asarray(sk.coupled().coupling_jacobian(qi), float)[sk.mobility_index()]
        tau_u = np.array(row[which])[case["u"]]
        theirs = (T @ G).T @ tau_u
        mine = sphere_contact_forces(sk, case["contacts"], qi, vi).tau
        errs.append(rel(mine, theirs))
    _report(f"generalised forces ({which})", errs)


def test_contact_point_jacobian_form(case):
    """J_cᵀ F + J_wᵀ ((P - c) × F) equals J_Pᵀ F with J_P the point Jacobian at P."""
    sk = case["sk"]
    cm = sk.coupled()
    for qi, vi, _ in case["states"]:
        res = sphere_contact_forces(sk, case["contacts"], qi, vi)
        scale = float(np.max(np.abs(res.taus)))
        for k, c in enumerate(case["contacts"]):
            R, p = (np.asarray(x, float) for x in cm.frame_placement(qi, c.body))
            local = R.T @ (res.points[k] - p)
            JP = np.asarray(cm.point_jacobian(qi, c.body, local), float)
            np.testing.assert_allclose(res.taus[k], JP.T @ res.forces[k], rtol=0.0,
                                       atol=1e-13 * scale)


def test_casadi_equals_numpy(case):
    """The casadi forces and tau (an SX Function of (q_i, v_i)) equal the numpy ones."""
    import casadi as ca

    sk = case["sk"]
    n = sk.coupled().nv
    q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
    forces, tau = sphere_contact_forces_casadi(sk, case["contacts"], q, v)
    fn = ca.Function("contact", [q, v], [forces, tau])
    for qi, vi, _ in case["states"]:
        res = sphere_contact_forces(sk, case["contacts"], qi, vi)
        F, T = (np.asarray(x, float) for x in fn(qi, vi))
        assert rel(F, res.forces) < 1e-13
        assert rel(T.ravel(), res.tau) < 1e-13


@pytest.mark.parametrize(("old", "new", "problem"), [
    ("<socket_frame>/ground</socket_frame>", "<socket_frame>/bodyset/pelvis</socket_frame>",
     "fixed to body 'pelvis'"),
    ("<socket_frame>/bodyset/calcn_r</socket_frame>", "<socket_frame>/ground</socket_frame>",
     "fixed to ground"),
    ("<socket_half_space>/contactgeometryset/floor</socket_half_space>",
     "<socket_half_space>/contactgeometryset/heel_l</socket_half_space>", "ContactSphere"),
])
def test_unsupported_contacts_raise(case, tmp_path, old, new, problem):
    """A half space on a moving body, a sphere on ground, a sphere as the half space."""
    text = Path(case["saved"]).read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "edited.osim"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(ModelFileError, match=problem):
        read_osim_contacts(path)
