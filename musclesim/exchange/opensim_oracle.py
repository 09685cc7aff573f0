"""Evaluate an OpenSim model file in OpenSim itself, in a separate Python process.

Why a separate process: the PyPI wheels of ``opensim`` (4.6) and ``casadi`` (3.8) each bundle a
``libcasadi.so.3.7`` built differently, and whichever is loaded first breaks the other
(``import opensim`` after ``import casadi`` fails with an undefined casadi symbol in
``libosimMoco.so``, and the reverse in ``casadi/_casadi.so``). musclesim needs casadi (compiled
simulation, optimisation), so OpenSim runs in a child process that imports no casadi:
:func:`opensim_evaluate` sends a JSON request to this file run as a script (``python
opensim_oracle.py``; stdlib and ``opensim`` only) and returns its JSON answer.

Request (all optional but ``model``)::

    {"model": "jumper.osim",
     "states": [[...], ...],          # musclesim state vectors (q, qdot, a, F_T per leg)
     "joints": [...], "muscles": [...], "F0": [...],   # names and per-leg F0 for "states"
     "states_file": "jump_states.sto", "motion_file": "jump_coordinates.mot",
     "resave": "copy.osim",           # Model.printToXML (OpenSim drops XML comments)
     "moco_trajectory": "traj.sto",   # a states-and-controls file for opensim.MocoTrajectory
     "inverse_dynamics": {"coordinates": "q.mot", "output": "id.sto"},  # InverseDynamicsTool
     "log_level": "warn",             # OpenSim console log level (no opensim.log is written)
     "skeleton": {"states": [{"q": {coordinate: value}, "u": {coordinate: speed}}, ...]},
     "paths": {"states": [{coordinate: value}, ...], "coordinates": [...]},
     "jumper_hunt_crossley": {"states": [{"q": {...}, "u": {...}}, ...]},  # the file's own
     "jumper_system_derivatives": {"ignore_tendon_compliance": true, "muscles": false,
                 "states": [{"q": {...}, "u": {...}, "activations": {...},
                             "excitations": {...}}]},   # the file's forces as written
     "muscle_equilibrium": {"states": [{coordinate: value}, ...], "activations": [0.05, 0.6],
                 "variant": {"fiber_damping": 0.0, "ignore_tendon_compliance": true}},
     "sphere_contacts": {"spheres": [...], "half_space": {...}, "forces": [...],
                         "save": "with_contact.osim", "states": [{"q": {...}, "u": {...}}]},
     "system_derivatives": {"ignore_tendon_compliance": true,
                 "spheres": [...], "half_space": {...}, "forces": [...],   # optional
                 "coordinate_actuators": [{"name": ..., "coordinate": ..., "optimal_force": ...}],
                 "states": [{"q": {...}, "u": {...}, "activations": {...},
                             "excitations": {...}, "controls": {...},
                             "fiber_lengths": {...}}]}}   # fibre lengths: compliant only
     "degroote_system": {"save": "dg.osim", "properties": {"*": {...}, muscle: {...}},
                 "variants": [{"ignore_tendon_compliance": true, "spheres": ..., "states": [
                     {"q": ..., "u": ..., "activations": ..., "excitations": ...,
                      "controls": ..., "normalized_tendon_forces": {...}}]}],
                 "equilibrium": {"states": [{coordinate: value}], "activations": [...]},
                 "curves": {"lengths": [...], "tendon_lengths": [...],
                            "tendon_forces": [...]}}

Answer: the model's state-variable names, coordinates (range, default, clamped, and the value
``Coordinate.setValue`` leaves of one 0.5 past each range end with constraints enforced),
muscles (properties), gravity, total mass, the ExpressionBasedCoordinateForces (``heel_force``:
the one named ``heel_spring``; ``coordinate_forces``: all), the CoordinateLimitForces and the
markers; per state: mass matrix ``M`` (``calcM``), ``gravity`` (generalized gravity forces as
musclesim's g(q) = −applied), ``com``, muscle ``lengths`` and ``moment_arms``
(``computeMomentArm``), ``heel`` (the heel spring's value), ``coordinate_forces`` and
``limit_forces`` (each force's value: ``calcExpressionForce``, ``calcLimitForce``) and ``udot``
(accelerations); for ``states_file`` the times, COM and coordinate values of
``StatesTrajectory.createFromStatesTable``; for ``motion_file`` the columns of
``TableProcessor.processAndConvertToRadians``; for ``moco_trajectory`` what
``MocoTrajectory(path)`` reads (counts, names, times, states and controls, the header its own
``write`` gives it, beside the file as ``<stem>.rewritten.sto``), whether it is
compatible with a ``MocoProblem`` on the model (``isCompatible``) and the times and COM of its
``exportToStatesTrajectory(model)``; for ``inverse_dynamics`` the times OpenSim's
``InverseDynamicsTool`` printed (muscles excluded, no filter). Coordinate values of
``states`` are set without clamping (``setValue(s, q, False)``), so a state may lie past a
range end.

For ``skeleton`` (the multibody tree of any model, by coordinate name; :func:`_skeleton`; every
force of the ForceSet switched off, in a copy of the model, unless ``"forces": true``): the
coordinate names, each coordinate's index in Simbody's mobility vector u (``u_index``), the body
names, the total mass, and per state (coordinate values and speeds set without enforcing the
constraints, so a state should satisfy them): the mobility-space mass matrix ``M``
(``calcM``, u order), ``tree_forces`` = -``calcTreeEquivalentMobilityForces`` of the gravity
body forces at the state (the tree's h(q, u)), ``gravity`` the same at zero speeds (g(q)),
``com``, each body's origin (``getPositionInGround``), rotation and spatial velocity
(``getVelocityInGround``: angular, then the origin's linear velocity) in ground and its
acceleration at zero udot (``calcBodyAccelerationFromUDot``: the velocity terms), the accelerations
of every coordinate after ``realizeAcceleration`` (constraints enforced: ``udot`` by name) and
the largest position and velocity constraint errors of the state (``qerr``, ``uerr``).

For ``paths`` (every muscle's path, :func:`_paths`; coordinate values set without clamping or
enforcing constraints, then ``realizePosition``): the muscle names and classes, and per state
each muscle's ``getLength`` and ``getGeometryPath().getLength``, the names of the points of
its current path (``getCurrentPath``: the active ones), and ``computeMomentArm(state,
coordinate)`` for each coordinate named in ``coordinates`` (default: all), by name.

For ``muscle_equilibrium`` (every muscle's static equilibrium, :func:`_muscles`, answered as
``muscles_equilibrium``; in a copy of the model whose muscles get ``variant``'s
``ignore_tendon_compliance`` and, Millard's, ``fiber_damping`` when given): per muscle its
class, ``getMinimumFiberLength``, ``getMinimumActivation`` and, for Millard2012EquilibriumMuscle,
the fibre damping in use and its active-force-length curve's minimum value after OpenSim's
adjustments; then for every state (coordinate values set without clamping, all speeds zero) and
every activation a of ``activations``: every muscle's ``setActivation(a)``,
``Model.equilibrateMuscles``, ``realizeDynamics``, and per muscle ``getFiberLength``,
``getPennationAngle``, ``getTendonLength``, ``getTendonForce``, ``getActuation``,
``getActiveForceLengthMultiplier``, ``getPassiveForceMultiplier``, ``getFiberVelocity`` and
``getActivation`` (or ``error``: OpenSim's message when it cannot equilibrate).

For ``sphere_contacts`` (contact spheres added to a copy of the model, :func:`_sphere_contacts`):
per state each SmoothSphereHalfSpaceForce's record values, the spheres' kinematics and the
generalised forces of the contact forces in Simbody's mobilities.

For ``jumper_hunt_crossley`` (the model file's own HuntCrossleyForces,
:func:`_jumper_hunt_crossley`): the coordinates' Simbody u slots (``u_index``), each force's
record labels, and per state (coordinate values and speeds set without enforcing constraints)
each HuntCrossleyForce's ``getRecordValues`` after ``realizeDynamics`` (per geometry: the force
and then the torque about its body's origin, in ground, that the force puts on that body) and
the generalised forces of all of them in the u order: M (udot_on - udot_off) with every
HuntCrossleyForce on and off (``setAppliesForce`` in the state; every other force stays as the
file has it), ``mass_udot``.

For ``jumper_system_derivatives`` (:func:`_jumper_system_derivatives`; the right-hand side
with the file's own forces as written, nothing added): in a copy of the model whose muscles
get ``ignore_tendon_compliance`` when it is given (OpenSim 4.6's Thelen2003Muscle refuses
true) and, with ``"muscles": false``, no muscles (removed from the ForceSet, their states
with them), per state (set as ``system_derivatives`` sets it) ``udot`` (every coordinate's
``getAccelerationValue``), each CoordinateLimitForce's ``calcLimitForce``,
``getRecordValues`` (force, potential energy) and ``getPowerDissipation``, each
HuntCrossleyForce's ``getRecordValues``, the derivative of the ``dissipatedEnergy`` state of
each CoordinateLimitForce that has one, and per force class (``CoordinateLimitForce``,
``HuntCrossleyForce``) the generalised forces of its forces in Simbody's u order, M
(udot_on - udot_off) with them on (as the file has them) and off in the state
(``mass_udot``; ``switched`` names them: not the limit forces with
``compute_dissipation_energy``, which OpenSim 4.6 cannot evaluate switched off); with the
coordinates' motion types (``getMotionType``), u slots (``u_index``) and the state-variable
names.

For ``system_derivatives`` (the whole right-hand side, :func:`_system_derivatives`; in a copy of
the model whose muscles get ``ignore_tendon_compliance`` (default true), with the contacts of
``sphere_contacts``' form (same keys, shared helper :func:`_add_sphere_contacts`) and
CoordinateActuators added): per state and controls (activations, excitations, actuator controls
set, ``realizeAcceleration``) every coordinate's acceleration, every state variable's
derivative, per muscle its activation and excitation as OpenSim reads them, activation rate,
length, lengthening speed, fibre length, pennation, fibre velocity, tendon and fibre force and
force multipliers, per actuator its control and actuation, and the contact forces' record
values.

For ``degroote_system`` (:func:`_degroote_system`): the model's muscles replaced by
DeGrooteFregly2016Muscles (``DeGrooteFregly2016Muscle::replaceMuscles``, what Moco's
``ModOpReplaceMusclesWithDeGrooteFregly2016`` calls), given the ``properties`` (``set_<name>``;
``"*"`` for every muscle, then a muscle's own), printed to ``save`` and read back from it
(``"replace": false``: the model's own DeGrooteFregly2016Muscles, as they are); the
answer has every property of each muscle (``properties``: its ``get_<name>`` value, or the
printed text where that is not a number, flag or string), the curves of
each muscle at the given points (``calcActiveForceLengthMultiplier``,
``calcPassiveForceMultiplier``, ``calcTendonForceMultiplier``,
``calcTendonForceLengthInverseCurve``), per ``variants`` entry (a copy of the saved model with
every muscle's ``ignore_tendon_compliance`` set, the contacts and CoordinateActuators of
``system_derivatives``' form added) and state (set as ``system_derivatives`` does, the
``normalized_tendon_forces`` by ``setNormalizedTendonForce``) the same quantities as
``system_derivatives`` plus each muscle's ``getNormalizedTendonForce``, its derivative
(compliant), ``getFiberForceAlongTendon`` and ``getPassiveFiberDampingForce``; and for
``equilibrium`` (a copy with compliant tendons, speeds zero) per state and activation each
muscle's ``computeInitialFiberEquilibrium`` (``getNormalizedTendonForce``,
``getFiberLength``, ``getTendonForce``, ``getPennationAngle``, or its ``error``). OpenSim 4.6
keeps the activation time constants and smoothing of the first DeGrooteFregly2016Muscle it
evaluates in the process for all of them (function-level statics), so a request should give
every muscle the same ones.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any


def opensim_evaluate(request: dict[str, Any], *, python: str | None = None,
                     timeout: float = 600.0) -> dict[str, Any]:
    """Run :func:`evaluate` on ``request`` in a child Python (default: this interpreter).

    Raises RuntimeError with the child's error output if it fails (e.g. opensim is not
    installed in that interpreter).
    """
    proc = subprocess.run([python or sys.executable, str(Path(__file__).resolve())],
                          input=json.dumps(request), capture_output=True, text=True,
                          timeout=timeout, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"the OpenSim process failed (status {proc.returncode}):\n"
                           f"{proc.stderr.strip()[-4000:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"the OpenSim process gave no answer:\n{proc.stdout[-2000:]}")
    return json.loads(lines[-1])


def _vec(v, n: int) -> list[float]:
    return [float(v.get(i)) for i in range(n)]


def evaluate(request: dict[str, Any]) -> dict[str, Any]:
    """Evaluate ``request`` with the ``opensim`` package (see the module doc)."""
    import opensim as osim

    osim.Logger.removeFileSink()  # else OpenSim writes opensim.log into the working directory
    osim.Logger.setLevelString(str(request.get("log_level", "warn")))
    om = osim.Model(str(request["model"]))
    s = om.initSystem()
    coords = om.getCoordinateSet()
    nc = coords.getSize()
    probe = osim.State(s)
    clamp_probe = []
    for i in range(nc):
        c = coords.get(i)
        ends = []
        for v in (c.getRangeMin() - 0.5, c.getRangeMax() + 0.5):
            c.setValue(probe, v, True)
            ends.append(c.getValue(probe))
        clamp_probe.append(ends)
    out: dict[str, Any] = {
        "state_variables": [om.getStateVariableNames().get(i)
                            for i in range(om.getNumStateVariables())],
        "coordinates": [{"name": coords.get(i).getName(),
                         "range": [coords.get(i).getRangeMin(), coords.get(i).getRangeMax()],
                         "default": coords.get(i).getDefaultValue(),
                         "clamped": bool(coords.get(i).getDefaultClamped()),
                         "set_past_range_ends": clamp_probe[i]} for i in range(nc)],
        "gravity": _vec(om.getGravity(), 3),
        "total_mass": om.getTotalMass(s),
        "muscles": [],
        "markers": {},
    }
    muscles = om.getMuscles()
    for i in range(muscles.getSize()):
        m = osim.DeGrooteFregly2016Muscle.safeDownCast(muscles.get(i))
        if m is None:
            continue
        out["muscles"].append({
            "name": m.getName(), "max_isometric_force": m.get_max_isometric_force(),
            "optimal_fiber_length": m.get_optimal_fiber_length(),
            "tendon_slack_length": m.get_tendon_slack_length(),
            "pennation_angle_at_optimal": m.get_pennation_angle_at_optimal(),
            "max_contraction_velocity": m.get_max_contraction_velocity(),
            "tendon_strain_at_one_norm_force": m.get_tendon_strain_at_one_norm_force(),
            "default_activation": m.get_default_activation(),
            "default_normalized_tendon_force": m.get_default_normalized_tendon_force()})
    heel = None
    expression_forces, limit_forces = [], []
    out["coordinate_forces"], out["limit_forces"] = {}, {}
    forces = om.getForceSet()
    for i in range(forces.getSize()):
        f = osim.ExpressionBasedCoordinateForce.safeDownCast(forces.get(i))
        if f is not None:
            expression_forces.append(f)
            out["coordinate_forces"][f.getName()] = {"coordinate": f.get_coordinate(),
                                                     "expression": f.get_expression()}
            if heel is None or f.getName() == "heel_spring":
                heel = f
                out["heel_force"] = {"name": f.getName(), "coordinate": f.get_coordinate(),
                                     "expression": f.get_expression()}
        lf = osim.CoordinateLimitForce.safeDownCast(forces.get(i))
        if lf is not None:
            limit_forces.append(lf)
            out["limit_forces"][lf.getName()] = {
                "coordinate": lf.get_coordinate(), "upper_limit": lf.get_upper_limit(),
                "lower_limit": lf.get_lower_limit(), "upper_stiffness": lf.get_upper_stiffness(),
                "lower_stiffness": lf.get_lower_stiffness(), "damping": lf.get_damping(),
                "transition": lf.get_transition(), "applies_force": lf.get_appliesForce()}
    markers = om.getMarkerSet()
    for i in range(markers.getSize()):
        mk = markers.get(i)
        out["markers"][mk.getName()] = {"frame": mk.getParentFrameName(),
                                        "location": _vec(mk.get_location(), 3)}

    if request.get("states"):
        joints, names, F0 = request["joints"], request["muscles"], request["F0"]
        nq, nm = len(joints), len(names)
        cs = [coords.get(j) for j in joints]
        ms = [muscles.get(n) for n in names]
        matter = om.getMatterSubsystem()  # of the system initSystem() built above
        rows = []
        for x in request["states"]:
            for k, c in enumerate(cs):
                c.setValue(s, x[k], False)
                c.setSpeedValue(s, x[nq + k])
            for k, m in enumerate(ms):
                dg = osim.DeGrooteFregly2016Muscle.safeDownCast(m)
                dg.setActivation(s, x[2 * nq + k])
                dg.setNormalizedTendonForce(s, x[2 * nq + nm + k] / F0[k])
            om.realizeAcceleration(s)
            M = osim.Matrix()
            matter.calcM(s, M)
            mob = osim.Vector()
            matter.calcTreeEquivalentMobilityForces(s, om.getGravityBodyForces(s), mob)
            rows.append({
                "M": [[M.get(i, j) for j in range(nq)] for i in range(nq)],
                "gravity": [-mob.get(i) for i in range(nq)],
                "com": _vec(om.calcMassCenterPosition(s), 3),
                "lengths": [m.getLength(s) for m in ms],
                "moment_arms": [[m.computeMomentArm(s, c) for c in cs] for m in ms],
                "heel": None if heel is None else heel.calcExpressionForce(s),
                "coordinate_forces": {f.getName(): f.calcExpressionForce(s)
                                      for f in expression_forces},
                "limit_forces": {f.getName(): f.calcLimitForce(s) for f in limit_forces},
                "udot": [s.getUDot().get(i) for i in range(nq)]})
        out["at_states"] = rows

    if request.get("skeleton"):
        out["skeleton"] = _skeleton(osim, om, osim.State(s), request["skeleton"])

    if request.get("paths"):
        out["paths"] = _paths(osim, om, osim.State(s), request["paths"])

    if request.get("sphere_contacts"):  # a unique key: contact spheres added to a copy
        out["sphere_contacts"] = _sphere_contacts(osim, om, request["sphere_contacts"])

    if request.get("jumper_hunt_crossley"):  # the file's HuntCrossleyForces, as they are
        out["jumper_hunt_crossley"] = _jumper_hunt_crossley(osim, om, osim.State(s),
                                                            request["jumper_hunt_crossley"])

    if request.get("jumper_system_derivatives"):  # the file's forces kept, nothing added
        out["jumper_system_derivatives"] = _jumper_system_derivatives(
            osim, om, request["jumper_system_derivatives"])

    if request.get("system_derivatives"):  # a unique key: a copy with rigid tendons etc.
        out["system_derivatives"] = _system_derivatives(osim, om, request["system_derivatives"])

    if request.get("degroote_system"):  # a unique key: the muscles replaced, saved, read back
        out["degroote_system"] = _degroote_system(osim, om, request["degroote_system"])

    if request.get("muscle_equilibrium"):  # not "muscles": the states request's muscle names
        out["muscles_equilibrium"] = _muscles(osim, om, request["muscle_equilibrium"])

    if request.get("states_file"):
        table = osim.TimeSeriesTable(str(request["states_file"]))
        traj = osim.StatesTrajectory.createFromStatesTable(om, table)
        t, com, q = [], [], []
        for i in range(traj.getSize()):
            s = traj.get(i)
            om.realizePosition(s)
            t.append(s.getTime())
            com.append(_vec(om.calcMassCenterPosition(s), 3))
            q.append([coords.get(k).getValue(s) for k in range(nc)])
        out["states_file"] = {"t": t, "com": com, "q": q,
                              "labels": list(table.getColumnLabels())}

    if request.get("motion_file"):
        table = osim.TableProcessor(str(request["motion_file"])).processAndConvertToRadians(om)
        labels = list(table.getColumnLabels())
        out["motion_file"] = {
            "labels": labels,
            "t": list(table.getIndependentColumn()),
            "columns": {lab: [float(v) for v in table.getDependentColumn(lab).to_numpy()]
                        for lab in labels}}

    if request.get("inverse_dynamics"):
        out["inverse_dynamics"] = _inverse_dynamics(osim, str(request["model"]),
                                                    request["inverse_dynamics"])

    if request.get("moco_trajectory"):
        out["moco_trajectory"] = _moco_trajectory(osim, om, str(request["moco_trajectory"]))

    if request.get("resave"):
        om.printToXML(str(request["resave"]))
        out["resave"] = str(request["resave"])
    return out


def _skeleton(osim, om, s, job: dict[str, Any]) -> dict[str, Any]:
    """The multibody quantities of the ``skeleton`` request (module doc) at ``job["states"]``."""
    if not job.get("forces", False):  # the skeleton alone: no muscle, spring, contact force
        om = osim.Model(om)
        forces = om.updForceSet()
        for i in range(forces.getSize()):
            forces.get(i).set_appliesForce(False)
        s = om.initSystem()
    coords = om.getCoordinateSet()
    cs = [coords.get(i) for i in range(coords.getSize())]
    names = [c.getName() for c in cs]
    nu = s.getNU()
    matter = om.getMatterSubsystem()
    u_index = _u_indices(osim, s, cs)  # the slot of u a coordinate's speed is
    bodies = om.getBodySet()
    bs = [bodies.get(i) for i in range(bodies.getSize())]

    def tree_forces(state) -> list[float]:
        mob = osim.Vector()
        matter.calcTreeEquivalentMobilityForces(state, om.getGravityBodyForces(state), mob)
        return [-mob.get(i) for i in range(nu)]

    def worst(v) -> float:
        return max([abs(v.get(i)) for i in range(v.size())], default=0.0)

    rows = []
    for st in job.get("states", []):
        _set_coordinates(cs, s, st)
        om.realizeAcceleration(s)
        M = osim.Matrix()
        matter.calcM(s, M)
        rest = osim.State(s)
        rest.setU(osim.Vector(nu, 0.0))
        om.realizeAcceleration(rest)
        bias = osim.VectorOfSpatialVec()  # body accelerations at zero udot: velocity terms
        matter.calcBodyAccelerationFromUDot(s, osim.Vector(nu, 0.0), bias)
        rotations = {}
        for b in bs:
            R = b.getTransformInGround(s).R().asMat33()
            rotations[b.getName()] = [[R.get(i, j) for j in range(3)] for i in range(3)]
        rows.append({
            "q": {c.getName(): c.getValue(s) for c in cs},
            "u": {c.getName(): c.getSpeedValue(s) for c in cs},
            "M": [[M.get(i, j) for j in range(nu)] for i in range(nu)],
            "tree_forces": tree_forces(s),
            "gravity": tree_forces(rest),
            "com": _vec(om.calcMassCenterPosition(s), 3),
            "origins": {b.getName(): _vec(b.getPositionInGround(s), 3) for b in bs},
            "rotations": rotations,
            "velocities": {b.getName(): [_vec(V.get(0), 3), _vec(V.get(1), 3)]
                           for b in bs for V in [b.getVelocityInGround(s)]},
            "bias_accelerations": {b.getName(): [_vec(A.get(0), 3), _vec(A.get(1), 3)]
                                   for b in bs
                                   for A in [bias.get(int(b.getMobilizedBodyIndex()))]},
            "udot": {c.getName(): c.getAccelerationValue(s) for c in cs},
            "qerr": worst(s.getQErr()), "uerr": worst(s.getUErr())})
    return {"coordinates": names, "u_index": u_index, "bodies": [b.getName() for b in bs],
            "nu": nu, "total_mass": om.getTotalMass(s), "states": rows}


def _paths(osim, om, s, job: dict[str, Any]) -> dict[str, Any]:
    """Muscle path lengths, current points and moment arms (module doc) at ``job["states"]``."""
    coords = om.getCoordinateSet()
    cs = [coords.get(i) for i in range(coords.getSize())]
    wanted = job.get("coordinates") or [c.getName() for c in cs]
    by_name = {c.getName(): c for c in cs}
    muscles = om.getMuscles()
    ms = [muscles.get(i) for i in range(muscles.getSize())]
    rows = []
    for st in job.get("states", []):
        for c in cs:
            if c.getName() in st:
                c.setValue(s, float(st[c.getName()]), False)
        om.realizePosition(s)
        lengths, path_lengths, points, arms = {}, {}, {}, {}
        for m in ms:
            gp = m.getGeometryPath()
            lengths[m.getName()] = m.getLength(s)
            path_lengths[m.getName()] = gp.getLength(s)
            current = gp.getCurrentPath(s)
            points[m.getName()] = [current.get(i).getName() for i in range(current.getSize())]
            arms[m.getName()] = {n: m.computeMomentArm(s, by_name[n]) for n in wanted}
        rows.append({"q": {c.getName(): c.getValue(s) for c in cs}, "lengths": lengths,
                     "path_lengths": path_lengths, "points": points, "moment_arms": arms})
    return {"muscles": [m.getName() for m in ms],
            "classes": [m.getConcreteClassName() for m in ms], "states": rows}


def _muscles(osim, om, job: dict[str, Any]) -> dict[str, Any]:
    """Every muscle's static equilibrium (module doc) at ``job["states"]`` x ``activations``."""
    variant = job.get("variant") or {}
    om = osim.Model(om)  # a copy: the variant changes its muscles' properties
    for i in range(om.getMuscles().getSize()):
        m = om.updMuscles().get(i)
        if "ignore_tendon_compliance" in variant:
            m.set_ignore_tendon_compliance(bool(variant["ignore_tendon_compliance"]))
        mm = osim.Millard2012EquilibriumMuscle.safeDownCast(m)
        if mm is not None and "fiber_damping" in variant:
            mm.set_fiber_damping(float(variant["fiber_damping"]))
    s = om.initSystem()
    coords = om.getCoordinateSet()
    cs = [coords.get(i) for i in range(coords.getSize())]
    muscles = om.getMuscles()
    ms = [muscles.get(i) for i in range(muscles.getSize())]
    info = []
    for m in ms:
        entry: dict[str, Any] = {"name": m.getName(), "class": m.getConcreteClassName(),
                                 "ignore_tendon_compliance": bool(
                                     m.get_ignore_tendon_compliance())}
        for cls in (osim.Millard2012EquilibriumMuscle, osim.Thelen2003Muscle):
            d = cls.safeDownCast(m)
            if d is not None:
                entry["minimum_fiber_length"] = d.getMinimumFiberLength()
                entry["minimum_activation"] = d.getMinimumActivation()
        mm = osim.Millard2012EquilibriumMuscle.safeDownCast(m)
        if mm is not None:
            entry["fiber_damping"] = mm.getFiberDamping()
            entry["use_fiber_damping"] = bool(mm.getUseFiberDamping())
            entry["active_minimum_value"] = mm.getActiveForceLengthCurve().getMinValue()
        info.append(entry)
    rows = []
    for st in job.get("states", []):
        for a in job.get("activations", [0.5]):
            for c in cs:
                if c.getName() in st:
                    c.setValue(s, float(st[c.getName()]), False)
                c.setSpeedValue(s, 0.0)
            for m in ms:
                m.setActivation(s, float(a))
            row: dict[str, Any] = {"activation": float(a)}
            try:
                om.equilibrateMuscles(s)
                om.realizeDynamics(s)
            except Exception as exc:  # OpenSim's MuscleCannotEquilibrate and the like
                row["error"] = str(exc)[-2000:]
                rows.append(row)
                continue
            out: dict[str, dict[str, float]] = {}
            for m in ms:
                out[m.getName()] = {
                    "length": m.getLength(s), "fiber_length": m.getFiberLength(s),
                    "pennation_angle": m.getPennationAngle(s),
                    "tendon_length": m.getTendonLength(s),
                    "tendon_force": m.getTendonForce(s), "actuation": m.getActuation(s),
                    "active_force_length": m.getActiveForceLengthMultiplier(s),
                    "passive_force": m.getPassiveForceMultiplier(s),
                    "fiber_velocity": m.getFiberVelocity(s),
                    "activation": m.getActivation(s)}
            row["muscles"] = out
            rows.append(row)
    return {"muscles": info, "states": rows}


def _sphere_contacts(osim, om, job: dict[str, Any]) -> dict[str, Any]:
    """The ``sphere_contacts`` request: in a copy of the model with every force switched off,
    add ContactSpheres (``job["spheres"]``: name, body, location, radius), one ContactHalfSpace
    on ground (``job["half_space"]``: name, location, orientation) and one
    SmoothSphereHalfSpaceForce per sphere (``job["forces"]``: name, sphere, params); save it to
    ``job["save"]``; per state (``{"q": {coordinate: value}, "u": {coordinate: speed}}``, set
    without enforcing constraints): each force's ``getRecordValues`` after realizeDynamics,
    each sphere centre's position and velocity in ground and its body's angular velocity (and
    the body's origin); the generalised forces of the contact forces alone, in Simbody's u
    order (``u_index`` by coordinate): M (udot_on - udot_off) (``mass_udot``; accelerations
    with the contact forces on and off by ``setAppliesForce`` in the state), and the body
    forces the record values give (force and torque about the sphere body's origin; the
    Python wrapping has no ``MultibodySystem.getRigidBodyForces``) mapped by
    ``multiplyBySystemJacobianTranspose`` (``jacobian_transpose``) and by
    ``calcTreeEquivalentMobilityForces`` minus the same call with zero body forces (it holds
    velocity terms; ``tree_equivalent``)."""
    om = osim.Model(om)
    forces = om.updForceSet()
    for i in range(forces.getSize()):
        forces.get(i).set_appliesForce(False)
    spheres = _add_sphere_contacts(osim, om, job)
    s = om.initSystem()
    if job.get("save"):
        om.printToXML(str(job["save"]))
    contact = _contact_forces(osim, om, job)
    coords = om.getCoordinateSet()
    cs = [coords.get(i) for i in range(coords.getSize())]
    nu = s.getNU()
    matter = om.getMatterSubsystem()
    u_index = _u_indices(osim, s, cs)
    bodies = om.getBodySet()
    nb = 1 + max(int(bodies.get(i).getMobilizedBodyIndex()) for i in range(bodies.getSize()))

    def zero_forces():
        return osim.VectorOfSpatialVec(nb, osim.SpatialVec(osim.Vec3(0.0), osim.Vec3(0.0)))

    def udot(state, on: bool) -> list[float]:
        for f in contact:
            f.setAppliesForce(state, on)
        om.realizeAcceleration(state)
        return [state.getUDot().get(i) for i in range(nu)]

    rows = []
    for st in job.get("states", []):
        _set_coordinates(cs, s, st)
        udot_off = udot(s, False)
        udot_on = udot(s, True)
        om.realizeDynamics(s)
        record = {}
        diff = zero_forces()  # the contact forces' body forces, from their record values
        for f, fj in zip(contact, job["forces"], strict=True):
            v = f.getRecordValues(s)
            values = [v.get(i) for i in range(v.size())]
            record[f.getName()] = values
            b = int(spheres[fj["sphere"]].getFrame().getMobilizedBodyIndex())
            old = diff.get(b)
            diff.set(b, osim.SpatialVec(
                osim.Vec3(*[old.get(0).get(i) + values[3 + i] for i in range(3)]),
                osim.Vec3(*[old.get(1).get(i) + values[i] for i in range(3)])))
        jt = osim.Vector()
        matter.multiplyBySystemJacobianTranspose(s, diff, jt)
        tree, zero = osim.Vector(), osim.Vector()
        matter.calcTreeEquivalentMobilityForces(s, diff, tree)
        matter.calcTreeEquivalentMobilityForces(s, zero_forces(), zero)
        M = osim.Matrix()
        matter.calcM(s, M)
        du = [udot_on[i] - udot_off[i] for i in range(nu)]
        geometry = {}
        for name, g in spheres.items():
            frame, loc = g.getFrame(), g.get_location()
            body = osim.PhysicalFrame.safeDownCast(frame)
            geometry[name] = {
                "centre": _vec(frame.findStationLocationInGround(s, loc), 3),
                "velocity": _vec(frame.findStationVelocityInGround(s, loc), 3),
                "omega": _vec(body.getAngularVelocityInGround(s), 3),
                "origin": _vec(body.getPositionInGround(s), 3)}
        rows.append({
            "record": record, "spheres": geometry,
            "jacobian_transpose": [jt.get(i) for i in range(nu)],
            "tree_equivalent": [tree.get(i) - zero.get(i) for i in range(nu)],
            "mass_udot": [sum(M.get(i, j) * du[j] for j in range(nu)) for i in range(nu)]})
    labels = contact[0].getRecordLabels() if contact else None
    return {"u_index": u_index, "nu": nu,
            "labels": [] if labels is None else [labels.get(i) for i in range(labels.size())],
            "states": rows}


def _jumper_hunt_crossley(osim, om, s, job: dict[str, Any]) -> dict[str, Any]:
    """The ``jumper_hunt_crossley`` request (module doc): the file's HuntCrossleyForces' record
    values and generalised forces at ``job["states"]``."""
    forces = om.getForceSet()
    hcs = [f for f in (osim.HuntCrossleyForce.safeDownCast(forces.get(i))
                       for i in range(forces.getSize())) if f is not None]
    coords = om.getCoordinateSet()
    cs = [coords.get(i) for i in range(coords.getSize())]
    nu = s.getNU()
    matter = om.getMatterSubsystem()
    u_index = _u_indices(osim, s, cs)

    def udot(on: bool) -> list[float]:
        for f in hcs:
            f.setAppliesForce(s, on)
        om.realizeAcceleration(s)
        return [s.getUDot().get(i) for i in range(nu)]

    rows = []
    for st in job.get("states", []):
        _set_coordinates(cs, s, st)
        off, on = udot(False), udot(True)
        om.realizeDynamics(s)
        M = osim.Matrix()
        matter.calcM(s, M)
        du = [on[i] - off[i] for i in range(nu)]
        record = {}
        for f in hcs:
            v = f.getRecordValues(s)
            record[f.getName()] = [v.get(i) for i in range(v.size())]
        rows.append({"record": record,
                     "mass_udot": [sum(M.get(i, j) * du[j] for j in range(nu))
                                   for i in range(nu)]})
    labels = {}
    for f in hcs:
        lab = f.getRecordLabels()
        labels[f.getName()] = [lab.get(i) for i in range(lab.size())]
    return {"u_index": u_index, "nu": nu, "labels": labels, "states": rows}


def _jumper_system_derivatives(osim, om, job: dict[str, Any]) -> dict[str, Any]:
    """The ``jumper_system_derivatives`` request (module doc)."""
    om = osim.Model(om)  # a copy: the muscles' properties
    for i in range(om.getMuscles().getSize()):
        if "ignore_tendon_compliance" in job:  # (Thelen2003Muscle refuses true)
            om.updMuscles().get(i).set_ignore_tendon_compliance(
                bool(job["ignore_tendon_compliance"]))
    if not job.get("muscles", True):  # removed, with their states
        fs = om.updForceSet()
        for i in reversed(range(fs.getSize())):
            if osim.Muscle.safeDownCast(fs.get(i)) is not None:
                fs.remove(i)
    s = om.initSystem()
    forces = om.getForceSet()
    limits = [f for f in (osim.CoordinateLimitForce.safeDownCast(forces.get(i))
                          for i in range(forces.getSize())) if f is not None]
    hcs = [f for f in (osim.HuntCrossleyForce.safeDownCast(forces.get(i))
                       for i in range(forces.getSize())) if f is not None]
    coords = om.getCoordinateSet()
    cs = [coords.get(i) for i in range(coords.getSize())]
    muscles = om.getMuscles()
    ms = [muscles.get(i) for i in range(muscles.getSize())]
    nu = s.getNU()
    matter = om.getMatterSubsystem()
    u_index = _u_indices(osim, s, cs)
    motion = {int(osim.Coordinate.Rotational): "rotational",
              int(osim.Coordinate.Translational): "translational",
              int(osim.Coordinate.Coupled): "coupled"}
    # a CoordinateLimitForce with compute_dissipation_energy cannot be switched off: OpenSim
    # 4.6 then reads its stale dissipation-power cache ("State Cache entry was out of date")
    energy = [f for f in limits if f.get_compute_dissipation_energy()]
    groups = {"CoordinateLimitForce": [f for f in limits if f not in energy],
              "HuntCrossleyForce": hcs}
    applies = {f.getName(): bool(f.get_appliesForce()) for f in [*limits, *hcs]}

    def realize(st) -> None:
        _set_coordinates(cs, s, st)
        for m in ms:
            if m.getName() in st.get("activations", {}):
                m.setActivation(s, float(st["activations"][m.getName()]))
        om.realizeVelocity(s)
        controls = osim.Vector(om.getNumControls(), 0.0)
        for m in ms:
            e = float(st.get("excitations", {}).get(m.getName(), 0.0))
            m.setControls(osim.Vector(1, e), controls)
        om.setControls(s, controls)
        om.realizeAcceleration(s)

    def udot() -> list[float]:
        return [s.getUDot().get(i) for i in range(nu)]

    rows = []
    for st in job.get("states", []):
        mass_udot = {}
        for group, members in groups.items():
            for f in members:
                f.setAppliesForce(s, False)
            realize(st)
            off = udot()
            for f in members:
                f.setAppliesForce(s, applies[f.getName()])
            realize(st)
            du = [a - b for a, b in zip(udot(), off, strict=True)]
            M = osim.Matrix()
            matter.calcM(s, M)
            mass_udot[group] = [sum(M.get(i, j) * du[j] for j in range(nu))
                                for i in range(nu)]
        realize(st)
        record = {}
        for f in [*limits, *hcs]:
            v = f.getRecordValues(s)
            record[f.getName()] = [v.get(i) for i in range(v.size())]
        rows.append({
            "udot": {c.getName(): c.getAccelerationValue(s) for c in cs},
            "u_dot": udot(),
            "limit_forces": {f.getName(): f.calcLimitForce(s) for f in limits},
            "limit_powers": {f.getName(): f.getPowerDissipation(s) for f in limits},
            "dissipated_energy_rates": {
                f.getName(): om.getStateVariableDerivativeValue(
                    s, f.getAbsolutePathString() + "/dissipatedEnergy") for f in energy},
            "record": record, "mass_udot": mass_udot,
            "activations": {m.getName(): m.getActivation(s) for m in ms}})
    return {"coordinates": [c.getName() for c in cs],
            "motion_types": {c.getName(): motion.get(int(c.getMotionType()), "undefined")
                             for c in cs},
            "u_index": u_index, "nu": nu, "muscles": [m.getName() for m in ms],
            "limit_forces": [f.getName() for f in limits],
            "hunt_crossley": [f.getName() for f in hcs], "applies_force": applies,
            "switched": {k: [f.getName() for f in v] for k, v in groups.items()},
            "state_variables": [om.getStateVariableNames().get(i)
                                for i in range(om.getNumStateVariables())],
            "states": rows}


def _system_derivatives(osim, om, job: dict[str, Any]) -> dict[str, Any]:
    """The ``system_derivatives`` request (module doc): the whole right-hand side of a model's
    equations of motion at given states and controls.

    In a copy of the model: every muscle's ``ignore_tendon_compliance`` set to
    ``job.get("ignore_tendon_compliance", True)``; the contacts of ``job`` added by
    :func:`_add_sphere_contacts` when ``job["spheres"]`` is given; one CoordinateActuator per
    entry of ``job["coordinate_actuators"]`` (name, coordinate, optimal_force). Per state
    (``{"q": {coordinate: value}, "u": {coordinate: speed}, "activations": {muscle: a},
    "excitations": {muscle: e}, "controls": {actuator: u}, "fiber_lengths": {muscle: l_M}}``;
    values set without enforcing constraints, fibre lengths only for compliant tendons; a
    control not given is 0): the controls go into the model's control vector
    (``Actuator.setControls``, ``Model.setControls`` after ``realizeVelocity``), then
    ``realizeAcceleration``. Answered per state: every coordinate's ``getAccelerationValue``
    (``udot``, by name), every state variable's derivative (``state_derivatives``, by path,
    ``Model.getStateVariableDerivativeValue``), per muscle (``getActivation``,
    ``getExcitation``, the derivative of its ``activation`` state, ``getLength``,
    ``getLengtheningSpeed``, ``getFiberLength``, ``getPennationAngle``, ``getFiberVelocity``,
    ``getTendonForce``, the force multipliers and ``getFiberForce``), per actuator its
    ``getControl`` and ``getActuation``, and each contact force's ``getRecordValues``
    (``contact``: the first three are the force on the sphere in ground)."""
    om = osim.Model(om)  # a copy: the muscles' properties and the added components
    s, contact, cs, acts = _configured(osim, om, job)
    muscles = om.getMuscles()
    ms = [muscles.get(i) for i in range(muscles.getSize())]
    names = [om.getStateVariableNames().get(i) for i in range(om.getNumStateVariables())]
    rows = []
    for st in job.get("states", []):
        _set_coordinates(cs, s, st)
        for m in ms:
            if m.getName() in st.get("activations", {}):
                m.setActivation(s, float(st["activations"][m.getName()]))
            if m.getName() in st.get("fiber_lengths", {}):
                _with_fiber_length(osim, m).setFiberLength(
                    s, float(st["fiber_lengths"][m.getName()]))
        _set_controls(osim, om, s, ms, acts, st)
        out_m = {}
        for m in ms:
            out_m[m.getName()] = {
                "activation": m.getActivation(s), "excitation": m.getExcitation(s),
                "activation_rate": m.getStateVariableDerivativeValue(s, "activation"),
                "length": m.getLength(s), "lengthening_speed": m.getLengtheningSpeed(s),
                "fiber_length": m.getFiberLength(s),
                "pennation_angle": m.getPennationAngle(s),
                "fiber_velocity": m.getFiberVelocity(s),
                "tendon_force": m.getTendonForce(s), "fiber_force": m.getFiberForce(s),
                "active_force_length": m.getActiveForceLengthMultiplier(s),
                "force_velocity": m.getForceVelocityMultiplier(s),
                "passive_force": m.getPassiveForceMultiplier(s)}
        record = _records(contact, s)
        rows.append({
            "udot": {c.getName(): c.getAccelerationValue(s) for c in cs},
            "state_derivatives": {n: om.getStateVariableDerivativeValue(s, n) for n in names},
            "muscles": out_m,
            "actuators": {a.getName(): {"control": a.getControl(s),
                                        "actuation": a.getActuation(s)} for a in acts},
            "contact": record})
    return {"coordinates": [c.getName() for c in cs], "muscles": [m.getName() for m in ms],
            "classes": [m.getConcreteClassName() for m in ms],
            "ignore_tendon_compliance": [bool(m.get_ignore_tendon_compliance()) for m in ms],
            "minimum_activation": [_minimum_activation(osim, m) for m in ms],
            "state_variables": names, "states": rows}


def _degroote_system(osim, om, job: dict[str, Any]) -> dict[str, Any]:
    """The ``degroote_system`` request (module doc)."""
    save = str(job.get("save", ""))
    if job.get("replace", True):
        model = osim.Model(om)
        osim.DeGrooteFregly2016Muscle.replaceMuscles(model)
        props = job.get("properties", {})
        for i in range(model.getMuscles().getSize()):
            d = osim.DeGrooteFregly2016Muscle.safeDownCast(model.updMuscles().get(i))
            for key, value in {**props.get("*", {}), **props.get(d.getName(), {})}.items():
                getattr(d, "set_" + key)(value)
        model.finalizeFromProperties()
        model.printToXML(save)
        saved = osim.Model(save)
    else:  # the model's muscles are DeGrooteFregly2016Muscles already
        saved = osim.Model(om)
    saved.initSystem()

    def muscles_of(m) -> list[Any]:
        ms = m.getMuscles()
        return [osim.DeGrooteFregly2016Muscle.safeDownCast(ms.get(i)) for i in range(ms.getSize())]

    out: dict[str, Any] = {"save": save, "properties": {}, "curves": {}, "variants": []}
    for d in muscles_of(saved):
        values: dict[str, Any] = {}
        for i in range(d.getNumProperties()):
            name = d.getPropertyByIndex(i).getName()
            getter = getattr(d, "get_" + name, None)
            value = getter() if getter is not None else None
            values[name] = value if isinstance(value, (bool, int, float, str)) else (
                d.getPropertyByIndex(i).toString())
        out["properties"][d.getName()] = values
        cj = job.get("curves", {})
        out["curves"][d.getName()] = {
            "active": [d.calcActiveForceLengthMultiplier(x) for x in cj.get("lengths", [])],
            "passive": [d.calcPassiveForceMultiplier(x) for x in cj.get("lengths", [])],
            "tendon": [d.calcTendonForceMultiplier(x) for x in cj.get("tendon_lengths", [])],
            "tendon_inverse": [d.calcTendonForceLengthInverseCurve(x)
                               for x in cj.get("tendon_forces", [])]}
    for vj in job.get("variants", []):
        m = osim.Model(saved)
        rigid = bool(vj.get("ignore_tendon_compliance", True))
        s, contact, cs, acts = _configured(osim, m, vj)
        ms = muscles_of(m)
        rows = []
        for st in vj.get("states", []):
            _set_coordinates(cs, s, st)
            for d in ms:
                if d.getName() in st.get("activations", {}):
                    d.setActivation(s, float(st["activations"][d.getName()]))
                if d.getName() in st.get("normalized_tendon_forces", {}):
                    d.setNormalizedTendonForce(
                        s, float(st["normalized_tendon_forces"][d.getName()]))
            _set_controls(osim, m, s, ms, acts, st)
            out_m = {}
            for d in ms:
                row = {"activation": d.getActivation(s), "excitation": d.getExcitation(s),
                       "activation_rate": d.getStateVariableDerivativeValue(s, "activation"),
                       "length": d.getLength(s), "lengthening_speed": d.getLengtheningSpeed(s),
                       "fiber_length": d.getFiberLength(s),
                       "pennation_angle": d.getPennationAngle(s),
                       "fiber_velocity": d.getFiberVelocity(s),
                       "tendon_force": d.getTendonForce(s), "fiber_force": d.getFiberForce(s),
                       "fiber_force_along_tendon": d.getFiberForceAlongTendon(s),
                       "damping_force": d.getPassiveFiberDampingForce(s),
                       "normalized_tendon_force": d.getNormalizedTendonForce(s),
                       "active_force_length": d.getActiveForceLengthMultiplier(s),
                       "force_velocity": d.getForceVelocityMultiplier(s),
                       "passive_force": d.getPassiveForceMultiplier(s)}
                if not rigid:
                    row["normalized_tendon_force_rate"] = d.getStateVariableDerivativeValue(
                        s, "normalized_tendon_force")
                out_m[d.getName()] = row
            rows.append({
                "udot": {c.getName(): c.getAccelerationValue(s) for c in cs},
                "muscles": out_m, "contact": _records(contact, s),
                "actuators": {a.getName(): {"control": a.getControl(s),
                                            "actuation": a.getActuation(s)} for a in acts}})
        out["variants"].append({"ignore_tendon_compliance": rigid,
                                "state_variables": [m.getStateVariableNames().get(i)
                                                    for i in range(m.getNumStateVariables())],
                                "states": rows})
    ej = job.get("equilibrium")
    if ej:
        m = osim.Model(saved)
        for i in range(m.getMuscles().getSize()):
            m.updMuscles().get(i).set_ignore_tendon_compliance(False)
        s = m.initSystem()
        coords = m.getCoordinateSet()
        cs = [coords.get(i) for i in range(coords.getSize())]
        ms = muscles_of(m)
        rows = []
        for st in ej.get("states", []):
            for a in ej.get("activations", [0.5]):
                for c in cs:
                    if c.getName() in st:
                        c.setValue(s, float(st[c.getName()]), False)
                    c.setSpeedValue(s, 0.0)
                res: dict[str, Any] = {}
                for d in ms:
                    d.setActivation(s, float(a))
                    try:
                        d.computeInitialFiberEquilibrium(s)
                        m.realizeDynamics(s)
                        res[d.getName()] = {
                            "normalized_tendon_force": d.getNormalizedTendonForce(s),
                            "fiber_length": d.getFiberLength(s),
                            "tendon_force": d.getTendonForce(s),
                            "pennation_angle": d.getPennationAngle(s),
                            "length": d.getLength(s)}
                    except Exception as exc:  # OpenSim's "same sign at bounds"
                        res[d.getName()] = {"error": str(exc)[-500:]}
                rows.append({"activation": float(a), "muscles": res})
        out["equilibrium"] = rows
    return out


def _u_indices(osim, s, cs: list[Any]) -> dict[str, int]:
    """Each coordinate's index in Simbody's mobility vector u (the entry a unit speed of the
    coordinate sets, on a copy of s)."""
    nu = s.getNU()
    probe = osim.State(s)
    out = {}
    for c in cs:
        probe.setU(osim.Vector(nu, 0.0))
        c.setSpeedValue(probe, 1.0)
        u = [probe.getU().get(i) for i in range(nu)]
        out[c.getName()] = max(range(nu), key=lambda i: abs(u[i]))
    return out


def _configured(osim, m, job: dict[str, Any]) -> tuple[Any, list[Any], list[Any], list[Any]]:
    """Set every muscle of ``m`` rigid or compliant (``ignore_tendon_compliance``, default
    rigid), add the job's sphere contacts and coordinate actuators, and initialise the system:
    (state, contact forces, coordinates, the added actuators)."""
    rigid = bool(job.get("ignore_tendon_compliance", True))
    for i in range(m.getMuscles().getSize()):
        m.updMuscles().get(i).set_ignore_tendon_compliance(rigid)
    if job.get("spheres"):
        _add_sphere_contacts(osim, m, job)
    for aj in job.get("coordinate_actuators", []):
        act = osim.CoordinateActuator(str(aj["coordinate"]))
        act.setName(str(aj["name"]))
        act.setOptimalForce(float(aj["optimal_force"]))
        m.addForce(act)
    s = m.initSystem()
    contact = _contact_forces(osim, m, job) if job.get("spheres") else []
    coords = m.getCoordinateSet()
    cs = [coords.get(i) for i in range(coords.getSize())]
    acts = [osim.ScalarActuator.safeDownCast(m.getForceSet().get(str(aj["name"])))
            for aj in job.get("coordinate_actuators", [])]
    return s, contact, cs, acts


def _set_controls(osim, m, s, muscles: list[Any], actuators: list[Any],
                  st: dict[str, Any]) -> None:
    """Realise velocity, set the state's muscle excitations and actuator controls (0 where
    not given) and realise the accelerations."""
    m.realizeVelocity(s)
    controls = osim.Vector(m.getNumControls(), 0.0)
    for d in muscles:
        e = float(st.get("excitations", {}).get(d.getName(), 0.0))
        d.setControls(osim.Vector(1, e), controls)
    for a in actuators:
        a.setControls(osim.Vector(1, float(st.get("controls", {}).get(a.getName(), 0.0))),
                      controls)
    m.setControls(s, controls)
    m.realizeAcceleration(s)


def _records(contact: list[Any], s) -> dict[str, list[float]]:
    """Each contact force's getRecordValues at s."""
    out = {}
    for f in contact:
        v = f.getRecordValues(s)
        out[f.getName()] = [v.get(i) for i in range(v.size())]
    return out


def _with_fiber_length(osim, m) -> Any:
    """The muscle ``m`` as its class that has ``setFiberLength`` (Millard2012EquilibriumMuscle,
    or an ActivationFiberLengthMuscle such as Thelen2003Muscle)."""
    for cls in (osim.Millard2012EquilibriumMuscle, osim.ActivationFiberLengthMuscle):
        d = cls.safeDownCast(m)
        if d is not None:
            return d
    raise ValueError(f"system_derivatives: cannot set the fibre length of {m.getName()} "
                     f"({m.getConcreteClassName()})")


def _minimum_activation(osim, m) -> float | None:
    """A Millard2012EquilibriumMuscle's or Thelen2003Muscle's ``getMinimumActivation``."""
    for cls in (osim.Millard2012EquilibriumMuscle, osim.Thelen2003Muscle):
        d = cls.safeDownCast(m)
        if d is not None:
            return float(d.getMinimumActivation())
    return None


def _add_sphere_contacts(osim, om, job: dict[str, Any]) -> dict[str, Any]:
    """Add to ``om`` (before its ``initSystem``) the ContactSpheres of ``job["spheres"]``
    (name, body, location in the body, radius), one ContactHalfSpace on ground
    (``job["half_space"]``: name, location, orientation) and one SmoothSphereHalfSpaceForce
    per entry of ``job["forces"]`` (name, sphere, ``params``: property name -> value, set by
    ``set_<name>``). Returns the spheres by name. After ``initSystem`` take the forces from
    :func:`_contact_forces`."""
    spheres = {}
    for sp in job["spheres"]:
        body = om.getBodySet().get(sp["body"])
        g = osim.ContactSphere(float(sp["radius"]), osim.Vec3(*sp["location"]), body,
                               sp["name"])
        om.addContactGeometry(g)
        spheres[sp["name"]] = g
    hs = job["half_space"]
    floor = osim.ContactHalfSpace(osim.Vec3(*hs["location"]), osim.Vec3(*hs["orientation"]),
                                  om.getGround(), hs["name"])
    om.addContactGeometry(floor)
    for fj in job["forces"]:
        f = osim.SmoothSphereHalfSpaceForce(fj["name"], spheres[fj["sphere"]], floor)
        for key, value in fj.get("params", {}).items():
            getattr(f, "set_" + key)(float(value))
        om.addForce(f)
    return spheres


def _contact_forces(osim, om, job: dict[str, Any]) -> list[Any]:
    """The SmoothSphereHalfSpaceForces :func:`_add_sphere_contacts` added for ``job``, taken
    from the initialised model's ForceSet (in ``job["forces"]`` order)."""
    return [osim.SmoothSphereHalfSpaceForce.safeDownCast(om.getForceSet().get(fj["name"]))
            for fj in job.get("forces", [])]


def _set_coordinates(cs, s, st: dict[str, Any]) -> None:
    """Coordinate values ``st["q"]`` and speeds ``st.get("u")``, by coordinate name, into the
    state ``s`` (constraints not enforced: the values as given)."""
    for c in cs:
        if c.getName() in st["q"]:
            c.setValue(s, float(st["q"][c.getName()]), False)
    for c in cs:
        if c.getName() in st.get("u", {}):
            c.setSpeedValue(s, float(st["u"][c.getName()]))


def _moco_trajectory(osim, om, path: str) -> dict[str, Any]:
    """What ``MocoTrajectory(path)`` reads, and its states on ``om`` (COM per time)."""
    traj = osim.MocoTrajectory(path)
    study = osim.MocoStudy()
    problem = study.updProblem()
    problem.setModel(osim.Model(om))  # a copy: the problem owns its model
    time = traj.getTime()
    problem.setTimeBounds(time.get(0), time.get(time.size() - 1))
    compatible = traj.isCompatible(problem.createRep(), False, False)
    states, controls = traj.getStatesTrajectory(), traj.getControlsTrajectory()
    again = str(Path(path).with_suffix(".rewritten.sto"))
    traj.write(again)  # MocoTrajectory's own writer: its header keys for what it read
    head = Path(again).read_text().split("endheader")[0].splitlines()
    rewritten = dict(ln.split("=", 1) for ln in head if "=" in ln)
    sts = traj.exportToStatesTrajectory(om)
    com = []
    for i in range(sts.getSize()):
        st = sts.get(i)
        om.realizePosition(st)
        com.append(_vec(om.calcMassCenterPosition(st), 3))
    return {
        "num_times": traj.getNumTimes(), "num_states": traj.getNumStates(),
        "num_controls": traj.getNumControls(), "num_multipliers": traj.getNumMultipliers(),
        "num_derivatives": traj.getNumDerivatives(), "num_parameters": traj.getNumParameters(),
        "num_input_controls": traj.getNumInputControls(),
        "rewritten_header": rewritten, "compatible_with_model": bool(compatible),
        "time": [float(v) for v in traj.getTime().to_numpy()],
        "state_names": list(traj.getStateNames()),
        "control_names": list(traj.getControlNames()),
        "states": [[states.get(i, j) for j in range(states.ncol())]
                   for i in range(states.nrow())],
        "controls": [[controls.get(i, j) for j in range(controls.ncol())]
                     for i in range(controls.nrow())],
        "states_trajectory_times": [sts.get(i).getTime() for i in range(sts.getSize())],
        "states_trajectory_com": com}


def _inverse_dynamics(osim, model: str, job: dict[str, Any]) -> dict[str, Any]:
    """Run OpenSim's InverseDynamicsTool on ``job["coordinates"]`` (a motion file; muscles
    excluded, no filtering) and return the times it printed in ``job["output"]``."""
    out = Path(job["output"])
    table = osim.TimeSeriesTable(str(job["coordinates"]))
    times = table.getIndependentColumn()
    tool = osim.InverseDynamicsTool()
    tool.setModelFileName(model)
    tool.setCoordinatesFileName(str(job["coordinates"]))
    tool.setStartTime(times[0])
    tool.setEndTime(times[len(times) - 1])
    tool.setLowpassCutoffFrequency(-1.0)
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.setResultsDir(str(out.parent))
    tool.setOutputGenForceFileName(out.name)
    ok = bool(tool.run())
    lines = out.read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    return {"ok": ok, "labels": lines[end + 1].split("\t"),
            "printed_times": [ln.split("\t")[0].strip() for ln in lines[end + 2:] if ln.strip()]}


def main() -> int:
    """Read a request (JSON) on stdin, print the answer (JSON, one line) on stdout."""
    request = json.loads(sys.stdin.read())
    answer = evaluate(request)
    sys.stdout.write("\n" + json.dumps(answer) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
