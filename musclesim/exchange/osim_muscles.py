"""Muscles of an OpenSim 4 model file: every ``Millard2012EquilibriumMuscle``,
``Thelen2003Muscle`` and ``DeGrooteFregly2016Muscle`` of its ForceSet, read with lxml (no
``opensim`` import), with its static equilibrium at a musculotendon length (from
:mod:`musclesim.exchange.osim_paths`). The three classes are three options of one Hill model
(curves, geometry rules, activation law, equilibrium), set by the class; their differences are
listed under "The three classes side by side" below and in docs/opensim.md.

What is read, per muscle (OpenSim 4.6 defaults where a property is absent):
``max_isometric_force`` F0, ``optimal_fiber_length`` lM0, ``tendon_slack_length`` lTs,
``pennation_angle_at_optimal`` α0, ``max_contraction_velocity``, ``ignore_tendon_compliance``
(false), ``minimum_activation`` (0.01), ``maximum_pennation_angle`` (acos 0.1), ``appliesForce``,
``activation_time_constant`` and ``deactivation_time_constant`` (Millard 0.01 and 0.04 s,
Thelen 0.015 and 0.05 s);
for Millard2012EquilibriumMuscle ``fiber_damping`` (0.1) and the properties of its
``ActiveForceLengthCurve``, ``FiberForceLengthCurve``, ``ForceVelocityCurve`` and
``TendonForceLengthCurve``; for Thelen2003Muscle ``FmaxTendonStrain``, ``FmaxMuscleStrain``,
``KshapeActive``, ``KshapePassive``, ``Af``, ``Flen`` and ``fv_linear_extrap_threshold``. They
become the fields of :class:`~musclesim.model.curve_sets.Millard2012Curves` and
:class:`~musclesim.model.curve_sets.Thelen2003Curves` (:attr:`OsimMuscle.curves`). What the two
published models override: gait10dof18musc's 18 Millard muscles set the active-force-length
``minimum_value`` to 0 (default 0.1) and restate the force-velocity defaults; leg6dof9musc's 9
Thelen muscles set FmaxTendonStrain 0.033, KshapeActive 0.5, KshapePassive 4, Af 0.3 and
Flen 1.8 (defaults 0.04, 0.45, 5, 0.25, 1.4). Both are supported, as is every other curve
property named above, except the three optional properties of the passive and tendon curves
(``stiffness_at_low_force``/``stiffness_at_one_norm_force``/``curviness`` and
``stiffness_at_one_norm_force``/``norm_force_at_toe_end``/``curviness``): OpenSim uses them only
when all three are given (else its fitted curve, the curve_sets defaults), so all three or
none are accepted and a partial set raises ModelFileError.

OpenSim's adjustments (Millard2012EquilibriumMuscle::extendFinalizeFromProperties), applied by
:attr:`OsimMuscle.curves`: a fibre damping below 0.001 is 0 (the undamped, "classic Hill"
model). The undamped elastic-tendon model raises the active curve's minimum value to at least
0.1 and each force-velocity slope at vmax to at least half the slope near vmax; every other
Millard (damped, or rigid tendon) sets the minimum value and both slopes at vmax to 0. So in
gait10dof18musc the damping decides the active curve: minimum 0 as written (damped), 0.1 if the
damping is switched off. Activation is clamped to [minimum_activation, 1] as OpenSim's
activation model does.

Geometry (OpenSim's MuscleFixedWidthPennationModel): constant thickness h = lM0 sin α0; the
pennation angle is asin(h/lM), or the maximum angle once lM is at or below the pennated minimum
fibre length h/sin(α_max) (0.01 lM0 if α_max = 0); α = 0 when α0 = 0. The tendon length is
lT = lMT - lM cos α. The fibre is not shorter than the minimum fibre length: Thelen's is the
pennated minimum, Millard's the largest of that, the active curve's
``min_norm_active_fiber_length`` times lM0, and SimTK's SignificantReal.

Static equilibrium (:meth:`OsimMuscle.equilibrium`: activation a, zero fibre velocity, so the
force-velocity multiplier is 1 and the damping force is 0; the damping changes the statics
only through the curve adjustments above): the fibre length lM solving

    F0 (a f_L(lM/lM0) + f_PE(lM/lM0)) cos α(lM) = F0 f_T((lMT - lM cos α(lM))/lTs),

found by bisection on [lM_min, lM_slack], where lM_slack = sqrt(h² + (lMT - lTs)²) makes the
tendon exactly slack (there the fibre side is >= 0 = the tendon side), to the last bit of lM.
If the fibre side already exceeds the tendon's at lM_min, there is no equilibrium in the
admissible range: OpenSim then puts the fibre at its minimum length (its
"Warning_FiberAtLowerBound"), and so does this (``at_minimum_fiber_length``), unless
``strict=True``, which raises :class:`~musclesim.errors.UsageError`. The tendon force is
F0 f_T(lT) at the solution. Rigid tendon (``ignore_tendon_compliance``, Millard only): lM =
sqrt(h² + (lMT - lTs)²) if lMT - lTs reaches the minimum fibre length along the tendon, else
the minimum fibre length, and the tendon force is the fibre force along the tendon, 0 at the
minimum fibre length (OpenSim's clamped fibre state).

OpenSim itself stops its Newton iteration once |fibre force along the tendon - tendon force|
< 1e-8 F0 (:data:`OPENSIM_TOLERANCE`; both classes' computeInitialFiberEquilibrium); this
module solves to rounding, so the two differ by up to that tolerance over the musculotendon
stiffness (tests/test_osim_muscles.py measures it).

DeGrooteFregly2016Muscle (OpenSim 4.6's DeGrooteFregly2016Muscle.cpp/.h, its behaviour
measured in tests/test_osim_degroote.py). Read: ``max_isometric_force`` (default 1000),
``optimal_fiber_length`` (0.1), ``tendon_slack_length`` (0.2), ``pennation_angle_at_optimal``
(0), ``max_contraction_velocity`` (10), ``ignore_tendon_compliance`` (false),
``ignore_activation_dynamics`` (false), ``appliesForce``, ``activation_time_constant`` (0.015
s), ``deactivation_time_constant`` (0.06 s), ``activation_dynamics_smoothing`` (0.1),
``default_activation`` (0.5), ``default_normalized_tendon_force`` (0.5), ``fiber_damping``
(0), ``tendon_compliance_dynamics_mode`` ("explicit"), and the curve properties
``tendon_strain_at_one_norm_force`` (0.049), ``passive_fiber_strain_at_one_norm_force`` (0.6),
``active_force_width_scale`` (1) and ``ignore_passive_fiber_force`` (false), which become the
fields of :class:`~musclesim.model.curve_sets.DeGroote2016Curves` with ``opensim_curves=True``
(OpenSim's unrounded f_L coefficients, its passive curve zero at 0.2 lM0). ``min_control`` and
``max_control`` are accepted and not used. Refused with a ModelFileError naming the property
and its line: OpenSim's own rules (time constants, smoothing, default activation > 0, default
tendon force in [0, 5], width scale >= 1, strains > 0, damping >= 0, pennation in [0, pi/2),
no ``optimal_force``), ``ignore_activation_dynamics`` true, a mode other than explicit or
implicit, and the implicit mode with a compliant tendon (its tendon-force derivative is a Moco
solver variable, not a derivative musclesim computes; with a rigid tendon the mode is unused
and accepted); any other element (a Millard property such as ``minimum_activation``) too.

The three classes side by side, as musclesim models them (each as OpenSim 4.6 computes it):

- Curves. Millard: quintic Bézier curves from the curve objects' properties, adjusted by the
  damping (above). Thelen: closed forms, its force-velocity relation depends on the
  activation. De Groote: closed forms (three Gaussians, an exponential passive curve that is
  0.018 at l = 1 and negative below l = 0.2, asinh force-velocity, exponential tendon with
  f_T(1) = 0, negative when slack).
- Geometry. Millard and Thelen: MuscleFixedWidthPennationModel with a maximum pennation angle
  and a minimum fibre length the fibre is held at (its velocity 0 there). De Groote: l_M =
  sqrt((l_MT - l_T)^2 + h^2), cos α = (l_MT - l_T)/l_M, no maximum angle, no minimum length,
  nothing held (:attr:`OsimMuscle.minimum_fiber_length` is only a bound for solvers: 0.2 lM0,
  OpenSim's documented domain, or h if larger).
- Fibre force. Millard: a f_L f_V + f_PE + β v_n; with a rigid tendon floored at 0. Thelen: no
  damping. De Groote: a f_L f_V + f_PE + β v_n, never floored (it pushes when f_V < 0, fibres
  shortening faster than v_max).
- Compliant tendon. Millard: the damped force balance solved for the fibre velocity (needs β
  > 0). De Groote, OpenSim's explicit mode: v_n = f_V^-1((f_T/cos α - f_PE)/(a f_L)) in closed
  form, the damping left out of it (so OpenSim's fibre force along the tendon exceeds its
  tendon force by β v_n F0 cos α); its state is the normalised tendon force, musclesim's the
  fibre length (one-to-one where l_MT > l_T).
- Activation. Millard and Thelen: a clamped to [minimum_activation, 1], OpenSim's sharp switch
  between tau_a (0.5 + 1.5 a) and tau_d/(0.5 + 1.5 a) (smoothed by OsimSystem's tanh, b = 10).
  De Groote: a not clamped, excitation not clamped, and OpenSim's own smooth law
  da/dt = (e - a) [s/(tau_a (0.5 + 1.5 a)) + (1 - s)(0.5 + 1.5 a)/tau_d], s = (1 + tanh(b (e -
  a)))/2 with b = ``activation_dynamics_smoothing`` (0.1 by default: nearly the mean of the two
  rates). OpenSim 4.6 keeps tau_a, tau_d and b of the first DeGrooteFregly2016Muscle it
  evaluates in a process for every other one (function-level statics in
  computeStateVariableDerivatives); musclesim uses each muscle's own and
  :func:`read_osim_muscles` notes a file whose De Groote muscles differ in them.
- Static equilibrium. Millard and Thelen: bisection on the fibre length, held at the minimum
  where there is none. De Groote: bisection on the normalised tendon force in [0, 5] F0, as
  OpenSim's computeInitialFiberEquilibrium (tolerance 1e-10 F0; musclesim goes to the last
  bit), and a UsageError where the residual has one sign at both ends (OpenSim throws there).

Other muscle classes (``Thelen2003Muscle`` with a rigid tendon, ...) raise
:class:`~musclesim.errors.ModelFileError` naming the element and its line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import UsageError
from ..model.curve_sets import DeGroote2016Curves, Millard2012Curves, Thelen2003Curves
from .osim_skeleton import _Reader
from .osim_xml import _elements, _objects

DEGROOTE = "DeGrooteFregly2016Muscle"
MUSCLE_TYPES = ("Millard2012EquilibriumMuscle", "Thelen2003Muscle", DEGROOTE)
"""The muscle classes read."""
OPENSIM_TOLERANCE = 1e-8
"""OpenSim's equilibrium tolerance, in units of F0 (it stops at |error| < 1e-8 F0 newtons)."""
MIN_NONZERO_DAMPING = 0.001
"""Millard fibre damping below this is 0 (OpenSim's MIN_NONZERO_DAMPING_COEFFICIENT)."""
SIGNIFICANT_REAL = float(np.finfo(float).eps) ** 0.875
"""SimTK::SignificantReal (eps^(7/8)), the floor of Millard's minimum fibre length."""

#: Millard2012Curves field <- (curve element, property)
MILLARD_CURVE_PROPERTIES: dict[str, tuple[str, str]] = {
    "active_min_norm_fiber_length": ("ActiveForceLengthCurve", "min_norm_active_fiber_length"),
    "active_transition_norm_fiber_length": ("ActiveForceLengthCurve",
                                            "transition_norm_fiber_length"),
    "active_max_norm_fiber_length": ("ActiveForceLengthCurve", "max_norm_active_fiber_length"),
    "active_shallow_ascending_slope": ("ActiveForceLengthCurve", "shallow_ascending_slope"),
    "active_minimum_value": ("ActiveForceLengthCurve", "minimum_value"),
    "passive_strain_at_zero_force": ("FiberForceLengthCurve", "strain_at_zero_force"),
    "passive_strain_at_one_norm_force": ("FiberForceLengthCurve", "strain_at_one_norm_force"),
    "passive_stiffness_at_low_force": ("FiberForceLengthCurve", "stiffness_at_low_force"),
    "passive_stiffness_at_one_norm_force": ("FiberForceLengthCurve",
                                            "stiffness_at_one_norm_force"),
    "passive_curviness": ("FiberForceLengthCurve", "curviness"),
    "fv_concentric_slope_at_vmax": ("ForceVelocityCurve", "concentric_slope_at_vmax"),
    "fv_concentric_slope_near_vmax": ("ForceVelocityCurve", "concentric_slope_near_vmax"),
    "fv_isometric_slope": ("ForceVelocityCurve", "isometric_slope"),
    "fv_eccentric_slope_at_vmax": ("ForceVelocityCurve", "eccentric_slope_at_vmax"),
    "fv_eccentric_slope_near_vmax": ("ForceVelocityCurve", "eccentric_slope_near_vmax"),
    "fv_max_eccentric_velocity_force_multiplier": ("ForceVelocityCurve",
                                                   "max_eccentric_velocity_force_multiplier"),
    "fv_concentric_curviness": ("ForceVelocityCurve", "concentric_curviness"),
    "fv_eccentric_curviness": ("ForceVelocityCurve", "eccentric_curviness"),
    "tendon_strain_at_one_norm_force": ("TendonForceLengthCurve", "strain_at_one_norm_force"),
    "tendon_stiffness_at_one_norm_force": ("TendonForceLengthCurve",
                                           "stiffness_at_one_norm_force"),
    "tendon_norm_force_at_toe_end": ("TendonForceLengthCurve", "norm_force_at_toe_end"),
    "tendon_curviness": ("TendonForceLengthCurve", "curviness"),
}
#: the optional curve properties OpenSim uses only all together (else its fitted curve)
OPTIONAL_GROUPS = {
    "FiberForceLengthCurve": ("passive_stiffness_at_low_force",
                              "passive_stiffness_at_one_norm_force", "passive_curviness"),
    "TendonForceLengthCurve": ("tendon_stiffness_at_one_norm_force",
                               "tendon_norm_force_at_toe_end", "tendon_curviness"),
}
#: Thelen2003Curves field <- Thelen2003Muscle property
THELEN_PROPERTIES = {
    "fmax_tendon_strain": "FmaxTendonStrain", "fmax_muscle_strain": "FmaxMuscleStrain",
    "kshape_active": "KshapeActive", "kshape_passive": "KshapePassive", "af": "Af",
    "flen": "Flen", "fv_linear_extrap_threshold": "fv_linear_extrap_threshold",
}
_COMMON = {"appliesForce", "GeometryPath", "optimal_force", "max_isometric_force",
           "optimal_fiber_length", "tendon_slack_length", "pennation_angle_at_optimal",
           "max_contraction_velocity", "ignore_tendon_compliance", "ignore_activation_dynamics",
           "activation_time_constant", "deactivation_time_constant", "minimum_activation",
           "maximum_pennation_angle", "min_control", "max_control", "default_activation",
           "default_fiber_length", "components"}
#: DeGroote2016Curves field <- DeGrooteFregly2016Muscle property (the same names), and the
#: OpenSim 4.6 defaults
DEGROOTE_CURVE_PROPERTIES: dict[str, float | bool] = {
    "tendon_strain_at_one_norm_force": 0.049, "passive_fiber_strain_at_one_norm_force": 0.6,
    "active_force_width_scale": 1.0, "ignore_passive_fiber_force": False}
#: DeGrooteFregly2016Muscle's ``tendon_compliance_dynamics_mode`` values
DEGROOTE_MODES = ("explicit", "implicit")
#: the fibre-length floor of DeGrooteFregly2016Muscle's documented domain [0.2, 1.8] lM0
#: (``getMinNormalizedFiberLength``; OpenSim does not enforce it)
DEGROOTE_MIN_NORM_FIBER_LENGTH = 0.2
#: its static equilibrium brackets the normalised tendon force in [0, 5]
#: (``getMin/MaxNormalizedTendonForce``)
DEGROOTE_TENDON_FORCE_RANGE = (0.0, 5.0)
_DEGROOTE_PARTS = {"appliesForce", "GeometryPath", "optimal_force", "max_isometric_force",
                   "optimal_fiber_length", "tendon_slack_length", "pennation_angle_at_optimal",
                   "max_contraction_velocity", "ignore_tendon_compliance",
                   "ignore_activation_dynamics", "min_control", "max_control",
                   "activation_time_constant", "deactivation_time_constant",
                   "default_activation", "default_normalized_tendon_force", "fiber_damping",
                   "tendon_compliance_dynamics_mode", "activation_dynamics_smoothing",
                   "components", *DEGROOTE_CURVE_PROPERTIES}
_PARTS = {"Millard2012EquilibriumMuscle": _COMMON | {"fiber_damping", *{
              v[0] for v in MILLARD_CURVE_PROPERTIES.values()}},
          "Thelen2003Muscle": _COMMON | set(THELEN_PROPERTIES.values()),
          DEGROOTE: _DEGROOTE_PARTS}
_CURVE_PARTS = {"components"}


@dataclass(frozen=True)
class MuscleEquilibrium:
    """A static equilibrium (arrays of the broadcast shape of lMT and a): lengths in m, the
    pennation angle in rad, forces in N, multipliers and normalised forces per F0."""

    musculotendon_length: np.ndarray
    activation: np.ndarray  #: after clamping to [minimum_activation, 1]
    fiber_length: np.ndarray
    normalized_fiber_length: np.ndarray
    pennation_angle: np.ndarray
    tendon_length: np.ndarray
    tendon_force: np.ndarray
    normalized_tendon_force: np.ndarray
    active_force_length: np.ndarray  #: f_L(lM/lM0)
    passive_force: np.ndarray  #: f_PE(lM/lM0)
    fiber_force_along_tendon: np.ndarray  #: F0 (a f_L + f_PE) cos α
    #: no equilibrium above the minimum fibre length: the fibre is held there (OpenSim too)
    at_minimum_fiber_length: np.ndarray


@dataclass(frozen=True)
class OsimMuscle:
    """One muscle of an .osim ForceSet (module doc). ``curve_parameters`` are the curve
    properties as written (file or OpenSim default), before OpenSim's damping-dependent
    adjustments, which :attr:`curves` applies."""

    name: str
    kind: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle_at_optimal: float
    max_contraction_velocity: float
    ignore_tendon_compliance: bool = False
    fiber_damping: float = 0.0  #: as written (Millard; 0 for Thelen)
    minimum_activation: float = 0.01
    maximum_pennation_angle: float = math.acos(0.1)
    applies_force: bool = True
    #: first-order activation dynamics (OpenSim 4.6 defaults: Millard 0.01/0.04 s, Thelen
    #: 0.015/0.05 s)
    activation_time_constant: float = 0.01
    deactivation_time_constant: float = 0.04
    curve_parameters: dict[str, float | None] = field(default_factory=dict)
    line: int | None = None
    #: DeGrooteFregly2016Muscle only (None for the other classes): the steepness b of its
    #: smooth activation switch (OpenSim 4.6 default 0.1), its tendon_compliance_dynamics_mode
    #: ("explicit"), default_activation (0.5) and default_normalized_tendon_force (0.5)
    activation_dynamics_smoothing: float | None = None
    tendon_compliance_dynamics_mode: str | None = None
    default_activation: float | None = None
    default_normalized_tendon_force: float | None = None
    #: OpenSim's ignore_activation_dynamics (only false is modelled)
    ignore_activation_dynamics: bool = False
    #: OpenSim's optimal_force, when the file gives it (DeGrooteFregly2016Muscle refuses it)
    optimal_force: float | None = None

    # --- OpenSim's derived properties -------------------------------------------------------

    @property
    def is_degroote(self) -> bool:
        """A DeGrooteFregly2016Muscle (its own geometry, activation and equilibrium rules)."""
        return self.kind == DEGROOTE

    @property
    def clamps_activation(self) -> bool:
        """Whether OpenSim reads the activation as max(a, minimum_activation): Millard and
        Thelen do; DeGrooteFregly2016Muscle takes the activation state as it is."""
        return not self.is_degroote

    @property
    def uses_fiber_damping(self) -> bool:
        """Millard's damped model (damping >= 0.001); always False for Thelen."""
        return self.kind == "Millard2012EquilibriumMuscle" and (
            self.fiber_damping >= MIN_NONZERO_DAMPING)

    @cached_property
    def curves(self) -> Millard2012Curves | Thelen2003Curves | DeGroote2016Curves:
        """The curves OpenSim evaluates, with its adjustments (module doc)."""
        if self.is_degroote:
            return DeGroote2016Curves(opensim_curves=True, **self.curve_parameters)
        if self.kind == "Thelen2003Muscle":
            return Thelen2003Curves(**self.curve_parameters)
        p = dict(self.curve_parameters)
        if not self.ignore_tendon_compliance and not self.uses_fiber_damping:
            p["active_minimum_value"] = max(float(p.get("active_minimum_value", 0.1)), 0.1)
            for at, near in (("fv_concentric_slope_at_vmax", "fv_concentric_slope_near_vmax"),
                             ("fv_eccentric_slope_at_vmax", "fv_eccentric_slope_near_vmax")):
                near_value = float(p.get(near) or getattr(Millard2012Curves, near))
                p[at] = max(float(p.get(at) or 0.0), 0.5 * near_value)
        else:
            p["active_minimum_value"] = 0.0
            p["fv_concentric_slope_at_vmax"] = 0.0
            p["fv_eccentric_slope_at_vmax"] = 0.0
        return Millard2012Curves(**p)

    @property
    def parallelogram_height(self) -> float:
        """h = lM0 sin α0, the pennation model's constant height (fibre thickness)."""
        return self.optimal_fiber_length * math.sin(self.pennation_angle_at_optimal)

    @property
    def pennated_minimum_fiber_length(self) -> float:
        """h/sin(α_max), or 0.01 lM0 when α_max = 0 (the pennation model's minimum)."""
        if self.maximum_pennation_angle > SIGNIFICANT_REAL:
            return self.parallelogram_height / math.sin(self.maximum_pennation_angle)
        return 0.01 * self.optimal_fiber_length

    @property
    def minimum_fiber_length(self) -> float:
        """OpenSim's ``getMinimumFiberLength`` (module doc)."""
        if self.is_degroote:
            return max(DEGROOTE_MIN_NORM_FIBER_LENGTH * self.optimal_fiber_length,
                       self.parallelogram_height)
        pennated = self.pennated_minimum_fiber_length
        if self.kind == "Thelen2003Muscle":
            return pennated
        curves = self.curves
        assert isinstance(curves, Millard2012Curves)
        active = curves.active_min_norm_fiber_length * self.optimal_fiber_length
        return max(SIGNIFICANT_REAL, active, pennated)

    def pennation_angle(self, fiber_length: ArrayLike) -> np.ndarray:
        """OpenSim's ``calcPennationAngle`` (module doc), element-wise."""
        lm = np.asarray(fiber_length, float)
        if not self.pennation_angle_at_optimal > float(np.finfo(float).eps):
            return np.zeros_like(lm)
        if self.is_degroote:  # asin(h/lM), no maximum angle
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.arcsin(self.parallelogram_height / lm)
        amax = self.maximum_pennation_angle
        with np.errstate(divide="ignore", invalid="ignore"):
            s = self.parallelogram_height / lm
            phi = np.where(s < math.sin(amax), np.arcsin(np.minimum(s, 1.0)), amax)
        return np.where(lm > self.pennated_minimum_fiber_length, phi, amax)

    def clamp_activation(self, activation: ArrayLike) -> np.ndarray:
        """Activation in [minimum_activation, 1] (OpenSim's ``clampActivation``); a
        DeGrooteFregly2016Muscle's as it is (OpenSim does not clamp it)."""
        if not self.clamps_activation:
            return np.asarray(activation, float)
        return np.clip(np.asarray(activation, float), self.minimum_activation, 1.0)

    # --- equilibrium --------------------------------------------------------------------------

    def _fiber_side(self, lm: np.ndarray, a: np.ndarray) -> np.ndarray:
        """F0 (a f_L + f_PE) cos α at fibre length lm."""
        ln = lm / self.optimal_fiber_length
        c = self.curves
        return self.max_isometric_force * (a * c.active_force_length(ln)
                                           + c.passive_force_length(ln)) * np.cos(
            self.pennation_angle(lm))

    def _tendon_side(self, lmt: np.ndarray, lm: np.ndarray) -> np.ndarray:
        lt = lmt - lm * np.cos(self.pennation_angle(lm))
        return self.max_isometric_force * self.curves.tendon_force_length(
            lt / self.tendon_slack_length)

    def _residual(self, lmt: np.ndarray, lm: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Fibre force along the tendon minus tendon force [N]."""
        return self._fiber_side(lm, a) - self._tendon_side(lmt, lm)

    def _solve(self, lmt: np.ndarray, a: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               f_lo: np.ndarray, f_hi: np.ndarray, todo: np.ndarray) -> np.ndarray:
        """The root of the residual in [lo, hi] where ``todo`` (f_lo < 0 <= f_hi there):
        Illinois regula falsi with a bisection every fourth step, to the last bit."""
        eps = float(np.finfo(float).eps)
        side = np.zeros_like(lo)  # which end moved last: -1 lo, +1 hi
        for it in range(400):
            live = todo & (hi - lo > 4.0 * eps * hi) & (f_hi != 0.0)
            if not live.any():
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                x = hi - f_hi * (hi - lo) / (f_hi - f_lo)
            inside = (x > lo) & (x < hi)
            x = np.where(inside & (it % 4 != 3), x, 0.5 * (lo + hi))
            x = np.where(live, x, lo)
            fx = self._residual(lmt, x, a)
            left = live & (fx < 0.0)
            right = live & ~(fx < 0.0)
            f_hi = np.where(left & (side < 0), 0.5 * f_hi, f_hi)
            f_lo = np.where(right & (side > 0), 0.5 * f_lo, f_lo)
            lo, f_lo = np.where(left, x, lo), np.where(left, fx, f_lo)
            hi, f_hi = np.where(right, x, hi), np.where(right, fx, f_hi)
            side = np.where(left, -1.0, np.where(right, 1.0, side))
        r_lo = np.abs(self._residual(lmt, lo, a))
        r_hi = np.abs(self._residual(lmt, hi, a))
        return np.where(r_lo < r_hi, lo, hi)

    def equilibrium(self, musculotendon_length: ArrayLike, activation: ArrayLike, *,
                    strict: bool = False) -> MuscleEquilibrium:
        """The static equilibrium at musculotendon lengths lMT [m] and activations a
        (broadcast; module doc). ``strict``: raise UsageError where no equilibrium exists above
        the minimum fibre length instead of holding the fibre there as OpenSim does."""
        lmt_in, a_in = np.broadcast_arrays(np.asarray(musculotendon_length, float),
                                           np.asarray(activation, float))
        lmt = lmt_in.astype(float).ravel()
        a = self.clamp_activation(a_in).ravel()
        if not np.all(np.isfinite(lmt)) or not np.all(np.isfinite(a)):
            raise UsageError(f"muscle '{self.name}': the musculotendon lengths and activations "
                             "must be finite")
        if self.is_degroote:
            return self._degroote_equilibrium(lmt, a, lmt_in.shape)
        h, lts = self.parallelogram_height, self.tendon_slack_length
        lmin = self.minimum_fiber_length
        lmin_along = lmin * math.cos(float(self.pennation_angle(lmin)))
        along = lmt - lts
        rigid_lm = np.where(along >= lmin_along, np.sqrt(h * h + along * along), lmin)
        if self.ignore_tendon_compliance:
            lm = np.maximum(rigid_lm, lmin)
            clamped = lm <= lmin
        else:
            lo = np.full_like(lmt, lmin)
            hi = np.maximum(rigid_lm, lmin)
            f_lo = self._residual(lmt, lo, a)
            f_hi = self._residual(lmt, hi, a)
            clamped = f_lo >= 0.0
            lm = self._solve(lmt, a, lo, hi, f_lo, f_hi, ~clamped)
            lm = np.where(clamped, lmin, lm)
            clamped = clamped | (lm <= lmin)  # OpenSim's clamped fibre state (lM <= minimum)
        if strict and clamped.any():
            k = int(np.flatnonzero(clamped)[0])
            raise UsageError(
                f"muscle '{self.name}': no static equilibrium at lMT = {lmt[k]:.6g} m, "
                f"activation {a[k]:.6g}: the fibre force along the tendon exceeds the tendon "
                f"force already at the minimum fibre length {lmin:.6g} m (OpenSim holds the "
                "fibre there)")
        phi = self.pennation_angle(lm)
        lt = lmt - lm * np.cos(phi)
        ln = lm / self.optimal_fiber_length
        fal = np.asarray(self.curves.active_force_length(ln), float)
        fpe = np.asarray(self.curves.passive_force_length(ln), float)
        fm_at = self.max_isometric_force * (a * fal + fpe) * np.cos(phi)
        if self.ignore_tendon_compliance:
            fse = np.where(clamped, 0.0, np.maximum(fm_at, 0.0) / self.max_isometric_force)
        else:
            fse = np.asarray(self.curves.tendon_force_length(lt / lts), float)
        shape = lmt_in.shape

        def out(x: Any) -> np.ndarray:
            return np.asarray(x, float).reshape(shape)

        return MuscleEquilibrium(
            musculotendon_length=out(lmt), activation=out(a), fiber_length=out(lm),
            normalized_fiber_length=out(ln), pennation_angle=out(phi), tendon_length=out(lt),
            tendon_force=out(self.max_isometric_force * fse), normalized_tendon_force=out(fse),
            active_force_length=out(fal), passive_force=out(fpe),
            fiber_force_along_tendon=out(fm_at),
            at_minimum_fiber_length=np.asarray(clamped, bool).reshape(shape))

    def _degroote_lengths(self, lmt: np.ndarray, ft: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """DeGrooteFregly2016Muscle's geometry at a normalised tendon force ft (None: rigid):
        (tendon length, fibre length, cos of the pennation angle)."""
        h, lts = self.parallelogram_height, self.tendon_slack_length
        curves = self.curves
        assert isinstance(curves, DeGroote2016Curves)
        lt = np.full_like(lmt, lts) if ft is None else lts * curves.tendon_force_length_inverse(ft)
        along = lmt - lt
        lm = np.sqrt(along * along + h * h)
        with np.errstate(divide="ignore", invalid="ignore"):
            return lt, lm, along / lm

    def _degroote_fiber_side(self, lm: np.ndarray, cos_a: np.ndarray,
                             a: np.ndarray) -> np.ndarray:
        """(a f_L + f_PE) cos α at rest [F0]."""
        ln = lm / self.optimal_fiber_length
        c = self.curves
        return (a * c.active_force_length(ln) + c.passive_force_length(ln)) * cos_a

    def _degroote_equilibrium(self, lmt: np.ndarray, a: np.ndarray,
                              shape: tuple[int, ...]) -> MuscleEquilibrium:
        """DeGrooteFregly2016Muscle's static equilibrium (module doc): rigid, the fibre of the
        slack tendon; compliant, the normalised tendon force f in [0, 5] with f = (a f_L +
        f_PE) cos α, by bisection to the last bit from OpenSim's bracket (so the root
        OpenSim's own bisection approaches); UsageError where the residual has one sign at
        both ends (OpenSim throws there)."""
        f0 = self.max_isometric_force
        if self.ignore_tendon_compliance:
            lt, lm, cos_a = self._degroote_lengths(lmt, None)
            fse = self._degroote_fiber_side(lm, cos_a, a)
        else:
            lo = np.full_like(lmt, DEGROOTE_TENDON_FORCE_RANGE[0])
            hi = np.full_like(lmt, DEGROOTE_TENDON_FORCE_RANGE[1])

            def residual(f: np.ndarray) -> np.ndarray:
                _, lm_f, cos_f = self._degroote_lengths(lmt, f)
                return f - self._degroote_fiber_side(lm_f, cos_f, a)

            r_lo, r_hi = residual(lo), residual(hi)
            bad = ~(r_lo * r_hi < 0.0)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise UsageError(
                    f"muscle '{self.name}': no static equilibrium at lMT = {lmt[k]:.6g} m, "
                    f"activation {a[k]:.6g}: tendon force minus fibre force along the tendon "
                    f"is {r_lo[k]:.6g} F0 at tendon force 0 and {r_hi[k]:.6g} F0 at 5 F0 "
                    "(OpenSim's DeGrooteFregly2016Muscle throws 'Function has same sign at "
                    "bounds' there)")
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                live = (mid > lo) & (mid < hi)
                if not live.any():
                    break
                r_mid = residual(mid)
                left = (r_mid * r_lo < 0.0) & live  # OpenSim's rule: the root is left of mid
                right = ~left & live
                hi = np.where(left, mid, hi)
                lo, r_lo = np.where(right, mid, lo), np.where(right, r_mid, r_lo)
            fse = 0.5 * (lo + hi)
            lt, lm, cos_a = self._degroote_lengths(lmt, fse)
        ln = lm / self.optimal_fiber_length
        fal = np.asarray(self.curves.active_force_length(ln), float)
        fpe = np.asarray(self.curves.passive_force_length(ln), float) + 0.0 * ln

        def out(x: Any) -> np.ndarray:
            return np.asarray(x, float).reshape(shape)

        return MuscleEquilibrium(
            musculotendon_length=out(lmt), activation=out(a), fiber_length=out(lm),
            normalized_fiber_length=out(ln), pennation_angle=out(self.pennation_angle(lm)),
            tendon_length=out(lt), tendon_force=out(f0 * fse),
            normalized_tendon_force=out(fse), active_force_length=out(fal),
            passive_force=out(fpe), fiber_force_along_tendon=out(f0 * (a * fal + fpe) * cos_a),
            at_minimum_fiber_length=np.zeros(shape, bool))

    def variant(self, **changes: Any) -> OsimMuscle:
        """A copy with some fields changed (e.g. ``fiber_damping=0.0``,
        ``ignore_tendon_compliance=True``), checked as the reader checks them."""
        m = replace(self, **changes)
        _check(m, None, None)
        return m


@dataclass
class OsimMuscles:
    """The muscles of a model, in ForceSet order."""

    source: str
    muscles: list[OsimMuscle]
    notes: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.muscles]

    def muscle(self, name: str) -> OsimMuscle:
        for m in self.muscles:
            if m.name == name:
                return m
        raise KeyError(f"no muscle named '{name}'; valid: {', '.join(self.names)}")

    def equilibria(self, musculotendon_lengths: ArrayLike, activation: ArrayLike, *,
                   strict: bool = False) -> list[MuscleEquilibrium]:
        """Every muscle's equilibrium; the last axis of ``musculotendon_lengths`` has one
        entry per muscle, in :attr:`names` order, and ``activation`` broadcasts against it
        (a scalar, one per row with a trailing axis of 1, or one per muscle and row)."""
        lmt = np.asarray(musculotendon_lengths, float)
        if lmt.shape[-1:] != (len(self.muscles),):
            raise UsageError(f"musculotendon_lengths: last axis must have "
                             f"{len(self.muscles)} entries (one per muscle), got shape "
                             f"{lmt.shape}")
        try:
            a = np.broadcast_to(np.asarray(activation, float), lmt.shape)
        except ValueError:
            raise UsageError(f"activation of shape {np.shape(activation)} does not broadcast "
                             f"against musculotendon_lengths of shape {lmt.shape}") from None
        return [m.equilibrium(lmt[..., k], a[..., k], strict=strict)
                for k, m in enumerate(self.muscles)]


# --- reading ------------------------------------------------------------------------------------


def _check(m: OsimMuscle, r: _Reader | None, el: Any) -> None:
    def fail(problem: str, valid: str, tag: str | None = None) -> None:
        if r is not None:
            at = el.find(tag) if tag is not None else None
            raise r.error(el if at is None else at, f"muscle '{m.name}': {problem}",
                          valid=valid)
        raise UsageError(f"muscle '{m.name}': {problem}; valid: {valid}")

    if m.is_degroote:
        _check_degroote(m, fail)

    for name in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                 "max_contraction_velocity"):
        if not getattr(m, name) > 0.0:
            fail(f"{name} = {getattr(m, name)}", "> 0")
    for name in ("activation_time_constant", "deactivation_time_constant"):
        if not getattr(m, name) > 0.0:
            fail(f"{name} = {getattr(m, name)} s", "> 0 s")
    if not 0.0 <= m.pennation_angle_at_optimal < math.pi / 2:
        fail(f"pennation_angle_at_optimal = {m.pennation_angle_at_optimal}", "[0, pi/2)")
    if not 0.0 <= m.maximum_pennation_angle <= math.pi / 2:
        fail(f"maximum_pennation_angle = {m.maximum_pennation_angle}", "[0, pi/2]")
    if m.is_degroote:
        pass
    elif m.kind == "Thelen2003Muscle":
        if m.ignore_tendon_compliance:
            fail("ignore_tendon_compliance = true on a Thelen2003Muscle",
                 "false (the rigid tendon is read for Millard2012EquilibriumMuscle only)")
        if m.minimum_activation < 0.01:
            fail(f"minimum_activation = {m.minimum_activation}", ">= 0.01 (OpenSim's rule)")
    else:
        if not m.fiber_damping >= 0.0:
            fail(f"fiber_damping = {m.fiber_damping}", ">= 0")
        if not m.ignore_tendon_compliance and not m.uses_fiber_damping and (
                m.minimum_activation < 0.01):
            fail(f"minimum_activation = {m.minimum_activation} with the undamped elastic "
                 "tendon", ">= 0.01 (OpenSim's rule)")
        if m.minimum_activation < 0.0:
            fail(f"minimum_activation = {m.minimum_activation}", ">= 0")
    try:
        _ = m.curves
    except UsageError as exc:
        fail(f"curve parameters: {exc}", "OpenSim's curve rules")


def _check_degroote(m: OsimMuscle, fail: Any) -> None:
    """DeGrooteFregly2016Muscle's own rules (its extendFinalizeFromProperties in OpenSim 4.6)
    and what musclesim does not model; ``fail(problem, valid, tag)``."""
    if m.optimal_force is not None:
        fail(f"optimal_force = {m.optimal_force} on a DeGrooteFregly2016Muscle",
             "no optimal_force (OpenSim refuses it for this class: it uses "
             "max_isometric_force)", "optimal_force")
    if m.ignore_activation_dynamics:
        fail("ignore_activation_dynamics = true", "false (musclesim models the activation "
             "dynamics)", "ignore_activation_dynamics")
    mode = m.tendon_compliance_dynamics_mode
    if mode not in DEGROOTE_MODES:
        fail(f"tendon_compliance_dynamics_mode = '{mode}'", ", ".join(DEGROOTE_MODES),
             "tendon_compliance_dynamics_mode")
    if mode == "implicit" and not m.ignore_tendon_compliance:
        fail("tendon_compliance_dynamics_mode = 'implicit' with a compliant tendon",
             "'explicit' (the implicit form's tendon-force derivative is a solver variable "
             "in Moco, not a state derivative musclesim computes), or "
             "ignore_tendon_compliance = true", "tendon_compliance_dynamics_mode")
    b = m.activation_dynamics_smoothing
    if not (b is not None and math.isfinite(b) and b > 0.0):
        fail(f"activation_dynamics_smoothing = {b}", "> 0 (OpenSim's rule)",
             "activation_dynamics_smoothing")
    if not (m.default_activation is not None and m.default_activation > 0.0):
        fail(f"default_activation = {m.default_activation}", "> 0 (OpenSim's rule)",
             "default_activation")
    f = m.default_normalized_tendon_force
    if not (f is not None and 0.0 <= f <= 5.0):
        fail(f"default_normalized_tendon_force = {f}", "[0, 5] (OpenSim's rule)",
             "default_normalized_tendon_force")
    if not m.fiber_damping >= 0.0:
        fail(f"fiber_damping = {m.fiber_damping}", ">= 0 (OpenSim's rule)", "fiber_damping")
    if not 0.0 <= m.pennation_angle_at_optimal <= math.pi / 2 - SIGNIFICANT_REAL:
        fail(f"pennation_angle_at_optimal = {m.pennation_angle_at_optimal}",
             "[0, pi/2) (OpenSim's rule)", "pennation_angle_at_optimal")
    p = m.curve_parameters
    for name in ("tendon_strain_at_one_norm_force", "passive_fiber_strain_at_one_norm_force"):
        v = p.get(name, DEGROOTE_CURVE_PROPERTIES[name])
        if not (v is not None and math.isfinite(float(v)) and float(v) > 0.0):
            fail(f"{name} = {v}", "> 0 (OpenSim's rule)", name)
    s = p.get("active_force_width_scale", 1.0)
    if not (s is not None and math.isfinite(float(s)) and float(s) >= 1.0):
        fail(f"active_force_width_scale = {s}", ">= 1 (OpenSim's rule)",
             "active_force_width_scale")


def _optional(r: _Reader, el: Any, tag: str) -> float | None:
    sub = el.find(tag)
    if sub is None or sub.text is None or not sub.text.strip():
        return None
    return r.num(el, tag)


def _muscle(r: _Reader, el: Any) -> OsimMuscle:
    kind, name = el.tag, el.get("name") or ""
    for c in _elements(el):
        if c.tag not in _PARTS[kind]:
            raise r.unsupported(c, f"in the {kind} '{name}'", ", ".join(sorted(_PARTS[kind])))
    if kind == DEGROOTE:
        return _degroote_muscle(r, el)
    base: dict[str, Any] = {
        "name": name, "kind": kind, "line": el.sourceline,
        "max_isometric_force": r.num(el, "max_isometric_force"),
        "optimal_fiber_length": r.num(el, "optimal_fiber_length"),
        "tendon_slack_length": r.num(el, "tendon_slack_length"),
        "pennation_angle_at_optimal": r.num(el, "pennation_angle_at_optimal", 0.0),
        "max_contraction_velocity": r.num(el, "max_contraction_velocity", 10.0),
        "ignore_tendon_compliance": r.flag(el, "ignore_tendon_compliance", False),
        "minimum_activation": r.num(el, "minimum_activation", 0.01),
        "maximum_pennation_angle": r.num(el, "maximum_pennation_angle", math.acos(0.1)),
        "applies_force": r.flag(el, "appliesForce", True),
        "activation_time_constant": r.num(el, "activation_time_constant",
                                          0.015 if kind == "Thelen2003Muscle" else 0.01),
        "deactivation_time_constant": r.num(el, "deactivation_time_constant",
                                            0.05 if kind == "Thelen2003Muscle" else 0.04),
    }
    params: dict[str, float | None] = {}
    if kind == "Thelen2003Muscle":
        for fname, prop in THELEN_PROPERTIES.items():
            v = _optional(r, el, prop)
            if v is not None:
                params[fname] = v
    else:
        base["fiber_damping"] = r.num(el, "fiber_damping", 0.1)
        allowed: dict[str, set[str]] = {}
        for curve, prop in MILLARD_CURVE_PROPERTIES.values():
            allowed.setdefault(curve, set(_CURVE_PARTS)).add(prop)
        for fname, (curve, prop) in MILLARD_CURVE_PROPERTIES.items():
            cel = el.find(curve)
            if cel is None:
                continue
            v = _optional(r, cel, prop)
            if v is not None:
                params[fname] = v
        for curve, props in allowed.items():
            cel = el.find(curve)
            if cel is None:
                continue
            for c in _elements(cel):
                if c.tag not in props:
                    raise r.unsupported(c, f"in the {curve} of '{name}'",
                                        ", ".join(sorted(props)))
        for curve, group in OPTIONAL_GROUPS.items():
            given = [g for g in group if g in params]
            if given and len(given) != len(group):
                cel = el.find(curve)
                raise r.error(cel, f"muscle '{name}': {curve} gives "
                              f"{', '.join(MILLARD_CURVE_PROPERTIES[g][1] for g in given)} "
                              "but not all of "
                              f"{', '.join(MILLARD_CURVE_PROPERTIES[g][1] for g in group)}",
                              valid="all three or none (OpenSim's fitted curve)")
    valid_fields = {f.name for f in fields(Millard2012Curves if kind != "Thelen2003Muscle"
                                           else Thelen2003Curves)}
    assert set(params) <= valid_fields
    m = OsimMuscle(curve_parameters=params, **base)
    _check(m, r, el)
    return m


def _degroote_muscle(r: _Reader, el: Any) -> OsimMuscle:
    """A DeGrooteFregly2016Muscle (module doc), OpenSim 4.6's defaults where absent."""
    name = el.get("name") or ""
    params: dict[str, Any] = {}
    for prop, default in DEGROOTE_CURVE_PROPERTIES.items():
        if isinstance(default, bool):
            value: Any = r.flag(el, prop, default)
        else:
            value = _optional(r, el, prop)
        if value is not None and value != default:
            params[prop] = value
    mode_el = el.find("tendon_compliance_dynamics_mode")
    mode = "explicit" if mode_el is None or not (mode_el.text or "").strip() else (
        mode_el.text.strip())
    m = OsimMuscle(
        name=name, kind=DEGROOTE, line=el.sourceline,
        max_isometric_force=r.num(el, "max_isometric_force", 1000.0),
        optimal_fiber_length=r.num(el, "optimal_fiber_length", 0.1),
        tendon_slack_length=r.num(el, "tendon_slack_length", 0.2),
        pennation_angle_at_optimal=r.num(el, "pennation_angle_at_optimal", 0.0),
        max_contraction_velocity=r.num(el, "max_contraction_velocity", 10.0),
        ignore_tendon_compliance=r.flag(el, "ignore_tendon_compliance", False),
        ignore_activation_dynamics=r.flag(el, "ignore_activation_dynamics", False),
        fiber_damping=r.num(el, "fiber_damping", 0.0),
        minimum_activation=0.0, maximum_pennation_angle=math.pi / 2,
        applies_force=r.flag(el, "appliesForce", True),
        activation_time_constant=r.num(el, "activation_time_constant", 0.015),
        deactivation_time_constant=r.num(el, "deactivation_time_constant", 0.06),
        activation_dynamics_smoothing=r.num(el, "activation_dynamics_smoothing", 0.1),
        tendon_compliance_dynamics_mode=mode,
        default_activation=r.num(el, "default_activation", 0.5),
        default_normalized_tendon_force=r.num(el, "default_normalized_tendon_force", 0.5),
        optimal_force=_optional(r, el, "optimal_force"),
        curve_parameters=params)
    _check(m, r, el)
    return m


def _degroote_notes(muscles: list[OsimMuscle]) -> list[str]:
    """OpenSim 4.6's DeGrooteFregly2016Muscle keeps the activation and deactivation time
    constants and the activation smoothing of the first such muscle it evaluates in a process
    (function-level statics) for every other: a note when the file's muscles differ in them."""
    dg = [m for m in muscles if m.is_degroote]
    keys = {(m.activation_time_constant, m.deactivation_time_constant,
             m.activation_dynamics_smoothing) for m in dg}
    if len(keys) <= 1:
        return []
    return ["DeGrooteFregly2016Muscles with different activation_time_constant, "
            "deactivation_time_constant or activation_dynamics_smoothing: musclesim uses each "
            "muscle's own; OpenSim 4.6 uses those of the first one it evaluates for all of "
            "them"]


def read_osim_muscles(path: str | Path) -> OsimMuscles:
    """Every muscle of the ForceSet of the OpenSim 4 model file ``path`` (module doc), in the
    ForceSet's order (that of :func:`~musclesim.exchange.osim_paths.read_osim_paths`'s paths
    when every path actuator is a muscle)."""
    file = Path(path)
    r = _Reader(file)
    muscles: list[OsimMuscle] = []
    notes: list[str] = []
    for fs in r.model.findall("ForceSet"):
        for force in _objects(r, fs):
            if force.tag in MUSCLE_TYPES:
                muscles.append(_muscle(r, force))
            elif force.tag.endswith("Muscle"):
                raise r.unsupported(force, "(a muscle class)", ", ".join(MUSCLE_TYPES))
    names = [m.name for m in muscles]
    if len(set(names)) != len(names):
        raise r.error(r.model, "two muscles share a name", valid="unique muscle names")
    off = [m.name for m in muscles if not m.applies_force]
    if off:
        notes.append(f"appliesForce = false: {', '.join(off)}")
    notes.extend(_degroote_notes(muscles))
    return OsimMuscles(str(file), muscles, notes)


__all__ = ["DEGROOTE", "MUSCLE_TYPES", "OPENSIM_TOLERANCE", "MuscleEquilibrium", "OsimMuscle",
           "OsimMuscles", "read_osim_muscles"]
