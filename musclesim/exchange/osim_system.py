"""The equations of motion of a real OpenSim model: its skeleton, muscle paths, muscles,
contact spheres and coordinate actuators assembled into ``xdot = f(x, u)`` (Eq. 1) for the
optimal-control stack (:class:`~musclesim.ocp.problem.Problem`, any transcription).

An :class:`OsimSystem` is built from one ``.osim`` file by the readers of this package
(:func:`~musclesim.exchange.osim_skeleton.read_osim_skeleton`,
:func:`~musclesim.exchange.osim_paths.read_osim_paths`,
:func:`~musclesim.exchange.osim_muscles.read_osim_muscles`,
:func:`~musclesim.exchange.osim_contact.read_osim_hunt_crossley`, each checked against
OpenSim 4.6 in its own tests; the file's CoordinateLimitForces and CoordinateActuators are
read here), plus what a model file often lacks and a study adds: contact spheres
(:class:`~musclesim.exchange.osim_contact.SphereContact`, OpenSim's
``SmoothSphereHalfSpaceForce`` law) and :class:`CoordinateActuator` s (ideal torques on
coordinates no muscle crosses, e.g. gait10dof18musc's lumbar joint).

State and control (names as the jumper's, :class:`~musclesim.trajectory.Trajectory` columns)::

    x = [ q/<c> (independent coordinates c) | qdot/<c> | activation/<muscle>
          | norm_fiber_length/<muscle> (compliant tendons only) ]
    u = [ excitation/<muscle> | torque/<coordinate of each actuator> ]

Dynamics, per part:

* **Skeleton** (Eq. 29's A, B, C on the tree): M(q) qdd + h(q, qdot) = tau, with M, h by
  Featherstone's algorithms on the coupled tree (:class:`~musclesim.multibody.CoupledMultibody`:
  the knee translations are splines of the knee angle), tau the sum of the parts below.
* **Muscles** (rigid tendon, the formulation Moco's published 2-D walking study uses on this
  model, ``ModOpIgnoreTendonCompliance``): with l_MT(q) the path length and v_MT = dl_MT/dq
  qdot, the fibre of constant thickness h = l_M0 sin alpha_0 spans l_M = sqrt(h^2 + (l_MT -
  l_Ts)^2) (not below the muscle's minimum fibre length), cos alpha = (l_MT - l_Ts)/l_M, and its
  speed is v_M = cos alpha v_MT. The tendon force (= the fibre force along it) is

      F_T = F0 max(0, a f_L(l_M/l_M0) f_V(v_n) + f_PE(l_M/l_M0) + beta v_n) cos alpha,
      v_n = v_M / (v_max l_M0)   (lengthening positive),

  (the fibre pulls, never pushes: OpenSim's rigid-tendon Millard saturates a negative fibre
  force, which fast shortening with damping gives, at 0; ``force_smoothing`` w > 0, for an
  NLP, makes the floor (f + sqrt(f^2 + w^2))/2, :meth:`OsimSystem.smoothed`), with a read as max(a,
  minimum_activation) here and in the activation law, as OpenSim reads it (both measured
  against OpenSim 4.6 in tests/test_osim_system_opensim.py),

  with beta the file's ``fiber_damping`` (0.1 in gait10dof18musc) and the curves of
  ``curves``: ``"degroote2016"`` (default; :class:`~musclesim.model.curve_sets.DeGroote2016Curves`,
  closed forms, smooth: what Moco's ``ModOpReplaceMusclesWithDeGrooteFregly2016`` does before
  solving), or ``"file"``: the file's own class (Millard 2012 / Thelen 2003 with the file's curve
  properties, :attr:`~musclesim.exchange.osim_muscles.OsimMuscle.curves`). The joint torques are
  tau_muscle = R(q)^T F_T with R = -dl_MT/dq the moment arms (checked against OpenSim to 7e-16 m).
  ``tendon="compliant"`` makes each normalised fibre length l_M/l_M0 a state
  (``norm_fiber_length/<muscle>``, as Millard's elastic-tendon model): the tendon force is
  F0 f_T(l_T/l_Ts) with l_T = l_MT - l_M cos alpha (sin alpha = h/l_M), and the fibre velocity
  v_n solves a f_L f_V(v_n) + beta v_n = f_T / cos alpha - f_PE, unique because the damping
  beta > 0 makes the left side strictly rising (16 bisection steps and 3 Newton steps in the
  expression, :meth:`OsimSystem._fiber_velocity`; the fibre is held at its minimum length as
  OpenSim holds it). A Thelen2003Muscle has no damping: with ``curves="file"`` it gets
  OpenSim's explicit fibre velocity instead (below). With the De Groote curves the
  right-hand side is ~17k casadi instructions; with the file's Millard curves, whose Bezier
  curves are themselves inverted by bisection, ~1.1M (fine for a simulation, heavy for an
  NLP).
* **DeGrooteFregly2016Muscle** (the file's class, whatever ``curves``; ``curves="file"``
  gives its own curves, :class:`~musclesim.model.curve_sets.DeGroote2016Curves` with
  ``opensim_curves=True`` and the file's properties): OpenSim's own rules, not Millard's
  (:meth:`OsimSystem._degroote_muscle`): no minimum fibre length and no clamp, so a rigid
  tendon's l_M = sqrt(h^2 + (l_MT - l_Ts)^2) with cos alpha = (l_MT - l_Ts)/l_M, negative
  when the path is shorter than the tendon; the fibre force is not floored at 0 (a damped
  fibre can push, as in OpenSim); the activation is not clamped. With ``tendon="compliant"``
  the state stays the normalised fibre length (OpenSim's is the normalised tendon force,
  one-to-one with it for l_MT - l_T > 0), and the fibre velocity is OpenSim's explicit mode's,
  the closed-form f_V inverse of (f_T/cos alpha - f_PE)/(a f_L): the damping is not in it
  (OpenSim's fibre force then differs from its tendon force by beta v_n F0), so no damping
  is needed. The activation law below with b = the muscle's ``activation_dynamics_smoothing``
  (OpenSim's, default 0.1) in place of ``activation_smoothing``: OpenSim's own law is this
  smooth one.
* **Thelen2003Muscle, compliant tendon** (``tendon="compliant"`` with ``curves="file"``;
  :meth:`OsimSystem._thelen_compliant_muscle`): OpenSim 4.6's own rules, not the damped
  balance above (a Thelen fibre has no damping, and OpenSim 4.6 has no rigid-tendon
  Thelen2003Muscle). The activation is clamped to [minimum_activation, 1]; the state's fibre
  length to the minimum fibre length (the pennation model's h/sin alpha_max, 0 for an
  unpennated muscle), and alpha = asin(h/l_M) below alpha_max (alpha_max at and below the
  minimum); F_T = F0 f_T((l_MT - l_M cos alpha)/l_Ts). The fibre velocity is Thelen's explicit
  inverse of the force-velocity relation (OpenSim's ``calcdlceN``,
  :func:`thelen_fiber_velocity`) at the active fibre force F_a = f_T/cos alpha - f_PE with
  A = a f_L and c_a = 0.25 + 0.75 a::

      v_n = c_a (F_a - A)/b,
      b = A + F_a/Af (F_a <= A),   b = (2 + 2/Af)(Flen A - F_a)/(Flen - 1) (F_a > A)

  for 0 < F_a < t Flen A (t = ``fv_linear_extrap_threshold``), and outside that the tangent
  line at F_a = 0 (shortening: v_n = c_a (-1 + (1 + 1/Af) F_a/A)) or at F_a = t Flen A
  (lengthening), so every tendon force gives one finite velocity (no root-finding, no
  damping needed; far from equilibrium it reaches 1e3 to 1e5 m/s on leg6dof9musc, as in
  OpenSim). Where the state's fibre length is at or below the minimum and v_n <= 0 the
  fibre is held: v_n = 0 (OpenSim's ``isFiberStateClamped``; its f_V is then 1). The state
  derivative is v_n v_max (= d(l_M/l_M0)/dt, OpenSim's fibre-length derivative over l_M0).
  The file's Thelen properties (Af, Flen, the threshold, the curve shapes) are used as
  written. Checked against OpenSim 4.6 on leg6dof9musc (tests/test_osim_thelen_compliant.py,
  ``system_derivatives`` with compliant tendons: activations 0 to 1.3, fibres shortening and
  lengthening on every branch, tendons slack and at the toe's end, fibres at and below the
  minimum length, held and not): tendon forces within 2.1e-10 N, fibre lengths exact, fibre
  velocities within 4.2e-13 of the state's largest, accelerations within 2.2e-12 of the
  state's largest; :meth:`OsimSystem.fiber_equilibrium` within OpenSim's own
  computeInitialFiberEquilibrium tolerance (1e-8 F0; 5e-10 m). With ``curves="degroote2016"``
  a Thelen muscle is refused with a compliant tendon (undamped, and no inverse of its own).
  The law has kinks (at F_a = 0, A and t Flen A, at the held fibre, the tendon's slack and
  toe ends): fine for a simulation, not smooth for an NLP.
* **Activation**: OpenSim's first-order law (Millard's and Thelen's activation model; the file's
  ``activation_time_constant`` tau_a and ``deactivation_time_constant`` tau_d), with its switch
  between the two rates made smooth as De Groote et al. (2016) do::

      da/dt = (e - a) [ s / (tau_a (0.5 + 1.5 a)) + (1 - s) (0.5 + 1.5 a) / tau_d ],
      s = (1 + tanh(b (e - a))) / 2,   b = ``activation_smoothing`` (10, De Groote's value).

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
* **CoordinateLimitForce** (:class:`CoordinateLimitForce`; OpenSim 4.6's
  ``calcLimitForce``): with w = pi/180 for a rotational coordinate (OpenSim's motion type:
  its limits, transition, stiffnesses and damping are per degree in the file) and w = 1 for a
  translational or coupled one, q_up = w upper_limit, q_low = w lower_limit, K_u =
  upper_stiffness / w, K_l = lower_stiffness / w, b = damping / w, dq = w transition, and
  Simbody's smooth step S(y0, y1, x0, x1; x) (y0 up to x0, y1 from x1, between them
  y0 + (y1 - y0) u^3 (10 - 15 u + 6 u^2), u = (x - x0)/(x1 - x0))::

      k_u(q) = S(0, K_u, q_up, q_up + dq; q),   k_l(q) = S(K_l, 0, q_low - dq, q_low; q)
      f = -k_u (q - q_up) + k_l (q_low - q) - b (k_u / K_u + k_l / K_l) qdot

  on its coordinate (a dependent one's through the coupling, G^T; a locked one's is absorbed
  by the lock). The stiffness ramps up over the transition past each limit and the damping
  with it, so f is C2 in q. Outputs: ``limit_forces`` (f, whether or not it applies),
  ``limit_powers`` (the damping's dissipated power, OpenSim's ``getPowerDissipation``);
  extras ``limit_force/<name>``. ``compute_dissipation_energy`` is read, but its energy
  (OpenSim's extra state, which feeds nothing back) is not a state here: integrate
  ``limit_powers``. Properties are checked (ModelFileError naming the element or property,
  its line and what is valid): stiffnesses and transition > 0, damping >= 0, lower_limit <=
  upper_limit, a coordinate of the model and not a Ball/Free joint's rotation.
* **Coordinate actuators**: tau_k = F_opt,k u_k on their coordinate (OpenSim's
  ``CoordinateActuator``; control in [-1, 1] by default): the file's own (with their
  optimal force and control limits) and any added.

Any other force in the file's ForceSet (an ``ExpressionBasedCoordinateForce``, a
``PointActuator``, another muscle class, ...) raises one ModelFileError naming each with its
line, in file order, rather than being left out of the dynamics (:data:`MODELLED_FORCES`).

Checked against OpenSim 4.6 with every force of the file as written
(tests/test_osim_system_jumper.py, on a jumper-like synthetic model with six limit forces
and a HuntCrossleyForce, muscles off: OpenSim's Thelen2003Muscle has no rigid tendon):
limit forces exact, contact forces 1.5e-13, accelerations of every coordinate 9.3e-13. With
the muscles on as compliant Thelen muscles (``curves="file", tendon="compliant"``), see the
Thelen bullet above and docs/opensim.md.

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
from ..model.backend import CA
from ..model.curve_sets import DeGroote2016Curves, Thelen2003Curves
from ..trajectory import Trajectory
from .osim_contact import (
    HuntCrossleyContact,
    SphereContact,
    hunt_crossley_contact_forces_casadi,
    read_osim_hunt_crossley,
    sphere_contact_forces_casadi,
)
from .osim_muscles import OsimMuscle, read_osim_muscles
from .osim_paths import read_osim_paths
from .osim_skeleton import read_osim_skeleton

#: the muscle curve choices (module doc)
MUSCLE_CURVES = ("degroote2016", "file")
#: De Groote et al. (2016)'s steepness b of the activation switch (module doc)
ACTIVATION_SMOOTHING = 10.0
#: OpenSim's class name of a Thelen 2003 muscle
THELEN = "Thelen2003Muscle"
#: SimTK::Eps (the pennation model's "no pennation" test)
EPS = float(np.finfo(float).eps)
#: tendon models (module doc)
TENDONS = ("rigid", "compliant")
#: the compliant tendon's fibre-velocity solve: bisection steps on [-V, V] (normalised to
#: v_max l_M0), then Newton steps (:meth:`OsimSystem._fiber_velocity`); 2V/2^16 = 2.4e-4
FIBER_SPEED_BOUND = 8.0
BISECTIONS = 16
NEWTON_STEPS = 3


@dataclass(frozen=True)
class CoordinateActuator:
    """An ideal actuator on one coordinate: generalised force ``optimal_force`` x control
    (N m for a rotation, N for a translation), the control in [``min_control``,
    ``max_control``] (OpenSim's ``CoordinateActuator``)."""

    coordinate: str
    optimal_force: float
    min_control: float = -1.0
    max_control: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.optimal_force) and self.optimal_force > 0.0):
            raise UsageError(f"CoordinateActuator '{self.coordinate}': optimal_force must be "
                             f"finite and > 0, got {self.optimal_force}")
        if not self.min_control < self.max_control:
            raise UsageError(f"CoordinateActuator '{self.coordinate}': need min_control < "
                             f"max_control, got {self.min_control} and {self.max_control}")

    @property
    def control_name(self) -> str:
        return f"torque/{self.coordinate}"


def _step(y0: float, y1: float, x0: float, x1: float, x) -> Any:
    """Simbody's ``Function::Step`` (x0 < x1): y0 for x <= x0, y1 for x >= x1, between them
    y0 + (y1 - y0) s(u), u = (x - x0)/(x1 - x0), s(u) = u^3 (10 + u (6 u - 15)) (zero first
    and second derivatives at both ends), casadi."""
    u = (x - x0) * (1.0 / (x1 - x0))
    inside = y0 + (u * u * u * (10.0 + u * (6.0 * u - 15.0))) * (y1 - y0)
    return ca.if_else(x <= x0, y0, ca.if_else(x >= x1, y1, inside))


@dataclass(frozen=True)
class CoordinateLimitForce:
    """OpenSim's ``CoordinateLimitForce``: a spring and damper that act on one coordinate
    past its limits (module doc). The properties are the file's, in its units: for a
    rotational coordinate (OpenSim's motion type) the limits and the ``transition`` in
    degrees, the stiffnesses in N m/deg and the ``damping`` in N m s/deg; for a
    translational or coupled one in m, N/m and N s/m. ``motion_type`` is OpenSim's
    ("rotational", "translational" or "coupled"), ``line`` the element's line."""

    name: str
    coordinate: str
    upper_stiffness: float = 1.0
    upper_limit: float = 0.0
    lower_stiffness: float = 1.0
    lower_limit: float = 0.0
    damping: float = 0.001
    transition: float = 0.1
    compute_dissipation_energy: bool = False
    applies_force: bool = True
    motion_type: str = "rotational"
    line: int | None = None

    @property
    def scale(self) -> float:
        """w: pi/180 for a rotational coordinate (OpenSim's degrees), else 1."""
        return math.pi / 180.0 if self.motion_type == "rotational" else 1.0

    def force(self, q, qdot) -> tuple[Any, Any]:
        """(f, P_d) at the coordinate's value q and speed qdot (casadi; numbers give DM): the
        generalised force f and the power the damping dissipates P_d = -qdot f_damp >= 0
        (OpenSim's ``calcLimitForce`` and ``getPowerDissipation``; module doc)."""
        w = self.scale
        q_up, q_low = w * self.upper_limit, w * self.lower_limit
        k_up, k_low = self.upper_stiffness / w, self.lower_stiffness / w
        damp = self.damping / w
        K_up = _step(0.0, k_up, q_up, q_up + w * self.transition, q)
        K_low = _step(k_low, 0.0, q_low - w * self.transition, q_low, q)
        f_damp = -damp * (K_up / k_up + K_low / k_low) * qdot
        return -K_up * (q - q_up) + K_low * (q_low - q) + f_damp, -qdot * f_damp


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
        lengths ``fiber`` (module doc): ``tendon_forces`` F_T (n_muscles,), ``moment_arms`` R
        (n_muscles x nq), ``fiber_lengths`` l_M/l_M0 and ``fiber_rates`` d(l_M/l_M0)/dt (the
        compliant tendon's state derivative; for a rigid tendon the fibre's own rate)."""
        lengths = self.paths.casadi_lengths(q)
        rows = self._path_rows
        lmt = ca.vertcat(*[lengths[k] for k in rows])
        R = -ca.jacobian(lmt, q)
        vmt = -(R @ qdot)
        forces, lengths_n, rates = [], [], []
        for k, m in enumerate(self.muscles):
            c = self._curves(m)
            if m.is_degroote:
                force, ln, rate = self._degroote_muscle(m, c, lmt[k], vmt[k], a[k],
                                                        None if fiber is None else fiber[k])
                forces.append(force)
                lengths_n.append(ln)
                rates.append(rate)
                continue
            if m.kind == THELEN and self.tendon == "compliant":
                force, ln, rate = self._thelen_compliant_muscle(m, c, lmt[k], a[k], fiber[k])
                forces.append(force)
                lengths_n.append(ln)
                rates.append(rate)
                continue
            a_k = ca.fmax(a[k], m.minimum_activation)  # OpenSim's clamp
            h, lm0 = m.parallelogram_height, m.optimal_fiber_length
            vmax = m.max_contraction_velocity * lm0
            lmin = m.minimum_fiber_length
            if self.tendon == "rigid":
                along_min = math.sqrt(max(lmin * lmin - h * h, 0.0))
                along = ca.fmax(lmt[k] - m.tendon_slack_length, along_min)
                lm = ca.sqrt(h * h + along * along)
                cos_a = along / lm
                moving = ca.if_else(lmt[k] - m.tendon_slack_length > along_min, 1, 0)
                vn = cos_a * vmt[k] * moving / vmax
                ln = lm / lm0
                fibre = a_k * c.active_force_length(ln, CA) * self._fv(c, vn, a_k) \
                    + m.fiber_damping * vn
                if self.passive_fiber_forces:
                    fibre = fibre + c.passive_force_length(ln, CA)
                # a fibre pulls, never pushes (OpenSim's rigid-tendon Millard: fm = max(fm, 0))
                forces.append(m.max_isometric_force * self._floor(fibre) * cos_a)
                rates.append(vn * vmax / lm0)
            else:
                lm = ca.fmax(fiber[k] * lm0, lmin)
                ln = lm / lm0
                cos_a = ca.sqrt(1.0 - (h / lm) ** 2) if h > 0.0 else 1.0
                lt = lmt[k] - lm * cos_a
                ft = c.tendon_force_length(lt / m.tendon_slack_length, CA)
                passive = c.passive_force_length(ln, CA) if self.passive_fiber_forces else 0.0
                vn = self._fiber_velocity(c, m, a_k * c.active_force_length(ln, CA),
                                          ft / cos_a - passive)
                # held at the minimum fibre length (OpenSim's clamp): no further shortening
                vn = ca.if_else(ca.logic_and(fiber[k] * lm0 <= lmin, vn < 0), 0.0, vn)
                forces.append(m.max_isometric_force * ft)
                rates.append(vn * vmax / lm0)
            lengths_n.append(ln)
        return {"tendon_forces": ca.vertcat(*forces), "moment_arms": R,
                "fiber_lengths": ca.vertcat(*lengths_n), "fiber_rates": ca.vertcat(*rates)}

    def _degroote_muscle(self, m: OsimMuscle, c, lmt, vmt, a, fiber) -> tuple[Any, Any, Any]:
        """One DeGrooteFregly2016Muscle (module doc): (tendon force, l_M/l_M0, fibre rate).
        Rigid: l_M = sqrt(h^2 + (l_MT - l_Ts)^2), cos alpha = (l_MT - l_Ts)/l_M (negative when
        l_MT < l_Ts), v_M = cos alpha v_MT, F_T = F0 (a f_L f_V + f_PE + beta v_n) cos alpha,
        neither clamped nor floored. Compliant (OpenSim's explicit mode): f_V = (f_T/cos alpha
        - f_PE)/(a f_L), v_n = f_V^-1 of it in closed form (the damping is not in it),
        F_T = F0 f_T. The activation is used as it is (no minimum)."""
        h, lm0, lts = m.parallelogram_height, m.optimal_fiber_length, m.tendon_slack_length
        vmax = m.max_contraction_velocity * lm0
        passive_on = self.passive_fiber_forces
        if self.tendon == "rigid":
            along = lmt - lts
            lm = ca.sqrt(h * h + along * along)
            cos_a = along / lm
            vn = cos_a * vmt / vmax
            ln = lm / lm0
            fibre = a * c.active_force_length(ln, CA) * c.force_velocity(vn, CA) \
                + m.fiber_damping * vn
            if passive_on:
                fibre = fibre + c.passive_force_length(ln, CA)
            return m.max_isometric_force * fibre * cos_a, ln, vn * vmax / lm0
        lm = fiber * lm0
        ln = fiber
        cos_a = ca.sqrt(1.0 - (h / lm) ** 2) if h > 0.0 else 1.0
        ft = c.tendon_force_length((lmt - lm * cos_a) / lts, CA)
        passive = c.passive_force_length(ln, CA) if passive_on else 0.0
        fv = (ft / cos_a - passive) / (a * c.active_force_length(ln, CA))
        vn = c.force_velocity_inverse(fv, CA)
        return m.max_isometric_force * ft, ln, vn * vmax / lm0

    def _thelen_compliant_muscle(self, m: OsimMuscle, c, lmt, a, fiber) -> tuple[Any, Any, Any]:
        """One Thelen2003Muscle with a compliant tendon, as OpenSim 4.6's
        ``calcMuscleLengthInfo`` / ``calcFiberVelocityInfo`` compute it (module doc): (tendon
        force, l_M/l_M0, d(l_M/l_M0)/dt). The activation clamped to [minimum_activation, 1],
        the fibre length to the minimum fibre length; the fibre velocity Thelen's explicit
        inverse of the force-velocity relation (:func:`thelen_fiber_velocity`) at
        a f_L f_V = f_T/cos alpha - f_PE, and 0 where the state's fibre length is at or below
        the minimum and that velocity is <= 0 (OpenSim's ``isFiberStateClamped``)."""
        a = ca.fmin(ca.fmax(a, m.minimum_activation), 1.0)
        h, lm0 = m.parallelogram_height, m.optimal_fiber_length
        lmin = m.minimum_fiber_length
        lm = ca.fmax(fiber * lm0, lmin)
        ln = lm / lm0
        if m.pennation_angle_at_optimal > EPS:  # MuscleFixedWidthPennationModel's angle
            amax = m.maximum_pennation_angle
            sin_phi = h / lm
            inside = ca.if_else(sin_phi < math.sin(amax), ca.asin(ca.fmin(sin_phi, 1.0)), amax)
            phi = ca.if_else(lm > m.pennated_minimum_fiber_length, inside, amax)
            cos_a = ca.cos(phi)
        else:
            cos_a = 1.0
        ft = c.tendon_force_length((lmt - lm * cos_a) / m.tendon_slack_length, CA)
        passive = c.passive_force_length(ln, CA) if self.passive_fiber_forces else 0.0
        vn = thelen_fiber_velocity(c, a, c.active_force_length(ln, CA), ft / cos_a - passive)
        vn = ca.if_else(ca.logic_and(fiber * lm0 <= lmin, vn <= 0.0), 0.0, vn)
        return m.max_isometric_force * ft, ln, vn * m.max_contraction_velocity

    def _floor(self, f) -> Any:
        """max(f, 0), or with ``force_smoothing`` w > 0 the smooth (f + sqrt(f^2 + w^2))/2,
        above max(f, 0) by at most w/2 (at f = 0) and by w^2/(4 |f|) away from it."""
        w = self.force_smoothing
        if w == 0.0:
            return ca.fmax(f, 0.0)
        return 0.5 * (f + ca.sqrt(f * f + w * w))

    def smoothed(self, force_smoothing: float) -> OsimSystem:
        """The same system with the fibre-force floor smoothed over ``force_smoothing`` (F0
        units; module doc), for an NLP; 0 is OpenSim's exact max."""
        return OsimSystem(self.path, **self._options, force_smoothing=force_smoothing)

    @staticmethod
    def _fv(c, v, a) -> Any:
        """f_V(v); Thelen's depends on the activation too (v_max scaled by 0.25 + 0.75 a)."""
        if isinstance(c, Thelen2003Curves):
            return c.force_velocity(v, CA, activation=a)
        return c.force_velocity(v, CA)

    def _fiber_velocity(self, c, m: OsimMuscle, active, target) -> Any:
        """The normalised fibre velocity v solving g(v) = active f_V(v) + beta v = target
        (the compliant tendon's force balance along the fibre, module doc). g rises strictly
        when beta > 0 (every damped model), so the root is unique: :data:`BISECTIONS`
        bisection steps on [-V, V] (V = :data:`FIBER_SPEED_BOUND`), then :data:`NEWTON_STEPS`
        Newton steps, which carry the derivatives of the converged root (the pattern of the
        Millard curves' Bezier inversion, :mod:`musclesim.model.curve_sets`)."""
        beta = m.fiber_damping
        vs = ca.SX.sym("v")
        gs = active * c.force_velocity(vs, CA) + beta * vs - target
        dgs = ca.jacobian(gs, vs)
        lo, hi = -FIBER_SPEED_BOUND, FIBER_SPEED_BOUND
        lo_v, hi_v = ca.SX(lo), ca.SX(hi)
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo_v + hi_v)
            above = ca.substitute(gs, vs, mid) > 0
            hi_v = ca.if_else(above, mid, hi_v)
            lo_v = ca.if_else(above, lo_v, mid)
        v = 0.5 * (lo_v + hi_v)
        for _ in range(NEWTON_STEPS):
            v = v - ca.substitute(gs, vs, v) / ca.substitute(dgs, vs, v)
        return ca.fmin(ca.fmax(v, lo), hi)

    def activation_rate(self, a, e) -> Any:
        """da/dt of the smoothed first-order law (module doc), element-wise; a below a
        muscle's minimum_activation counts as that minimum (OpenSim's clamp; none for a
        DeGrooteFregly2016Muscle, whose switch steepness b is its own
        activation_dynamics_smoothing, OpenSim's law)."""
        ta = ca.DM([m.activation_time_constant for m in self.muscles])
        td = ca.DM([m.deactivation_time_constant for m in self.muscles])
        a = ca.fmax(a, ca.DM([m.minimum_activation if m.clamps_activation else -math.inf
                              for m in self.muscles]))
        b = ca.DM([m.activation_dynamics_smoothing if m.is_degroote
                   else self.activation_smoothing for m in self.muscles])
        s = 0.5 + 0.5 * ca.tanh(b * (e - a))
        g = 0.5 + 1.5 * a
        return (e - a) * (s / (ta * g) + (1 - s) * g / td)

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


def thelen_fiber_velocity(c: Thelen2003Curves, a, fal, fm) -> Any:
    """OpenSim 4.6's ``Thelen2003Muscle::calcdlceN`` in casadi: the normalised fibre velocity
    (v_M/(v_max l_M0), lengthening positive) at activation a, active force-length multiplier
    fal and active fibre force fm = a f_L f_V [F0] (module doc). With A = a fal, c_a = 0.25 +
    0.75 a, Af, Flen and the threshold t of ``c``: c_a (fm - A)/b, b = A + fm/Af (fm <= A) or
    (2 + 2/Af)(Flen A - fm)/(Flen - 1) (fm > A), for 0 < fm < t Flen A; outside, the tangent
    line of that at fm0 = 0 (shortening) or fm0 = t Flen A (lengthening). OpenSim's own
    algebra and branch tests, on fm rather than on f_V = fm/A."""
    af, flen, thresh = c.af, c.flen, c.fv_linear_extrap_threshold
    afl = a * fal
    scale = 0.25 + 0.75 * a
    ecc = 2.0 + 2.0 / af
    asy_e = afl * flen
    b_in = ca.if_else(fm <= afl, afl + fm / af, (ecc * (afl * flen - fm)) / (flen - 1.0))
    inside = scale * (fm - afl) / b_in
    concentric = fm <= 0.0
    fm0 = ca.if_else(concentric, 0.0, thresh * asy_e)
    b0 = ca.if_else(concentric, afl + fm0 / af, (ecc * (afl * flen - fm0)) / (flen - 1.0))
    db = ca.if_else(concentric, 1.0 / af, (ecc * (-1.0)) / (flen - 1.0))
    dlce0 = scale * (fm0 - afl) / b0
    slope = scale * 1.0 / b0 - (scale * (fm0 - afl) / (b0 * b0)) * db
    outside = dlce0 + slope * (fm - fm0)
    return ca.if_else(ca.logic_and(fm > 0.0, fm < asy_e * thresh), inside, outside)


#: the ForceSet classes OsimSystem models (module doc); any other force is refused by name
MODELLED_FORCES = ("Millard2012EquilibriumMuscle", "Thelen2003Muscle",
                   "DeGrooteFregly2016Muscle", "SmoothSphereHalfSpaceForce",
                   "CoordinateActuator", "HuntCrossleyForce", "CoordinateLimitForce")
#: a CoordinateLimitForce's properties with OpenSim 4.6's defaults (its constructProperties)
LIMIT_FORCE_PROPERTIES = {"upper_stiffness": 1.0, "upper_limit": 0.0, "lower_stiffness": 1.0,
                          "lower_limit": 0.0, "damping": 0.001, "transition": 0.1}
#: the child elements a CoordinateLimitForce may have
LIMIT_FORCE_PARTS = ("coordinate", *LIMIT_FORCE_PROPERTIES, "compute_dissipation_energy",
                     "appliesForce")


def _file_forces(path: Path, skeleton) -> tuple[list[CoordinateActuator],
                                                list[CoordinateLimitForce]]:
    """The file's CoordinateActuators and CoordinateLimitForces; one ModelFileError naming
    every other force of its ForceSet that OsimSystem would otherwise leave out silently
    (ExpressionBasedCoordinateForce, PointActuator, ...), with its line, in file order."""
    from .osim_skeleton import _Reader
    from .osim_xml import _objects, _text

    r = _Reader(path)
    actuators, limits, unread = [], [], []
    for fs in r.model.findall("ForceSet"):
        for force in _objects(r, fs):
            if force.tag not in MODELLED_FORCES:
                unread.append(force)
            elif force.tag == "CoordinateLimitForce":
                limits.append(_limit_force(r, force, skeleton))
            elif force.tag == "CoordinateActuator" and r.flag(force, "appliesForce", True):
                coordinate = (_text(force, "coordinate") or "").strip()

                def limit(tag: str, default: float, force=force) -> float:
                    text = (_text(force, tag) or "").strip()
                    try:  # OpenSim writes the unbounded defaults as -Inf / Inf
                        return float(text) if text else default
                    except ValueError:
                        raise r.error(force, f"<{tag}> = '{text}' is not a number",
                                      valid="a number, -Inf or Inf") from None
                actuators.append(CoordinateActuator(
                    coordinate, r.num(force, "optimal_force", 1.0),
                    limit("min_control", -math.inf), limit("max_control", math.inf)))
    if unread:
        rows = "\n  ".join(f"line {f.sourceline}: <{f.tag} name='{f.get('name')}'> "
                           f"({r.where(f)})" for f in unread)
        raise r.error(unread[0], f"{len(unread)} force(s) that OsimSystem does not model "
                      f"(they would be left out of the dynamics):\n  {rows}\n",
                      valid=", ".join(MODELLED_FORCES))
    return actuators, limits


def _motion_type(r, skeleton, coordinate: str) -> str:
    """OpenSim's motion type of a coordinate: for a CustomJoint, from the TransformAxes that
    name it (in the order rotation1..3, translation1..3): the last one whose function is a
    LinearFunction of slope +-1 makes it rotational (a rotation axis) or translational; a
    coordinate only in other functions is coupled (OpenSim's
    ``CustomJoint::constructCoordinates``). Other joints: their axes' kind."""
    from ..multibody.coupling import LinearFunction
    from .osim_skeleton import AXIS_NAMES, _names
    from .osim_xml import _elements, _text

    oc = skeleton.coordinates[coordinate]
    if oc.joint_type != "CustomJoint":
        return oc.kind
    joint = r.paths.get(f"/jointset/{oc.joint}")
    st = None if joint is None else joint.find("SpatialTransform")
    if st is None:
        return oc.kind
    axes = {ta.get("name"): ta for ta in _elements(st) if ta.tag == "TransformAxis"}
    kind = None
    for name in AXIS_NAMES:
        ta = axes.get(name)
        if ta is None or coordinate not in _names(_text(ta, "coordinates")):
            continue
        fn = r.function_child(ta, f"TransformAxis '{name}'")  # none: the identity
        if fn is None or (isinstance(fn, LinearFunction) and abs(fn.slope) == 1.0):
            kind = "rotational" if name.startswith("rotation") else "translational"
        elif kind is None:
            kind = "coupled"
    return kind or oc.kind


def _limit_force(r, el, skeleton) -> CoordinateLimitForce:
    """One CoordinateLimitForce element, every property checked (a ModelFileError names the
    element or property, its line and what is valid)."""
    from .osim_xml import _elements, _text

    name = el.get("name") or "CoordinateLimitForce"
    for sub in _elements(el):
        if sub.tag not in LIMIT_FORCE_PARTS:
            raise r.error(sub, f"CoordinateLimitForce '{name}': property <{sub.tag}> is not "
                          "one of OpenSim 4.6's", valid=", ".join(LIMIT_FORCE_PARTS))
    coordinate = (_text(el, "coordinate") or "").strip()
    coords = list(skeleton.coordinates)
    if coordinate not in coords:
        at = el.find("coordinate")
        raise r.error(el if at is None else at, f"CoordinateLimitForce '{name}': coordinate "
                      f"'{coordinate}' is not a coordinate of the model "
                      f"({closest(coordinate, coords) if coordinate else 'none given'})",
                      valid=", ".join(coords))
    for triple in skeleton.angular_velocity_coordinates:
        if coordinate in triple:
            raise r.error(el, f"CoordinateLimitForce '{name}' on '{coordinate}', a rotation "
                          "of a BallJoint or FreeJoint (whose OpenSim speed is an angular "
                          "velocity component, not the coordinate's rate)",
                          valid="a coordinate of any other joint")
    values = {k: r.num(el, k, d) for k, d in LIMIT_FORCE_PROPERTIES.items()}
    for key in ("upper_stiffness", "lower_stiffness", "transition"):
        if not values[key] > 0.0:
            why = ("OpenSim divides the damping's switch by it (0 gives NaN)"
                   if key.endswith("stiffness") else
                   "Simbody refuses a zero-length switch; a negative one reverses it")
            raise r.error(el.find(key) if el.find(key) is not None else el,
                          f"CoordinateLimitForce '{name}': <{key}> = {values[key]:g} ({why})",
                          valid="a number > 0")
    if values["damping"] < 0.0:
        raise r.error(el.find("damping"), f"CoordinateLimitForce '{name}': <damping> = "
                      f"{values['damping']:g} would feed energy in", valid="a number >= 0")
    if values["lower_limit"] > values["upper_limit"]:
        at = el.find("lower_limit")
        raise r.error(el if at is None else at, f"CoordinateLimitForce '{name}': lower_limit "
                      f"{values['lower_limit']:g} is above upper_limit "
                      f"{values['upper_limit']:g}", valid="lower_limit <= upper_limit")
    return CoordinateLimitForce(
        name, coordinate, **values,
        compute_dissipation_energy=r.flag(el, "compute_dissipation_energy", False),
        applies_force=r.flag(el, "appliesForce", True),
        motion_type=_motion_type(r, skeleton, coordinate), line=el.sourceline)


@dataclass(frozen=True)
class StaticEquilibrium:
    """A posture at rest (:meth:`OsimSystem.static_equilibrium`): the state (zero speeds), the
    control that holds it (excitations = activations, the actuators' controls) and the
    residual generalised forces (N, N m) left by the solver."""

    state: np.ndarray
    control: np.ndarray
    residual: np.ndarray
    iterations: int


__all__ = ["ACTIVATION_SMOOTHING", "MUSCLE_CURVES", "CoordinateActuator",
           "CoordinateLimitForce", "OsimSystem", "StaticEquilibrium", "thelen_fiber_velocity"]
