"""The equations of motion of a real OpenSim model: its skeleton, muscle paths, muscles,
contact spheres and coordinate actuators assembled into ``xdot = f(x, u)`` (Eq. 1) for the
optimal-control stack (:class:`~musclesim.ocp.problem.Problem`, any transcription).

An :class:`OsimSystem` is built from one ``.osim`` file by the readers of this package
(:func:`~musclesim.exchange.osim_skeleton.read_osim_skeleton`,
:func:`~musclesim.exchange.osim_paths.read_osim_paths`,
:func:`~musclesim.exchange.osim_muscles.read_osim_muscles`,
:func:`~musclesim.exchange.osim_contact.read_osim_hunt_crossley`, each checked against
OpenSim 4.6 in its own tests; the file's CoordinateLimitForces and CoordinateActuators by
:mod:`~musclesim.exchange.osim_forces`), plus what a model file often lacks and a study adds:
contact spheres (:class:`~musclesim.exchange.osim_contact.SphereContact`, OpenSim's
``SmoothSphereHalfSpaceForce`` law) and :class:`~musclesim.exchange.osim_forces.CoordinateActuator`
s (ideal torques on coordinates no muscle crosses, e.g. gait10dof18musc's lumbar joint).

State and control (names as the jumper's, :class:`~musclesim.trajectory.Trajectory` columns)::

    x = [ q/<c> (independent coordinates c) | qdot/<c> | activation/<muscle>
          | norm_fiber_length/<muscle> (compliant tendons only) ]
    u = [ excitation/<muscle> | torque/<coordinate of each actuator> ]

Dynamics, per part:

* **Skeleton** (Eq. 29's A, B, C on the tree): M(q) qdd + h(q, qdot) = tau, with M, h by
  Featherstone's algorithms on the coupled tree (:class:`~musclesim.multibody.CoupledMultibody`:
  the knee translations are splines of the knee angle), tau the sum of the parts below.
* **Muscles**: each muscle's tendon force F_T from its path length l_MT(q), its lengthening
  speed v_MT = dl_MT/dq qdot, its activation and, with ``tendon="compliant"``, its
  normalised fibre length (a state, ``norm_fiber_length/<muscle>``), by its class's rules
  (:mod:`~musclesim.exchange.osim_muscle_laws`, where every law is stated): Millard's for a
  Millard2012EquilibriumMuscle and, but for the case below, a Thelen2003Muscle (rigid tendon
  by default, the formulation Moco's published 2-D walking study uses on gait10dof18musc: l_M
  = sqrt(h^2 + (l_MT - l_Ts)^2) held at the minimum fibre length, v_M = cos alpha v_MT, the
  fibre force floored at 0 or, with ``force_smoothing`` > 0, smoothly,
  :meth:`OsimSystem.smoothed`; a compliant tendon's fibre velocity from the damped force
  balance), OpenSim's own for a DeGrooteFregly2016Muscle, and OpenSim 4.6's for a
  Thelen2003Muscle with ``tendon="compliant"`` and ``curves="file"`` (Thelen's explicit fibre
  velocity, held at 0 where the fibre is at its minimum length and would shorten). The
  curves are ``curves``: ``"degroote2016"`` (default;
  :class:`~musclesim.model.curve_sets.DeGroote2016Curves`, closed forms, smooth: what Moco's
  ``ModOpReplaceMusclesWithDeGrooteFregly2016`` does before solving), or
  ``"file"``: the file's own class (Millard 2012 / Thelen 2003 with the file's curve
  properties, :attr:`~musclesim.exchange.osim_muscles.OsimMuscle.curves`);
  ``passive_fiber_forces`` false leaves f_PE out. The joint torques are tau_muscle = R(q)^T
  F_T with R = -dl_MT/dq the moment arms (checked against OpenSim to 7e-16 m). A compliant
  tendon needs fibre damping > 0, except for a DeGrooteFregly2016Muscle (explicit mode only)
  and a Thelen2003Muscle with ``curves="file"``; otherwise UsageError.
* **Activation**: OpenSim's first-order law with its switch made smooth as De Groote et al.
  (2016) do (:func:`~musclesim.exchange.osim_muscle_laws.activation_rate`; b =
  ``activation_smoothing``, 10 by default; a DeGrooteFregly2016Muscle's is its own
  ``activation_dynamics_smoothing``).
* **Contact spheres**: tau_contact = sum J_P^T F (osim_contact; 1.4e-13 from OpenSim).
* **HuntCrossleyForce** (the file's, e.g. DynamicJumperModel's feet): every half-space/sphere
  pair of :attr:`OsimSystem.hunt_crossley`, OpenSim 4.6's law as
  :func:`~musclesim.exchange.osim_contact.hunt_crossley_force` states it (Hertz share of the
  two stiffnesses, mixed dissipation, Simbody's friction curve; no force at all when the
  depth d <= 0 or f = f_H (1 + 1.5 c v_n) <= 0), in casadi
  (:func:`~musclesim.exchange.osim_contact.hunt_crossley_force_casadi`: the switches are
  ``if_else``, d^(3/2) and |v_t| guarded so that the derivatives stay finite on both sides),
  tau_HC = sum J_P^T F over the pairs whose force applies (``appliesForce``). The per-pair
  forces and points are outputs (``hunt_crossley_forces``, ``hunt_crossley_points``) and
  extras (``contact/<force>/<sphere>/F{x,y,z}``). **The law is not smooth** (kinks at d = 0,
  f = 0 and |v_t| = v_tr, the friction direction undefined at zero slip, a force 1e2-1e3 N
  per mm with DynamicJumperModel's 1e8 N/m^2): fine for a simulation with an implicit
  integrator (:meth:`OsimSystem.simulate`), not for an NLP; there use
  ``SmoothSphereHalfSpaceForce`` spheres (``contacts``), as Moco's studies do.
* **CoordinateLimitForce** (:class:`~musclesim.exchange.osim_forces.CoordinateLimitForce`,
  OpenSim 4.6's ``calcLimitForce``; the law in :mod:`~musclesim.exchange.osim_forces`): on
  its coordinate, a dependent one's through the coupling (G^T), a locked one's absorbed by
  the lock (:meth:`OsimSystem.coordinate_limit_forces`). Outputs ``limit_forces`` and
  ``limit_powers``; extras ``limit_force/<name>``.
* **Coordinate actuators**: tau_k = F_opt,k u_k on their coordinate (OpenSim's
  ``CoordinateActuator``): the file's own and any added.

Any other force in the file's ForceSet raises one ModelFileError naming each with its line
(:data:`~musclesim.exchange.osim_forces.MODELLED_FORCES`).

Checked against OpenSim 4.6 with every force of the file as written
(tests/test_osim_system_jumper.py, on a jumper-like synthetic model with six limit forces
and a HuntCrossleyForce, muscles off: OpenSim's Thelen2003Muscle has no rigid tendon):
limit forces exact, contact forces 1.5e-13, accelerations of every coordinate 9.3e-13. With
the muscles on as compliant Thelen muscles (``curves="file", tendon="compliant"``), see the
Thelen bullet of :mod:`~musclesim.exchange.osim_muscle_laws` and docs/opensim.md.

The whole right-hand side is one casadi ``SX`` function of (x, u) (:meth:`OsimSystem.rhs_function`),
so a transcription gets exact derivatives and can compile it; :meth:`OsimSystem.rhs` evaluates
it on numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..errors import UsageError, closest
from ..model.curve_sets import DeGroote2016Curves
from ..trajectory import Trajectory
from .osim_contact import (
    HuntCrossleyContact,
    SphereContact,
    hunt_crossley_contact_forces_casadi,
    read_osim_hunt_crossley,
    sphere_contact_forces_casadi,
)
from .osim_forces import MODELLED_FORCES, CoordinateActuator, CoordinateLimitForce, _file_forces
from .osim_muscle_laws import (
    ACTIVATION_SMOOTHING,
    THELEN,
    activation_rate,
    muscle_law,
    thelen_fiber_velocity,
)
from .osim_muscles import OsimMuscle, read_osim_muscles
from .osim_paths import read_osim_paths
from .osim_skeleton import read_osim_skeleton

#: the muscle curve choices (module doc)
MUSCLE_CURVES = ("degroote2016", "file")
#: tendon models (module doc)
TENDONS = ("rigid", "compliant")


class OsimSystem:
    """The dynamics of an OpenSim model file with added contacts and actuators (module doc).

    Parameters:
        path: the ``.osim`` file.
        contacts: contact spheres on the model's bodies (``SphereContact``), besides any the
            file has (read with :func:`~musclesim.exchange.osim_contact.read_osim_contacts`).
        actuators: coordinate actuators.
        curves: ``"degroote2016"`` or ``"file"`` (module doc).
        tendon: ``"rigid"`` (default) or ``"compliant"`` (module doc).
        passive_fiber_forces: include f_PE (Moco's 2-D walking study leaves it out; default in).
        activation_smoothing: b of the activation switch (module doc), > 0.
        force_smoothing: width w (F0 units) of the smooth fibre-force floor; 0 (default) is
            OpenSim's exact max(f, 0).
    """

    def __init__(self, path: str | Path, *, contacts: Sequence[SphereContact] = (),
                 actuators: Sequence[CoordinateActuator] = (), curves: str = "degroote2016",
                 tendon: str = "rigid", passive_fiber_forces: bool = True,
                 activation_smoothing: float = ACTIVATION_SMOOTHING,
                 force_smoothing: float = 0.0) -> None:
        from .osim_contact import read_osim_contacts

        self.path = Path(path)
        if curves not in MUSCLE_CURVES:
            raise UsageError(f"OsimSystem: curves='{curves}' is not one of "
                             f"{', '.join(MUSCLE_CURVES)} ({closest(curves, MUSCLE_CURVES)})")
        if not (math.isfinite(activation_smoothing) and activation_smoothing > 0.0):
            raise UsageError("OsimSystem: activation_smoothing must be finite and > 0, got "
                             f"{activation_smoothing}")
        if tendon not in TENDONS:
            raise UsageError(f"OsimSystem: tendon='{tendon}' is not one of "
                             f"{', '.join(TENDONS)} ({closest(tendon, TENDONS)})")
        if not (math.isfinite(force_smoothing) and force_smoothing >= 0.0):
            raise UsageError("OsimSystem: force_smoothing must be finite and >= 0, got "
                             f"{force_smoothing}")
        self.curves = curves
        self.tendon = tendon
        self.force_smoothing = float(force_smoothing)
        self._options = {"contacts": tuple(contacts), "actuators": tuple(actuators),
                         "curves": curves, "tendon": tendon,
                         "passive_fiber_forces": passive_fiber_forces,
                         "activation_smoothing": activation_smoothing}
        self.passive_fiber_forces = bool(passive_fiber_forces)
        self.activation_smoothing = float(activation_smoothing)
        self.skeleton = read_osim_skeleton(self.path)
        self.paths = read_osim_paths(self.path, self.skeleton)
        read = read_osim_muscles(self.path)
        self.muscles: list[OsimMuscle] = [m for m in read.muscles if m.applies_force]
        by_path = self.paths.names
        missing = [m.name for m in self.muscles if m.name not in by_path]
        if missing:
            raise UsageError(f"OsimSystem: muscles without a path in {self.path}: {missing}")
        self._path_rows = [by_path.index(m.name) for m in self.muscles]
        if tendon == "compliant":
            implicit = [m.name for m in self.muscles
                        if m.is_degroote and m.tendon_compliance_dynamics_mode != "explicit"]
            if implicit:
                raise UsageError("OsimSystem: tendon='compliant' models DeGrooteFregly2016Muscle"
                                 "'s explicit tendon_compliance_dynamics_mode only; 'implicit': "
                                 f"{', '.join(implicit)}")
            undamped = [m.name for m in self.muscles
                        if not m.is_degroote and not m.fiber_damping > 0.0
                        and not (m.kind == THELEN and curves == "file")]
            if undamped:
                raise UsageError(f"OsimSystem: tendon='compliant' needs fibre damping > 0 "
                                 f"(the fibre-velocity solve is unique only then); undamped: "
                                 f"{', '.join(undamped)} (a Thelen2003Muscle's own explicit "
                                 "fibre velocity needs curves='file')")
        file_actuators, self.limit_forces = _file_forces(self.path, self.skeleton)
        self.contacts: list[SphereContact] = [*read_osim_contacts(self.path), *contacts]
        #: the file's HuntCrossleyForces, one entry per half-space/sphere pair (module doc)
        self.hunt_crossley: list[HuntCrossleyContact] = read_osim_hunt_crossley(self.path)
        coords = self.skeleton.coordinate_names
        for c in self.contacts:
            if c.sphere.frame not in self.skeleton.body_frames:
                raise UsageError(f"OsimSystem: contact '{c.name}' is on body "
                                 f"'{c.sphere.frame}', not a body of {self.path.name}; valid: "
                                 f"{', '.join(self.skeleton.body_frames)} "
                                 f"({closest(c.sphere.frame, list(self.skeleton.body_frames))})")
        self.actuators = [*file_actuators, *actuators]
        for a in self.actuators:
            if a.coordinate not in coords:
                raise UsageError(f"OsimSystem: actuator on unknown coordinate "
                                 f"'{a.coordinate}'; valid: {', '.join(coords)} "
                                 f"({closest(a.coordinate, coords)})")
        names = [a.coordinate for a in self.actuators]
        if len(set(names)) != len(names):
            raise UsageError(f"OsimSystem: two actuators on one coordinate: {names}")

    # --- names and sizes ------------------------------------------------------------------------
    @property
    def coordinate_names(self) -> list[str]:
        return list(self.skeleton.coordinate_names)

    @property
    def muscle_names(self) -> list[str]:
        return [m.name for m in self.muscles]

    @property
    def nq(self) -> int:
        return len(self.coordinate_names)

    @property
    def state_names(self) -> tuple[str, ...]:
        c = self.coordinate_names
        fibers = (f"norm_fiber_length/{m}" for m in self.muscle_names) \
            if self.tendon == "compliant" else ()
        return (*(f"q/{n}" for n in c), *(f"qdot/{n}" for n in c),
                *(f"activation/{m}" for m in self.muscle_names), *fibers)

    @property
    def control_names(self) -> tuple[str, ...]:
        return (*(f"excitation/{m}" for m in self.muscle_names),
                *(a.control_name for a in self.actuators))

    @property
    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Excitations in [minimum_activation, 1] (below it they would drive the activation
        under the minimum OpenSim clamps it to); actuator controls in their own ranges."""
        lo = [m.minimum_activation for m in self.muscles] + [a.min_control
                                                               for a in self.actuators]
        up = [1.0] * len(self.muscles) + [a.max_control for a in self.actuators]
        return np.array(lo), np.array(up)

    @property
    def mass(self) -> float:
        return float(sum(inertia.mass for inertia in self.skeleton.model.inertias))

    @property
    def weight(self) -> float:
        return self.mass * float(np.linalg.norm(self.skeleton.gravity))

    def split(self, x) -> tuple[Any, Any, Any]:
        """(q, qdot, a) of a state vector (numpy or casadi)."""
        n, m = self.nq, len(self.muscles)
        return x[:n], x[n:2 * n], x[2 * n:2 * n + m]

    def fibers(self, x) -> Any:
        """The normalised fibre lengths of a state vector (compliant tendon), else None."""
        if self.tendon != "compliant":
            return None
        start = 2 * self.nq + len(self.muscles)
        return x[start:start + len(self.muscles)]

    def state(self, q: Sequence[float], qdot: Sequence[float] | None = None,
              activation: float | Sequence[float] = 0.01,
              fiber_lengths: Sequence[float] | None = None) -> np.ndarray:
        """A state vector from coordinates, speeds (default 0), activations and, with a
        compliant tendon, normalised fibre lengths (default: each muscle's static
        equilibrium at q and its activation, :meth:`fiber_equilibrium`)."""
        q = np.asarray(q, float).reshape(-1)
        if q.size != self.nq:
            raise UsageError(f"OsimSystem.state: {q.size} coordinates given, the model has "
                             f"{self.nq} ({', '.join(self.coordinate_names)})")
        v = np.zeros(self.nq) if qdot is None else np.asarray(qdot, float).reshape(-1)
        a = np.broadcast_to(np.asarray(activation, float), (len(self.muscles),))
        if self.tendon != "compliant":
            return np.concatenate([q, v, a])
        lm = self.fiber_equilibrium(q, a) if fiber_lengths is None else np.broadcast_to(
            np.asarray(fiber_lengths, float), (len(self.muscles),))
        return np.concatenate([q, v, a, lm])

    @cached_property
    def _fiber_rate_function(self) -> ca.Function:
        q = ca.SX.sym("q", self.nq)
        a = ca.SX.sym("a", len(self.muscles))
        lm = ca.SX.sym("lm", len(self.muscles))
        rates = self.muscle_forces(q, ca.DM.zeros(self.nq, 1), a, lm)["fiber_rates"]
        return ca.Function("fiber_rates", [q, a, lm], [rates])

    def fiber_equilibrium(self, q: Sequence[float], activation: Sequence[float]) -> np.ndarray:
        """Normalised fibre lengths at which every compliant-tendon muscle is at rest (zero
        fibre velocity) at coordinates q, speeds 0 and the given activations: the root of the
        fibre rate, which falls strictly as the fibre lengthens, by bisection between the
        minimum fibre length and the length at which the tendon is slack; a fibre that would
        shorten even at the minimum length is held there (as OpenSim and
        :meth:`OsimMuscle.equilibrium` hold it)."""
        if self.tendon != "compliant":
            raise UsageError("fiber_equilibrium: only for tendon='compliant'")
        q = np.asarray(q, float).reshape(-1)
        a = np.broadcast_to(np.asarray(activation, float), (len(self.muscles),))
        lmt = self.paths.lengths(q)[self._path_rows]
        lo = np.array([m.minimum_fiber_length / m.optimal_fiber_length for m in self.muscles])
        hi = np.array([math.hypot(m.parallelogram_height, max(l - m.tendon_slack_length, 0.0))
                       / m.optimal_fiber_length for m, l in zip(self.muscles, lmt,
                                                                strict=True)])
        hi = np.maximum(hi, lo) + 1e-9
        f = self._fiber_rate_function
        held = np.asarray(f(q, a, lo), float).ravel() <= 0.0  # pulled below the minimum
        floor = lo.copy()
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            r = np.asarray(f(q, a, mid), float).ravel()
            lo, hi = np.where(r > 0, mid, lo), np.where(r > 0, hi, mid)
        out = np.where(held, floor, 0.5 * (lo + hi))
        for k, m in enumerate(self.muscles):  # OpenSim's own bracket for De Groote's
            if m.is_degroote:
                try:
                    eq = m.variant(ignore_tendon_compliance=False).equilibrium(lmt[k], a[k])
                    out[k] = float(eq.normalized_fiber_length)
                except UsageError:
                    pass  # no equilibrium with a tendon force in [0, 5] F0: the bisection's
        return out

    # --- the parts, on casadi symbols ------------------------------------------------------------
    def _curves(self, m: OsimMuscle):
        return DeGroote2016Curves() if self.curves == "degroote2016" else m.curves

    def muscle_forces(self, q, qdot, a, fiber=None) -> dict[str, Any]:
        """Every muscle at casadi (q, qdot, a) and, with a compliant tendon, normalised fibre
        lengths ``fiber`` (module doc; each muscle's law
        :func:`~musclesim.exchange.osim_muscle_laws.muscle_law`): ``tendon_forces`` F_T
        (n_muscles,), ``moment_arms`` R (n_muscles x nq), ``fiber_lengths`` l_M/l_M0 and
        ``fiber_rates`` d(l_M/l_M0)/dt (the compliant tendon's state derivative; for a rigid
        tendon the fibre's own rate)."""
        lengths = self.paths.casadi_lengths(q)
        rows = self._path_rows
        lmt = ca.vertcat(*[lengths[k] for k in rows])
        R = -ca.jacobian(lmt, q)
        vmt = -(R @ qdot)
        forces, lengths_n, rates = [], [], []
        for k, m in enumerate(self.muscles):
            force, ln, rate = muscle_law(
                m, self._curves(m), lmt[k], vmt[k], a[k], None if fiber is None else fiber[k],
                tendon=self.tendon, passive_fiber_forces=self.passive_fiber_forces,
                force_smoothing=self.force_smoothing)
            forces.append(force)
            lengths_n.append(ln)
            rates.append(rate)
        return {"tendon_forces": ca.vertcat(*forces), "moment_arms": R,
                "fiber_lengths": ca.vertcat(*lengths_n), "fiber_rates": ca.vertcat(*rates)}

    def smoothed(self, force_smoothing: float) -> OsimSystem:
        """The same system with the fibre-force floor smoothed over ``force_smoothing`` (F0
        units; module doc), for an NLP; 0 is OpenSim's exact max."""
        return OsimSystem(self.path, **self._options, force_smoothing=force_smoothing)

    def activation_rate(self, a, e) -> Any:
        """da/dt of the smoothed first-order law, element-wise
        (:func:`~musclesim.exchange.osim_muscle_laws.activation_rate` with this system's
        ``activation_smoothing``); a below a muscle's minimum_activation counts as that
        minimum (OpenSim's clamp; none for a DeGrooteFregly2016Muscle, whose switch steepness
        b is its own activation_dynamics_smoothing, OpenSim's law)."""
        return activation_rate(self.muscles, a, e, self.activation_smoothing)

    def generalized_forces(self, q, qdot, a, u_act, fiber=None) -> dict[str, Any]:
        """The generalised forces of every part at casadi symbols: ``muscles``, ``contact``,
        ``actuators`` (each nq x 1), and ``tendon_forces``, ``contact_forces`` (n x 3),
        ``fiber_lengths`` (normalised), ``fiber_rates`` (muscle_forces)."""
        mus = self.muscle_forces(q, qdot, a, fiber)
        F, R = mus["tendon_forces"], mus["moment_arms"]
        forces, tau_c = sphere_contact_forces_casadi(self.skeleton, self.contacts, q, qdot)
        tau_a = ca.DM.zeros(self.nq, 1)
        coords = self.coordinate_names
        for k, act in enumerate(self.actuators):
            e = ca.DM.zeros(self.nq, 1)
            e[coords.index(act.coordinate)] = act.optimal_force
            tau_a = tau_a + e * u_act[k]
        hc_forces, hc_points, tau_hc = hunt_crossley_contact_forces_casadi(
            self.skeleton, self.hunt_crossley, q, qdot)
        limits = self.coordinate_limit_forces(q, qdot)
        return {"muscles": R.T @ F, "contact": tau_c, "actuators": tau_a,
                "hunt_crossley": tau_hc, "limits": limits["tau"],
                "tendon_forces": F, "contact_forces": forces,
                "hunt_crossley_forces": hc_forces, "hunt_crossley_points": hc_points,
                "limit_forces": limits["forces"], "limit_powers": limits["powers"],
                "fiber_lengths": mus["fiber_lengths"], "fiber_rates": mus["fiber_rates"]}

    #: the parts of :meth:`generalized_forces` that add up to tau
    TAU_PARTS = ("muscles", "contact", "actuators", "hunt_crossley", "limits")

    @staticmethod
    def _tau(parts: dict[str, Any]) -> Any:
        return sum((parts[k] for k in OsimSystem.TAU_PARTS[1:]), parts["muscles"])

    def coordinate_limit_forces(self, q, qdot) -> dict[str, Any]:
        """The file's CoordinateLimitForces at casadi (q, qdot) in the independent coordinates:
        ``forces`` (each one's generalised force on its coordinate, OpenSim's
        ``calcLimitForce``, whether or not it applies), ``powers`` (the power each one's
        damping dissipates) and ``tau`` (nq x 1: those that apply, on the independent
        coordinates; a dependent coordinate's through the coupling, G^T, a locked one's
        absorbed by the lock)."""
        cm = self.skeleton.coupled()
        tau = ca.DM.zeros(self.nq, 1)
        if not self.limit_forces:
            return {"forces": ca.DM.zeros(0, 1), "powers": ca.DM.zeros(0, 1), "tau": tau}
        coords = self.coordinate_names
        model = self.skeleton.model
        full = None
        forces, powers = [], []
        for lf in self.limit_forces:
            if lf.coordinate in coords:
                k = coords.index(lf.coordinate)
                f, power = lf.force(q[k], qdot[k])
                if lf.applies_force:
                    e = ca.DM.zeros(self.nq, 1)
                    e[k] = 1.0
                    tau = tau + e * f
            else:  # a dependent or locked coordinate: its value, speed and force via phi, G
                if full is None:
                    full = (cm.configuration(q), cm.velocity(q, qdot))
                joint = model.joints[model.getJointId(
                    self.skeleton.joint_of_coordinate[lf.coordinate])]
                f, power = lf.force(full[0][int(joint.idx_q)], full[1][int(joint.idx_v)])
                if lf.applies_force:
                    e = ca.DM.zeros(cm.multibody.nv, 1)
                    e[int(joint.idx_v)] = 1.0
                    tau = tau + cm.generalized_forces(q, e * f)
            forces.append(f)
            powers.append(power)
        return {"forces": ca.vertcat(*forces), "powers": ca.vertcat(*powers), "tau": tau}

    def _symbols(self) -> tuple[Any, Any]:
        return ca.SX.sym("x", len(self.state_names)), ca.SX.sym("u", len(self.control_names))

    @cached_property
    def rhs_function(self) -> ca.Function:
        """casadi Function (x, u) -> xdot (module doc)."""
        x, u = self._symbols()
        q, v, a = self.split(x)
        nm = len(self.muscles)
        fiber = self.fibers(x)
        parts = self.generalized_forces(q, v, a, u[nm:], fiber)
        qdd = self.skeleton.coupled().aba(q, v, self._tau(parts))
        xdot = ca.vertcat(v, qdd, self.activation_rate(a, u[:nm]))
        if fiber is not None:
            xdot = ca.vertcat(xdot, parts["fiber_rates"])
        return ca.Function("osim_rhs", [x, u], [xdot], ["x", "u"], ["xdot"], {"cse": True})

    @cached_property
    def outputs_function(self) -> ca.Function:
        """casadi Function (x, u) -> (tendon forces, contact forces (n x 3), COM (3), the
        residual generalised force at rest r = h(q, 0) - tau(q, 0, a) (zero at a static
        equilibrium), normalised fibre lengths)."""
        x, u = self._symbols()
        q, v, a = self.split(x)
        nm = len(self.muscles)
        fiber = self.fibers(x)
        parts = self.generalized_forces(q, v, a, u[nm:], fiber)
        cm = self.skeleton.coupled()
        static = self.generalized_forces(q, ca.DM.zeros(self.nq, 1), a, u[nm:], fiber)
        residual = cm.rnea(q, ca.DM.zeros(self.nq, 1), ca.DM.zeros(self.nq, 1)) - \
            self._tau(static)
        names = ["tendon_forces", "contact_forces", "com", "residual", "fiber_lengths",
                 "static_fiber_rates", "hunt_crossley_forces", "hunt_crossley_points",
                 "limit_forces", "limit_powers", *(f"tau_{k}" for k in self.TAU_PARTS)]
        values = {**parts, "com": cm.com(q), "residual": residual,
                  "static_fiber_rates": static["fiber_rates"],
                  **{f"tau_{k}": parts[k] for k in self.TAU_PARTS}}
        return ca.Function("osim_outputs", [x, u], [values[k] for k in names], ["x", "u"],
                           names, {"cse": True})

    # --- numbers ---------------------------------------------------------------------------------
    def rhs(self, x: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """xdot at numbers."""
        return np.asarray(self.rhs_function(np.asarray(x, float), np.asarray(u, float)),
                          float).reshape(-1)

    def outputs(self, x: Sequence[float], u: Sequence[float] | None = None
                ) -> dict[str, np.ndarray]:
        """Tendon forces (N), contact forces (n_contacts, 3) N, COM (3) m, the static
        residual (nq), the normalised fibre lengths, the HuntCrossleyForce pairs' forces on
        their spheres and points (n_pairs, 3; N, m; :attr:`hunt_crossley` order), the
        CoordinateLimitForces' values (N m or N, :attr:`limit_forces` order) and the power
        their damping dissipates (W), and each part's generalised forces (``tau_muscles``,
        ``tau_contact``, ``tau_actuators``, ``tau_hunt_crossley``, ``tau_limits``; nq) at
        numbers (``u`` only enters through the actuators)."""
        u = np.zeros(len(self.control_names)) if u is None else np.asarray(u, float)
        f = self.outputs_function
        out = f.call({"x": np.asarray(x, float), "u": u})
        res = {k: np.asarray(out[k], float).reshape(-1) for k in f.name_out()}
        for k in ("contact_forces", "hunt_crossley_forces", "hunt_crossley_points"):
            res[k] = np.asarray(out[k], float).reshape(-1, 3)
        return res

    def interval_defects(self, t_nodes: Sequence[float], x_nodes: np.ndarray, controls, *,
                         rtol: float = 1e-8, samples: int = 4) -> dict[str, Any]:
        """Verify a motion node by node: from each node's state integrate xdot = f(x, u(t))
        with Radau (scipy, ``rtol``, the exact Jacobian) under ``controls(t) -> u`` to the
        next node and compare with the next node's state
        (:func:`musclesim.integrate.reference.integrate_intervals`). Returns ``defects``
        (intervals, nx), the largest per group (``max_q`` rad or m, ``max_qdot`` rad/s or m/s,
        ``max_activation``) with the state and time where each is, and ``trajectory`` (the
        piecewise re-simulation, ``samples`` points per interval)."""
        from ..integrate.reference import integrate_intervals

        t_nodes = np.asarray(t_nodes, float)
        x_nodes = np.asarray(x_nodes, float)
        f, jac = self.rhs_function, self.jacobian_function

        def rhs(t, x):
            return np.asarray(f(x, controls(t)), float).reshape(-1)

        def jacobian(t, x):
            return np.asarray(jac(x, controls(t)), float)

        scale = np.maximum(np.abs(x_nodes).max(axis=0), 1e-2)
        ends, ts, xs = integrate_intervals(rhs, jacobian, t_nodes, x_nodes, rtol=rtol,
                                           atol=rtol * scale, samples=samples)
        D = ends - x_nodes[1:]
        n, names = self.nq, self.state_names
        out: dict[str, Any] = {"intervals": int(D.shape[0]), "rtol": rtol, "defects": D}
        nm = len(self.muscles)
        groups = [("q", slice(0, n)), ("qdot", slice(n, 2 * n)),
                  ("activation", slice(2 * n, 2 * n + nm))]
        if self.tendon == "compliant":
            groups.append(("fiber", slice(2 * n + nm, len(names))))
        for group, sl in groups:
            block = np.abs(D[:, sl])
            k, i = np.unravel_index(int(np.argmax(block)), block.shape)
            out[f"max_{group}"] = float(block[k, i])
            out[f"worst_{group}"] = {"state": names[sl][i], "interval": int(k),
                                     "t": float(t_nodes[k])}
        t = np.concatenate([*ts, t_nodes[-1:]])
        X = np.vstack([*xs, ends[-1:]])
        U = np.array([controls(tk) for tk in t])
        out["trajectory"] = Trajectory(t, X, U, self.state_names, self.control_names)
        return out

    @cached_property
    def jacobian_function(self) -> ca.Function:
        """casadi Function (x, u) -> d xdot / dx."""
        x, u = self._symbols()
        J = ca.jacobian(self.rhs_function(x, u), x)
        return ca.Function("osim_rhs_jac", [x, u], [J], ["x", "u"], ["dxdot_dx"], {"cse": True})

    def simulate(self, x0: Sequence[float], control, duration: float, *,
                 samples: int = 201, rtol: float = 1e-8, atol: float = 1e-9,
                 name: str = "simulation") -> Trajectory:
        """Integrate xdot = f(x, u(t)) from ``x0`` over [0, ``duration``] s with Radau IIA
        (scipy's ``solve_ivp``, order 5, adaptive; the exact Jacobian from casadi): stiff
        contact and activation dynamics need an implicit method. ``control`` is a constant
        control vector or a callable u(t). Returns a Trajectory on ``samples`` equally spaced
        times with the tendon forces, contact forces (``contact/<name>/F{x,y,z}``) and COM as
        extras; raises UsageError if the integrator fails."""
        from scipy.integrate import solve_ivp

        x0 = np.asarray(x0, float).reshape(-1)
        if x0.size != len(self.state_names):
            raise UsageError(f"simulate: x0 has {x0.size} entries, the state has "
                             f"{len(self.state_names)}")
        if not (math.isfinite(duration) and duration > 0.0):
            raise UsageError(f"simulate: duration must be finite and > 0 s, got {duration}")
        nu = len(self.control_names)
        if callable(control):
            u_of = control
        else:
            u_const = np.broadcast_to(np.asarray(control, float), (nu,)).copy()

            def u_of(t: float) -> np.ndarray:
                return u_const
        f, jac = self.rhs_function, self.jacobian_function

        def rhs(t, x):
            return np.asarray(f(x, u_of(t)), float).reshape(-1)

        def jacobian(t, x):
            return np.asarray(jac(x, u_of(t)), float)

        t_eval = np.linspace(0.0, duration, samples)
        sol = solve_ivp(rhs, (0.0, duration), x0, method="Radau", jac=jacobian, rtol=rtol,
                        atol=atol, t_eval=t_eval)
        if not sol.success:
            raise UsageError(f"simulate: Radau failed at t = {sol.t[-1]:.4g} s: {sol.message}")
        X = sol.y.T
        U = np.array([u_of(t) for t in sol.t])
        return Trajectory(sol.t, X, U, self.state_names, self.control_names,
                          extra=self.extras(X, U), events={})

    def extras(self, X: np.ndarray, U: np.ndarray) -> dict[str, np.ndarray]:
        """Per-sample tendon forces (``tendon_force/<muscle>``, N), normalised fibre lengths
        (``fiber_length/<muscle>``), contact forces (``contact/<name>/F{x,y,z}``, N; a
        HuntCrossleyForce's per pair, ``contact/<force>/<sphere>/F{x,y,z}``), the
        CoordinateLimitForces' values (``limit_force/<name>``, N m or N) and COM
        (``com/{x,y,z}``, m) of states X (N, nx) and controls U (N, nu)."""
        out: dict[str, list] = {}
        for xk, uk in zip(X, U, strict=True):
            o = self.outputs(xk, uk)
            for m, F, ln in zip(self.muscle_names, o["tendon_forces"], o["fiber_lengths"],
                                strict=True):
                out.setdefault(f"tendon_force/{m}", []).append(F)
                out.setdefault(f"fiber_length/{m}", []).append(ln)
            for c, F in zip(self.contacts, o["contact_forces"], strict=True):
                for axis, value in zip("xyz", F, strict=True):
                    out.setdefault(f"contact/{c.name}/F{axis}", []).append(value)
            for c, F in zip(self.hunt_crossley, o["hunt_crossley_forces"], strict=True):
                for axis, value in zip("xyz", F, strict=True):
                    out.setdefault(f"contact/{c.name}/{c.sphere}/F{axis}", []).append(value)
            for lf, value in zip(self.limit_forces, o["limit_forces"], strict=True):
                out.setdefault(f"limit_force/{lf.name}", []).append(value)
            for axis, value in zip("xyz", o["com"], strict=True):
                out.setdefault(f"com/{axis}", []).append(value)
        return {k: np.array(v) for k, v in out.items()}

    def mirror_pairs(self, right: str = "_r", left: str = "_l") -> list[tuple[str, str]]:
        """Every (right, left) pair of coordinate names and of muscle names that differ only
        by the suffixes ``right`` and ``left``."""
        names = [*self.coordinate_names, *self.muscle_names]
        return [(n, n[:-len(right)] + left) for n in names
                if n.endswith(right) and n[:-len(right)] + left in names]

    def static_equilibrium(self, q_guess: Sequence[float], *,
                           fixed: dict[str, float] | None = None,
                           equal: Sequence[tuple[str, str]] = (),
                           bounds: dict[str, tuple[float, float]] | None = None,
                           posture_weight: float = 1e-2, tol: float = 1e-10
                           ) -> StaticEquilibrium:
        """A posture at rest with the least muscle effort that holds it: q, a, u_act solving

            min  sum a_k^2 + sum u_act^2 + posture_weight sum (q - q_guess)^2
            s.t. h(q, 0) = tau_muscles(q, 0, a) + tau_contact(q, 0) + tau_act(u_act)

        (every generalised force balanced at zero speed: qdd = 0, and with e = a the
        activations stay put), q in the coordinates' ranges, a in [minimum_activation, 1],
        ``fixed`` coordinates held at their values, each pair of names in ``equal`` (two
        coordinates, or two muscles' activations; :meth:`mirror_pairs` gives the left-right
        pairs) held equal, ``bounds`` narrowing coordinates' ranges (e.g. to anatomical
        ones: a file's ranges can be wide, and the least effort may then hang on passive
        forces at an end). The posture term picks one posture of the
        family the constraints leave (the pelvis may otherwise slide along the ground; keep it
        small). Solved by IPOPT on the casadi functions (exact derivatives). Raises UsageError
        if IPOPT does not converge."""
        q_guess = np.asarray(q_guess, float).reshape(-1)
        coords = self.coordinate_names
        if q_guess.size != self.nq:
            raise UsageError(f"static_equilibrium: q_guess has {q_guess.size} entries, the "
                             f"model has {self.nq} coordinates ({', '.join(coords)})")
        fixed = dict(fixed or {})
        for name in fixed:
            if name not in coords:
                raise UsageError(f"static_equilibrium: fixed names unknown coordinate "
                                 f"'{name}' ({closest(name, coords)})")
        nm, na = len(self.muscles), len(self.actuators)
        nf = nm if self.tendon == "compliant" else 0
        w = ca.SX.sym("w", self.nq + nm + na + nf)
        q, a = w[:self.nq], w[self.nq:self.nq + nm]
        ua, lm = w[self.nq + nm:self.nq + nm + na], w[self.nq + nm + na:]
        x = ca.vertcat(q, ca.DM.zeros(self.nq, 1), a, lm)
        u = ca.vertcat(ca.DM.zeros(nm, 1), ua)
        outs = self.outputs_function(x, u)
        residual = outs[3]
        index = {**{c: k for k, c in enumerate(coords)},
                 **{m: self.nq + k for k, m in enumerate(self.muscle_names)}}
        ties = []
        for pair in equal:
            bad = [n for n in pair if n not in index]
            if bad or len(pair) != 2:
                hint = closest(bad[0], list(index)) if bad else "two names"
                raise UsageError(f"static_equilibrium: equal pair {pair!r} must name two "
                                 f"coordinates or muscles ({hint})")
            ties.append(w[index[pair[0]]] - w[index[pair[1]]])
        scale = max(self.weight, 1.0)  # residuals in body weights
        g = ca.vertcat(residual / scale, *ties,
                       *([outs[5]] if nf else []))  # compliant: every fibre at rest
        cost = ca.sumsqr(a) + ca.sumsqr(ua) + posture_weight * ca.sumsqr(q - q_guess)
        lo = [self.skeleton.coordinates[c].range[0] for c in coords]
        up = [self.skeleton.coordinates[c].range[1] for c in coords]
        for name, (b_lo, b_up) in (bounds or {}).items():
            if name not in coords:
                raise UsageError(f"static_equilibrium: bounds names unknown coordinate "
                                 f"'{name}' ({closest(name, coords)})")
            k = coords.index(name)
            lo[k], up[k] = max(lo[k], float(b_lo)), min(up[k], float(b_up))
        for name, value in fixed.items():
            k = coords.index(name)
            lo[k] = up[k] = float(value)
        lo += [m.minimum_activation for m in self.muscles] + [act.min_control
                                                              for act in self.actuators]
        up += [1.0] * nm + [act.max_control for act in self.actuators]
        lo += [m.minimum_fiber_length / m.optimal_fiber_length for m in self.muscles][:nf]
        up += [2.0] * nf
        solver = ca.nlpsol("static_equilibrium", "ipopt", {"x": w, "f": cost, "g": g},
                           {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": tol,
                            "ipopt.constr_viol_tol": tol})
        w0 = np.concatenate([q_guess, np.full(nm, 0.05), np.zeros(na),
                             self.fiber_equilibrium(q_guess, np.full(nm, 0.05)) if nf else []])
        for name, value in fixed.items():
            w0[coords.index(name)] = float(value)
        sol = solver(x0=w0, lbx=lo, ubx=up, lbg=0.0, ubg=0.0)
        stats = solver.stats()
        wk = np.asarray(sol["x"], float).reshape(-1)
        res = np.asarray(sol["g"], float).reshape(-1)[:self.nq] * scale
        if not stats["success"]:
            raise UsageError(f"static_equilibrium: IPOPT did not converge "
                             f"({stats['return_status']}); the largest residual is "
                             f"{np.max(np.abs(res)):.3g} N or N m. Try another q_guess "
                             "or fewer fixed coordinates.")
        qk, ak = wk[:self.nq], wk[self.nq:self.nq + nm]
        uk, lk = wk[self.nq + nm:self.nq + nm + na], wk[self.nq + nm + na:]
        return StaticEquilibrium(state=self.state(qk, None, ak, lk if nf else None),
                                 control=np.concatenate([ak, uk]), residual=res,
                                 iterations=int(stats["iter_count"]))


@dataclass(frozen=True)
class StaticEquilibrium:
    """A posture at rest (:meth:`OsimSystem.static_equilibrium`): the state (zero speeds), the
    control that holds it (excitations = activations, the actuators' controls) and the
    residual generalised forces (N, N m) left by the solver."""

    state: np.ndarray
    control: np.ndarray
    residual: np.ndarray
    iterations: int


__all__ = ["ACTIVATION_SMOOTHING", "MODELLED_FORCES", "MUSCLE_CURVES", "CoordinateActuator",
           "CoordinateLimitForce", "OsimSystem", "StaticEquilibrium", "thelen_fiber_velocity"]
