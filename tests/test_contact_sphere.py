"""The contact sphere law (musclesim.model.contact_sphere) against OpenSim 4.6 and by analysis.

1. OpenSim oracle: in a child process (the ``opensim`` and ``casadi`` wheels cannot share one;
   see musclesim.exchange.opensim_oracle), OpenSim builds a body on a FreeJoint carrying a
   ContactSphere off its origin, a ContactHalfSpace on ground and a SmoothSphereHalfSpaceForce
   with non-default parameters, sets random states (indentation -2 cm to +1 cm, so out of
   contact too; normal and tangential velocities up to +-2 m/s; spinning up to 5 rad/s) and
   reports ``getRecordValues`` after ``realizeDynamics``: force and torque on the sphere's body
   (about its origin) and on ground (about the ground origin). musclesim's force and contact
   point give all twelve (the two moments fix the line of action, and with spin the contact
   point also sets the slip). Three set-ups: the default plane z = 0 (+z up), a tilted and
   offset plane, and OpenSim's default constants with c = 0; 45 states. Measured, with
   OpenSim's exact min(r, 1) at every state and with the default soft min at those with
   |r - 1| > 0.25: at most 4.4e-14 of the state's largest record value wherever the force
   exceeds 1 mN (max abs 2.3e-12 N, on 7e2 N; 8 states separating fast have F = 0 exactly
   in both, the Hunt-Crossley tanh being -1 in double precision); where a tanh switch is
   nearly off (out of contact, or separating fast: forces of 7e-15 to 8e-5 N) both codes
   compute 1 + tanh(x) with cancellation, and the errors (up to 1.3e-6 relative, 6e-16 N
   absolute) are ~1e-17 of the force being switched. Near r = 1 the soft min is within its
   bound w log 2.
2. Derivatives: the casadi jacobian of the CA version against central differences of the
   numpy version, also across the three switches (contact, Hunt-Crossley, Stribeck); the slope
   across r = 1 is continuous with the soft min and jumps by the analysed amount without.
3. Physics: vanishing force out of contact, the classical Hertz force, Hunt-Crossley's factor,
   friction against the slip and below (mu_s + mu_v v_s) f_n, numpy = casadi.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from musclesim.model.backend import CA, NP, smooth_casadi
from musclesim.model.contact_sphere import GROUND, ContactSphere, GroundPlane

OSIM_TOL = 1e-10  # relative to the largest record value of a state; measured ~1e-16
HALF_PI = math.pi / 2.0

# Non-default parameters (OpenSim property names) of the three OpenSim set-ups.
PARAMS_HC = {"stiffness": 2e6, "dissipation": 1.5, "static_friction": 0.9,
             "dynamic_friction": 0.6, "viscous_friction": 0.3, "transition_velocity": 0.05,
             "constant_contact_force": 2e-5, "hertz_smoothing": 250.0,
             "hunt_crossley_smoothing": 40.0}
PARAMS_TILTED = {"stiffness": 5e5, "dissipation": 0.8, "static_friction": 1.1,
                 "dynamic_friction": 0.7, "viscous_friction": 0.05,
                 "transition_velocity": 0.1, "constant_contact_force": 1e-6,
                 "hertz_smoothing": 400.0, "hunt_crossley_smoothing": 60.0}
PARAMS_ELASTIC = {"stiffness": 1e6, "static_friction": 0.8, "dynamic_friction": 0.5}
RADIUS = {"hc": 0.03, "tilted": 0.045, "elastic": 0.02}
LOCATION = (0.1, -0.02, -0.05)  # the sphere's centre in the body [m]
TILTED_LOCATION = (0.1, -0.2, 0.05)  # the tilted half-space's origin in ground [m]
TILTED_ORIENTATION = (0.2, HALF_PI - 0.3, 0.1)  # its body-fixed XYZ angles [rad]
KINK_EPS = (-0.2, -0.05, -0.01, -1e-3, 0.0, 1e-3, 0.01, 0.05, 0.2)  # r - 1 at the kink states

# The child: stdlib and opensim only. Reads a JSON request on stdin, prints one JSON line.
_CHILD = r'''
import json, sys
import opensim as osim

PARAMS = ("stiffness", "dissipation", "static_friction", "dynamic_friction",
          "viscous_friction", "transition_velocity", "constant_contact_force",
          "hertz_smoothing", "hunt_crossley_smoothing")


def vec(v, n=3):
    return [float(v.get(i)) for i in range(n)]


def run(cfg):
    model = osim.Model()
    model.setGravity(osim.Vec3(0.0, 0.0, -9.81))
    body = osim.Body("ball", 2.0, osim.Vec3(0.0), osim.Inertia(0.01, 0.02, 0.03))
    model.addBody(body)
    joint = osim.FreeJoint("free", model.getGround(), body)
    model.addJoint(joint)
    sphere = osim.ContactSphere(cfg["radius"], osim.Vec3(*cfg["location"]), body, "sphere")
    model.addContactGeometry(sphere)
    floor = osim.ContactHalfSpace(osim.Vec3(*cfg["plane_location"]),
                                  osim.Vec3(*cfg["plane_orientation"]), model.getGround(),
                                  "floor")
    model.addContactGeometry(floor)
    force = osim.SmoothSphereHalfSpaceForce("contact", sphere, floor)
    for key, value in cfg["params"].items():
        getattr(force, "set_" + key)(value)
    model.addForce(force)
    state = model.initSystem()
    coords = [joint.get_coordinates(i) for i in range(6)]  # rx, ry, rz, tx, ty, tz
    xform = floor.getTransform()
    rot = xform.R()
    frame, loc = sphere.getFrame(), sphere.get_location()
    rows = []
    for case in cfg["cases"]:
        for i in range(6):
            coords[i].setValue(state, (case["rotation"] + [0.0, 0.0, 0.0])[i], False)
            coords[i].setSpeedValue(state, 0.0)
        model.realizePosition(state)
        c0 = frame.findStationLocationInGround(state, loc)
        for i in range(3):  # translate the body so that the centre is where asked
            coords[3 + i].setValue(state, case["centre"][i] - c0.get(i), False)
            coords[i].setSpeedValue(state, case["rotation_speeds"][i])
        model.realizeVelocity(state)
        v0 = frame.findStationVelocityInGround(state, loc)
        for i in range(3):  # and its velocity
            coords[3 + i].setSpeedValue(state, case["velocity"][i] - v0.get(i))
        model.realizeDynamics(state)
        values = force.getRecordValues(state)
        rows.append({"record": [values.get(i) for i in range(values.getSize())],
                     "centre": vec(frame.findStationLocationInGround(state, loc)),
                     "velocity": vec(frame.findStationVelocityInGround(state, loc)),
                     "omega": vec(body.getAngularVelocityInGround(state)),
                     "origin": vec(body.getPositionInGround(state))})
    labels = force.getRecordLabels()
    return {"labels": [labels.get(i) for i in range(labels.getSize())],
            "half_space_x": [rot.get(i, 0) for i in range(3)], "half_space_p": vec(xform.p()),
            "radius": sphere.getRadius(), "rows": rows}


def main():
    request = json.loads(sys.stdin.read())
    osim.Logger.removeFileSink()
    osim.Logger.setLevelString("warn")
    fresh = osim.SmoothSphereHalfSpaceForce()
    defaults = {key: getattr(fresh, "get_" + key)() for key in PARAMS}
    out = {"version": osim.GetVersion(), "defaults": defaults,
           "configs": {name: run(cfg) for name, cfg in request["configs"].items()}}
    print(json.dumps(out))


main()
'''


def euler_xyz(angles) -> np.ndarray:
    """Body-fixed X-Y-Z rotation matrix (OpenSim's ContactGeometry orientation)."""
    a, b, c = angles
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return rx @ ry @ rz


def sphere_of(config: str, **extra) -> ContactSphere:
    params = {"hc": PARAMS_HC, "tilted": PARAMS_TILTED, "elastic": PARAMS_ELASTIC}[config]
    return ContactSphere("ball_sphere", "ball", LOCATION, RADIUS[config], **{**params, **extra})


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def random_cases(rng, n_cases: int, radius: float, p0, n, *, spin: float) -> list[dict]:
    """Centres at indentations in [-2 cm, 1 cm] (the first three: -2 cm, 0, 1 cm), centre
    velocities with normal and tangential components in [-2, 2] m/s, random orientations."""
    t1, t2 = tangent_basis(np.asarray(n))
    cases = []
    for i in range(n_cases):
        delta = (-0.02, 0.0, 0.01)[i] if i < 3 else rng.uniform(-0.02, 0.01)
        a, b = rng.uniform(-0.5, 0.5, 2)
        centre = np.asarray(p0) + (radius - delta) * np.asarray(n) + a * t1 + b * t2
        vn, va, vb = rng.uniform(-2.0, 2.0, 3)
        cases.append({"rotation": list(rng.uniform(-math.pi, math.pi, 3)),
                      "centre": list(centre),
                      "rotation_speeds": list(rng.uniform(-spin, spin, 3)),
                      "velocity": list(vn * np.asarray(n) + va * t1 + vb * t2)})
    return cases


def kink_cases(sphere: ContactSphere) -> list[dict]:
    """In contact (5 mm), no spin, slip speeds v_s = v_tr (1 + eps) around the Stribeck kink."""
    cases = []
    for j, eps in enumerate(KINK_EPS):
        v_s = sphere.transition_velocity * (1.0 + eps)
        speed = math.sqrt(v_s**2 - sphere.constant_contact_force)
        angle = 0.7 * j
        centre = [0.05 * j, -0.1, sphere.radius - 0.005]
        cases.append({"rotation": [0.1 * j, -0.2, 0.3], "centre": centre,
                      "rotation_speeds": [0.0, 0.0, 0.0],
                      "velocity": [speed * math.cos(angle), speed * math.sin(angle), -0.1]})
    return cases


def slip_ratio(sphere: ContactSphere, row: dict, plane: GroundPlane) -> float:
    """r = v_s / v_tr at an OpenSim state (for choosing which states test which claim)."""
    n = np.asarray(plane.normal)
    c, v, w = (np.asarray(row[k]) for k in ("centre", "velocity", "omega"))
    _, point = sphere.force(c, v, w, plane=plane)
    vp = v + np.cross(w, point - c)
    vt = vp - (vp @ n) * n
    return math.sqrt(vt @ vt + sphere.constant_contact_force) / sphere.transition_velocity


def untailed_scale(sphere: ContactSphere, centre, velocity, omega, plane: GroundPlane) -> float:
    """The force the tanh switches multiply, f_H0 (1 + 3/2 c |delta_dot|) (1 + mu_s + mu_v v_s)
    with f_H0 = (4/3) k sqrt(R k) (delta^2 + c_f)^(3/4): where a switch is nearly off, the
    force is the difference 1 + tanh(x) of order-one numbers times this, so its round-off
    error (OpenSim's as ours) is ~1e-16 of it, not of the (tiny) force."""
    n = np.asarray(plane.normal)
    c, v, w = (np.asarray(x, dtype=float) for x in (centre, velocity, omega))
    _, point = sphere.force(c, v, w, plane=plane)
    vp = v + np.cross(w, point - c)
    vt = vp - (vp @ n) * n
    v_s = math.sqrt(vt @ vt + sphere.constant_contact_force)
    delta = sphere.indentation(c, plane=plane)
    k = 0.5 * sphere.stiffness ** (2.0 / 3.0)
    smoothed = (delta**2 + sphere.constant_contact_force) ** 0.75
    f_h0 = (4.0 / 3.0) * k * math.sqrt(sphere.radius * k) * smoothed
    return (f_h0 * (1.0 + 1.5 * sphere.dissipation * abs(vp @ n))
            * (1.0 + sphere.static_friction + sphere.viscous_friction * v_s))


def record_of(sphere: ContactSphere, row: dict, plane: GroundPlane) -> np.ndarray:
    """musclesim's twelve record values at an OpenSim state."""
    force, point = sphere.force(row["centre"], row["velocity"], row["omega"], plane=plane)
    torque_body = np.cross(point - np.asarray(row["origin"]), force)
    torque_ground = np.cross(point, -force)
    return np.concatenate([force, torque_body, -force, torque_ground])


def rel_err(mine: np.ndarray, theirs: np.ndarray) -> tuple[float, float]:
    """(max abs error, that over max |theirs|); 0 when both are 0 (a fast separation, where
    the Hunt-Crossley switch's tanh is -1 in double precision)."""
    err = float(np.max(np.abs(mine - theirs)))
    scale = float(np.max(np.abs(theirs)))
    return err, (err / scale if scale > 0.0 else (0.0 if err == 0.0 else math.inf))


@pytest.fixture(scope="module")
def opensim_answer() -> dict:
    if importlib.util.find_spec("opensim") is None:
        pytest.skip("the OpenSim oracle needs the opensim package (pip install 'opensim>=4.6')")
    probe = subprocess.run([sys.executable, "-c", "import opensim"], capture_output=True,
                           text=True, timeout=120, check=False)
    if probe.returncode != 0:
        pytest.skip("opensim is not importable in a child Python: "
                    + probe.stderr.strip()[-500:])
    rng = np.random.default_rng(20250320)
    hc = sphere_of("hc")
    tilted_n = -euler_xyz(TILTED_ORIENTATION)[:, 0]  # OpenSim: the solid is +x of the frame
    configs = {
        "hc": {"radius": RADIUS["hc"], "location": LOCATION, "params": PARAMS_HC,
               "plane_location": [0.0, 0.0, 0.0], "plane_orientation": [0.0, HALF_PI, 0.0],
               "cases": random_cases(rng, 20, RADIUS["hc"], (0, 0, 0), (0, 0, 1), spin=5.0)
               + kink_cases(hc)},
        "tilted": {"radius": RADIUS["tilted"], "location": LOCATION, "params": PARAMS_TILTED,
                   "plane_location": TILTED_LOCATION, "plane_orientation": TILTED_ORIENTATION,
                   "cases": random_cases(rng, 10, RADIUS["tilted"], TILTED_LOCATION, tilted_n,
                                         spin=5.0)},
        "elastic": {"radius": RADIUS["elastic"], "location": LOCATION,
                    "params": PARAMS_ELASTIC, "plane_location": [0.0, 0.0, 0.0],
                    "plane_orientation": [0.0, HALF_PI, 0.0],
                    "cases": random_cases(rng, 6, RADIUS["elastic"], (0, 0, 0), (0, 0, 1),
                                          spin=5.0)},
    }
    proc = subprocess.run([sys.executable, "-c", _CHILD], input=json.dumps({"configs": configs}),
                          capture_output=True, text=True, timeout=300, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"the OpenSim child failed:\n{proc.stderr.strip()[-4000:]}")
    answer = json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])
    answer["request"] = configs
    return answer


def plane_of(config: dict) -> GroundPlane:
    """The ground plane of an OpenSim half-space: its origin and minus its frame's x axis."""
    return GroundPlane(config["half_space_p"], -np.asarray(config["half_space_x"]))


# --- 1. OpenSim 4.6 -------------------------------------------------------------------------

def test_defaults_are_opensims(opensim_answer):
    sphere = ContactSphere("s", "b", (0, 0, 0), 0.01)
    for key, value in opensim_answer["defaults"].items():
        assert getattr(sphere, key) == value, key


def test_opensim_states_are_as_asked(opensim_answer):
    """The child put the centres where asked (so the indentations span [-2, 1] cm) and the
    labels are the sphere's then the half space's force and torque."""
    for name, config in opensim_answer["configs"].items():
        assert config["labels"][:3] == [f"contact.Sphere.force.{a}" for a in "XYZ"]
        assert config["labels"][9:] == [f"contact.HalfSpace.torque.{a}" for a in "XYZ"]
        assert config["radius"] == RADIUS[name]
        for row, case in zip(config["rows"], opensim_answer["request"][name]["cases"],
                             strict=True):
            np.testing.assert_allclose(row["centre"], case["centre"], rtol=0, atol=1e-12)
            np.testing.assert_allclose(row["velocity"], case["velocity"], rtol=0, atol=1e-12)
    tilted = opensim_answer["configs"]["tilted"]
    np.testing.assert_allclose(plane_of(tilted).normal, -euler_xyz(TILTED_ORIENTATION)[:, 0],
                               atol=1e-15)
    depth = [sphere_of(n).indentation(r["centre"], plane=plane_of(c))
             for n, c in opensim_answer["configs"].items() for r in c["rows"]]
    assert min(depth) == pytest.approx(-0.02) and max(depth) == pytest.approx(0.01)
    assert sum(d < 0 for d in depth) >= 10  # out of contact too


@pytest.mark.parametrize("name", ["hc", "tilted", "elastic"])
@pytest.mark.parametrize("smoothing", ["exact", "default"])
def test_force_against_opensim(opensim_answer, name, smoothing):
    """All twelve record values, every state; the default soft min(r, 1) only where it
    equals the exact one to round-off (|r - 1| > 0.25; near r = 1: the next test).

    Within 1e-10 of the state's largest record value, or, where a tanh switch is nearly off
    (forces of 1e-15 to 1e-4 N here), within 1e-15 of the force it switches
    (:func:`untailed_scale`, times the lever arms): measured 2e-15 of it at most."""
    config = opensim_answer["configs"][name]
    extra = {"stribeck_smoothing": 0.0} if smoothing == "exact" else {}
    sphere = sphere_of(name, **extra)
    plane = GROUND if name != "tilted" else plane_of(config)  # z = 0: musclesim's default
    worst_abs = worst_rel = worst_big = worst_tail = 0.0
    checked = 0
    for row in config["rows"]:
        if smoothing == "default" and abs(slip_ratio(sphere, row, plane) - 1.0) < 0.25:
            continue
        theirs = np.asarray(row["record"])
        err, rel = rel_err(record_of(sphere, row, plane), theirs)
        _, point = sphere.force(row["centre"], row["velocity"], row["omega"], plane=plane)
        lever = 1.0 + np.linalg.norm(point - np.asarray(row["origin"])) + np.linalg.norm(point)
        tail = untailed_scale(sphere, row["centre"], row["velocity"], row["omega"], plane)
        assert err <= OSIM_TOL * np.max(np.abs(theirs)) + 1e-15 * tail * lever, (row, err)
        worst_abs, worst_rel = max(worst_abs, err), max(worst_rel, rel)
        worst_tail = max(worst_tail, err / (tail * lever))
        if np.max(np.abs(theirs[:3])) > 1e-3:
            worst_big = max(worst_big, rel)
        checked += 1
    assert checked >= 6 if name == "elastic" else checked >= 10
    print(f"{name} {smoothing}: {checked} states, max abs {worst_abs:.1e} N or N m, max rel "
          f"{worst_rel:.1e} (states with |F| > 1 mN: {worst_big:.1e}), "
          f"max err / switched force {worst_tail:.1e}")


def test_soft_min_near_the_kink_within_its_bound(opensim_answer):
    """Near r = 1 the soft min lies below OpenSim's min(r, 1) by at most w log 2, so the
    friction force by at most w log 2 (mu_d + 2 (mu_s - mu_d)/(1 + r^2)) f_n."""
    config = opensim_answer["configs"]["hc"]
    sphere = sphere_of("hc")
    rows = config["rows"][-len(KINK_EPS):]
    n = np.array(GROUND.normal)
    deviations = []
    for row, eps in zip(rows, KINK_EPS, strict=True):
        r = slip_ratio(sphere, row, GROUND)
        assert r == pytest.approx(1.0 + eps, abs=1e-9)
        force, _ = sphere.force(row["centre"], row["velocity"], row["omega"])
        theirs = np.asarray(row["record"][:3])
        f_n = float(theirs @ n)
        mu_s, mu_d = sphere.static_friction, sphere.dynamic_friction
        gap = sphere.stribeck_smoothing * math.log1p(math.exp(-abs(1.0 - r)
                                                               / sphere.stribeck_smoothing))
        bound = gap * (mu_d + 2.0 * (mu_s - mu_d) / (1.0 + r * r)) * f_n
        dev = float(np.linalg.norm(force - theirs))
        assert dev <= bound * (1.0 + 1e-6) + 1e-12 * f_n, (eps, dev, bound)
        assert float(force @ n) == pytest.approx(f_n, rel=1e-14)  # the normal force is exact
        deviations.append(dev / f_n)
    assert max(deviations) > 1e-3  # at r = 1 the soft min is visible: w log 2 mu_s ~ 6e-3


# --- 2. derivatives --------------------------------------------------------------------------

def casadi_force(sphere: ContactSphere, plane: GroundPlane = GROUND, xp=CA):
    """ca.Function (c, v, omega) -> (F, P, d[F; P]/d[c; v; omega])."""
    c, v, w = (ca.SX.sym(s, 3) for s in ("c", "v", "w"))
    force, point = sphere.force(c, v, w, plane=plane, xp=xp)
    out = ca.vertcat(force, point)
    return ca.Function("contact", [c, v, w],
                       [force, point, ca.jacobian(out, ca.vertcat(c, v, w))])


def numpy_fd(sphere: ContactSphere, x: np.ndarray, plane: GroundPlane, h: float) -> np.ndarray:
    def f(y):
        force, point = sphere.force(y[:3], y[3:6], y[6:], plane=plane)
        return np.concatenate([force, point])

    cols = []
    for j in range(9):
        e = np.zeros(9)
        e[j] = h
        cols.append((f(x + e) - f(x - e)) / (2.0 * h))
    return np.stack(cols, axis=1)


def fd_states(sphere: ContactSphere, rng) -> list[np.ndarray]:
    """Random states (-2 to 1 cm, +-2 m/s, +-5 rad/s) and states on the three switches:
    delta = 0, delta_dot = -2/(3c), r = 1 (+-0.2 w, inside the soft min's width)."""
    states = []
    for _ in range(12):
        delta = rng.uniform(-0.02, 0.01)
        c = np.array([*rng.uniform(-0.5, 0.5, 2), sphere.radius - delta])
        states.append(np.concatenate([c, rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)]))
    R, vtr, cf = sphere.radius, sphere.transition_velocity, sphere.constant_contact_force
    states.append(np.array([0.1, 0.2, R, 0.3, -0.2, 0.1, 1.0, 2.0, -1.0]))  # delta = 0
    if sphere.dissipation > 0:  # the Hunt-Crossley switch
        states.append(np.array([0.0, 0.0, R - 0.004, 0.5, 0.1,
                                2.0 / (3.0 * sphere.dissipation), 0.0, 0.0, 0.0]))
    for eps in (-0.2, 0.0, 0.2):  # the Stribeck switch, no spin
        speed = math.sqrt((vtr * (1.0 + eps * sphere.stribeck_smoothing)) ** 2 - cf)
        states.append(np.array([0.0, 0.0, R - 0.005, 0.6 * speed, 0.8 * speed, -0.05,
                                0.0, 0.0, 0.0]))
    return states


@pytest.mark.parametrize("name", ["hc", "tilted"])
def test_casadi_jacobian_equals_central_differences(name):
    plane = GROUND if name == "hc" else GroundPlane(TILTED_LOCATION,
                                                    -euler_xyz(TILTED_ORIENTATION)[:, 0])
    sphere = sphere_of(name)
    fun = casadi_force(sphere, plane)
    rng = np.random.default_rng(7)
    if name == "tilted":  # rotate the states' frame with the plane
        rot = euler_xyz(TILTED_ORIENTATION) @ np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]])
        assert np.allclose(rot[:, 2], plane.normal)
    else:
        rot = np.eye(3)
    worst = 0.0
    for s in fd_states(sphere, rng):
        x = np.concatenate([rot @ s[:3] + np.asarray(plane.point) * (name == "tilted"),
                            rot @ s[3:6], rot @ s[6:]])
        jac = np.asarray(fun(x[:3], x[3:6], x[6:])[2])
        fd = numpy_fd(sphere, x, plane, h=1e-7)
        scale = np.max(np.abs(jac), axis=0) + 1e-9  # per column: each input's own scale
        err = float(np.max(np.abs(jac - fd) / scale))
        assert err < 1e-5, (s, err)
        worst = max(worst, err)
    print(f"{name}: max |J - FD| / column scale = {worst:.1e}")


def tangential_slope(sphere: ContactSphere, r: float) -> float:
    """d|F_t|/d|v_t| (casadi, exact) at slip ratio r, 5 mm deep, at rest in the normal."""
    fun = casadi_force(sphere)
    speed = math.sqrt((sphere.transition_velocity * r) ** 2 - sphere.constant_contact_force)
    jac = np.asarray(fun([0, 0, sphere.radius - 0.005], [speed, 0, 0], [0, 0, 0])[2])
    return float(-jac[0, 3])  # F_x = -|F_t| for slip along +x


def test_stribeck_slope_continuous_only_with_the_soft_min():
    """OpenSim's min(r, 1) makes the slope of mu in r jump by mu_s at r = 1 (left mu_d,
    right -(mu_s - mu_d)), so d|F_t|/d|v_t| jumps by f_n mu_s (|v_t|/v_s)^2 / v_tr there;
    the soft min removes the jump."""
    eps = 1e-7
    exact = sphere_of("hc", stribeck_smoothing=0.0, viscous_friction=0.0)
    smooth = sphere_of("hc", viscous_friction=0.0)
    R, vtr, cf = exact.radius, exact.transition_velocity, exact.constant_contact_force
    f_n = float(exact.force([0, 0, R - 0.005], [vtr, 0, 0])[0][2])
    ratio_sq = (vtr**2 - cf) / vtr**2
    expected_jump = f_n * exact.static_friction * ratio_sq / vtr
    jump = tangential_slope(exact, 1.0 - eps) - tangential_slope(exact, 1.0 + eps)
    assert jump == pytest.approx(expected_jump, rel=1e-4)
    smooth_jump = tangential_slope(smooth, 1.0 - eps) - tangential_slope(smooth, 1.0 + eps)
    assert abs(smooth_jump) < 1e-4 * expected_jump


# --- 3. physics ------------------------------------------------------------------------------

def test_force_vanishes_out_of_contact():
    """Only the tanh tail of the Hertz switch is left out of contact: 5e-3 N at -2 cm for
    E = 1e6 N/m^2, R = 3 cm, approaching at 0.5 m/s (against 3e2 N at +1 cm), and it falls
    off as exp(2 b_d delta)."""
    sphere = ContactSphere("s", "b", (0, 0, 0), 0.03, stiffness=1e6, dissipation=2.0,
                           static_friction=0.8, dynamic_friction=0.8, viscous_friction=0.5)
    v = [0.3, -0.2, -0.5]
    far = [float(np.linalg.norm(sphere.force([0, 0, 0.03 - d], v)[0]))
           for d in (-0.02, -0.05, -0.1)]
    deep = float(np.linalg.norm(sphere.force([0, 0, 0.02], v)[0]))
    assert far[0] < 1e-2 and far[0] < 5e-5 * deep
    assert far[1] < 1e-9 and far[2] < 1e-25
    # at the surface, at rest: half the c_f-smoothed Hertz force, (4/3) E/2^1.5 sqrt(R) c_f^0.75/2
    touch = sphere.force([0, 0, 0.03], [0, 0, 0])[0]
    expected = (4 / 3) * 1e6 / 2**1.5 * math.sqrt(0.03) * 1e-5**0.75 / 2
    np.testing.assert_allclose(touch, [0, 0, expected], rtol=1e-13, atol=1e-18)


def test_hertz_and_hunt_crossley():
    """With c_f -> 0 and far from the switches the normal force is the Hertz force of a
    sphere on a flat, (4/3) E* sqrt(R) delta^1.5 with E* = E / 2^1.5 (Simbody's two equal
    materials), times Hunt-Crossley's 1 + (3/2) c delta_dot; it rises with indentation."""
    sphere = ContactSphere("s", "b", (0, 0, 0), 0.04, stiffness=3e6, dissipation=1.2,
                           constant_contact_force=1e-16, hertz_smoothing=1e4)
    for delta in (0.002, 0.01, 0.03):
        for delta_dot in (-0.3, 0.0, 0.8):
            force, _ = sphere.force([0.1, 0.2, 0.04 - delta], [0.0, 0.0, -delta_dot])
            hertz = (4 / 3) * 3e6 / 2**1.5 * math.sqrt(0.04) * delta**1.5
            assert force[2] == pytest.approx(hertz * (1 + 1.5 * 1.2 * delta_dot), rel=1e-9)
    # Rising with indentation, in and out of contact, for c_f b_d^2 >= ~0.4 (module doc):
    # OpenSim's defaults (0.9) and the OpenSim test's constants (1.25).
    grid = np.linspace(-0.03, 0.02, 2001)
    for sphere in (ContactSphere("s", "b", (0, 0, 0), 0.04, stiffness=3e6, dissipation=1.2),
                   sphere_of("hc")):
        for vz in (0.0, -0.5):  # at rest and approaching at 0.5 m/s
            centres = np.stack([np.zeros_like(grid), np.zeros_like(grid),
                                sphere.radius - grid], axis=-1)
            vel = np.broadcast_to([0.0, 0.0, vz], centres.shape)
            f_n = sphere.force(centres, vel)[0][:, 2]
            assert np.all(np.diff(f_n) > 0.0) and np.all(f_n > 0.0)


def test_hunt_crossley_switch_pull():
    """Past delta_dot = -2/(3c) the switch leaves a pull of at most 0.2088 c/b_v of the
    Hertz force (module doc): the tanh switch is smooth, not one-sided."""
    for c_hc, b_v in ((2.0, 50.0), (1.5, 40.0)):
        sphere = ContactSphere("s", "b", (0, 0, 0), 0.03, stiffness=1e6, dissipation=c_hc,
                               hunt_crossley_smoothing=b_v)
        delta_dot = np.linspace(-2.0, 0.0, 200001)
        centres = np.tile([0.0, 0.0, 0.02], (delta_dot.size, 1))
        vel = np.zeros_like(centres)
        vel[:, 2] = -delta_dot
        f_n = sphere.force(centres, vel)[0][:, 2]
        f_hertz = sphere.force([0.0, 0.0, 0.02], [0.0, 0.0, 0.0])[0][2]
        assert f_n.min() / f_hertz == pytest.approx(-0.20885 * c_hc / b_v, rel=1e-3)
        assert f_n[-1] == f_hertz and np.all(f_n[delta_dot > -2 / (3 * c_hc)] > 0)


def test_contact_point():
    """Halfway between the sphere's lowest point and the plane, under the centre."""
    sphere = sphere_of("tilted")
    plane = GroundPlane(TILTED_LOCATION, -euler_xyz(TILTED_ORIENTATION)[:, 0])
    n = np.asarray(plane.normal)
    c = np.asarray(TILTED_LOCATION) + 0.04 * n + np.array([0.1, 0.2, -0.05])
    delta = sphere.indentation(c, plane=plane)
    _, point = sphere.force(c, [0, 0, 0], plane=plane)
    assert (point - np.asarray(plane.point)) @ n == pytest.approx(-delta / 2, abs=1e-15)
    np.testing.assert_allclose(np.cross(point - c, n), 0.0, atol=1e-15)


def test_friction_opposes_slip_and_is_bounded():
    rng = np.random.default_rng(11)
    for viscous in (0.3, 0.0):
        sphere = sphere_of("hc", viscous_friction=viscous)
        n = 5000
        delta = rng.uniform(-0.02, 0.01, n)
        centres = np.stack([*rng.uniform(-1, 1, (2, n)), sphere.radius - delta], axis=-1)
        v = rng.uniform(-2, 2, (n, 3)) * np.logspace(-3, 0, n)[:, None]  # slow slips too
        force, point = sphere.force(centres, v)
        f_n = force[:, 2]
        f_t = force[:, :2]
        slip = v[:, :2]
        v_s = np.sqrt(np.sum(slip**2, axis=1) + sphere.constant_contact_force)
        cross = f_t[:, 0] * slip[:, 1] - f_t[:, 1] * slip[:, 0]
        on = f_n > 0
        assert on.sum() > n // 4
        assert np.all(np.sum(f_t * slip, axis=1)[on] < 0)  # against the slip
        np.testing.assert_allclose(cross, 0.0, atol=1e-12 * np.max(np.abs(force)))
        mag = np.linalg.norm(f_t, axis=1)
        bound = (sphere.static_friction + viscous * v_s) * np.abs(f_n)
        assert np.all(mag <= bound * (1 + 1e-12))
        # at large slip mu -> mu_d + mu_v v_s from above, by 2 (mu_s - mu_d) / (1 + r^2)
        fast = on & (v_s > 10 * sphere.transition_velocity)
        assert fast.sum() > 100
        mu = mag[fast] / f_n[fast] * v_s[fast] / np.linalg.norm(slip[fast], axis=1)
        excess = mu - (sphere.dynamic_friction + viscous * v_s[fast])
        r = v_s[fast] / sphere.transition_velocity
        expected = 2 * (sphere.static_friction - sphere.dynamic_friction) / (1 + r**2)
        np.testing.assert_allclose(excess, expected, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("smoothing", [0.0, 0.01])
def test_numpy_equals_casadi(smoothing):
    sphere = sphere_of("hc", stribeck_smoothing=smoothing)
    plane = GroundPlane(TILTED_LOCATION, -euler_xyz(TILTED_ORIENTATION)[:, 0])
    fun_sx = casadi_force(sphere, plane)
    fun_smooth = casadi_force(sphere, plane, xp=smooth_casadi(1.0))
    c, v, w = (ca.MX.sym(s, 3) for s in "cvw")
    fun_mx = ca.Function("mx", [c, v, w], list(sphere.force(c, v, w, plane=plane, xp=CA)))
    rng = np.random.default_rng(3)
    cs = np.asarray(plane.point) + rng.uniform(-0.05, 0.05, (30, 3))
    vs, ws = rng.uniform(-2, 2, (30, 3)), rng.uniform(-5, 5, (30, 3))
    force_np, point_np = sphere.force(cs, vs, ws, plane=plane, xp=NP)  # one batch call
    tail = [untailed_scale(sphere, cs[i], vs[i], ws[i], plane) for i in range(30)]
    for i in range(30):
        ref = sphere.force(cs[i], vs[i], ws[i], plane=plane)
        np.testing.assert_array_equal(ref[0], force_np[i])
        for fun in (fun_sx, fun_smooth, fun_mx):
            out = fun(cs[i], vs[i], ws[i])
            tol = 1e-14 * np.max(np.abs(force_np[i])) + 1e-15 * tail[i]  # untailed_scale
            assert np.max(np.abs(np.asarray(out[0]).ravel() - force_np[i])) <= tol
            np.testing.assert_allclose(np.asarray(out[1]).ravel(), point_np[i], rtol=0,
                                       atol=1e-15)
    # list inputs, omega omitted = no spin
    assert np.array_equal(sphere.force(list(cs[0]), list(vs[0]))[0],
                          sphere.force(cs[0], vs[0], np.zeros(3))[0])


def test_bad_parameters_raise():
    ok = ContactSphere("s", "b", [0, 0, 0.01], 0.02)
    assert ok.location == (0.0, 0.0, 0.01)
    for bad in ({"radius": 0.0}, {"stiffness": -1.0}, {"dissipation": -0.1},
                {"transition_velocity": 0.0}, {"constant_contact_force": 0.0},
                {"hertz_smoothing": math.inf}, {"stribeck_smoothing": 1e-4},
                {"static_friction": math.nan}, {"location": (0, 0)}, {"frame": ""}):
        with pytest.raises(ValueError):
            dataclasses.replace(ok, **bad)
    with pytest.raises(ValueError):
        GroundPlane(normal=(0, 0, 0))
    assert GroundPlane(normal=(0, 0, 2)).normal == (0.0, 0.0, 1.0)
