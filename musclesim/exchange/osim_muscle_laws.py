"""The muscle laws of :class:`~musclesim.exchange.osim_system.OsimSystem`, per OpenSim muscle
class, as casadi expressions: each muscle's tendon force, normalised fibre length and fibre rate
from its path length l_MT and lengthening speed v_MT, its activation and (compliant tendon) its
normalised fibre length state (:func:`muscle_law`), and the activation law
(:func:`activation_rate`). The muscle (:class:`~musclesim.exchange.osim_muscles.OsimMuscle`),
its curves c (OsimSystem's ``curves`` choice), the tendon model and the smoothing settings are
arguments; the path lengths, the moment arms R = -dl_MT/dq and tau_muscle = R^T F_T are
OsimSystem's.

* **Millard's rules** (:func:`millard_rigid_muscle`, :func:`millard_compliant_muscle`: a
  Millard2012EquilibriumMuscle, and a Thelen2003Muscle with a rigid tendon or with
  ``curves="degroote2016"``). Rigid tendon (the formulation Moco's published 2-D walking
  study uses on gait10dof18musc, ``ModOpIgnoreTendonCompliance``): with l_MT(q) the path
  length and v_MT = dl_MT/dq qdot, the fibre of constant thickness h = l_M0 sin alpha_0 spans
  l_M = sqrt(h^2 + (l_MT - l_Ts)^2) (not below the muscle's minimum fibre length), cos alpha =
  (l_MT - l_Ts)/l_M, and its speed is v_M = cos alpha v_MT. The tendon force (= the fibre
  force along it) is

      F_T = F0 max(0, a f_L(l_M/l_M0) f_V(v_n) + f_PE(l_M/l_M0) + beta v_n) cos alpha,
      v_n = v_M / (v_max l_M0)   (lengthening positive),

  (the fibre pulls, never pushes: OpenSim's rigid-tendon Millard saturates a negative fibre
  force, which fast shortening with damping gives, at 0; ``force_smoothing`` w > 0, for an
  NLP, makes the floor (f + sqrt(f^2 + w^2))/2,
  :meth:`~musclesim.exchange.osim_system.OsimSystem.smoothed`), with a read as max(a,
  minimum_activation) here and in the activation law, as OpenSim reads it (both measured
  against OpenSim 4.6 in tests/test_osim_system_opensim.py),

  with beta the file's ``fiber_damping`` (0.1 in gait10dof18musc) and f_PE left out when
  ``passive_fiber_forces`` is false. Compliant tendon: each normalised fibre length
  l_M/l_M0 is a state (``norm_fiber_length/<muscle>``, as Millard's elastic-tendon model):
  the tendon force is F0 f_T(l_T/l_Ts) with l_T = l_MT - l_M cos alpha (sin alpha = h/l_M),
  and the fibre velocity v_n solves a f_L f_V(v_n) + beta v_n = f_T / cos alpha - f_PE,
  unique because the damping beta > 0 makes the left side strictly rising (16 bisection
  steps and 3 Newton steps in the expression, :func:`damped_fiber_velocity`; the fibre is
  held at its minimum length as OpenSim holds it). A Thelen2003Muscle has no damping: with
  ``curves="file"`` it gets OpenSim's explicit fibre velocity instead (below). On
  gait10dof18musc with compliant tendons and the De Groote curves OsimSystem's right-hand
  side is ~15k casadi instructions; with the file's Millard curves, whose Bezier curves are
  themselves inverted by bisection, ~1.1M (fine for a simulation, heavy for an NLP).
* **DeGrooteFregly2016Muscle** (the file's class, whatever ``curves``; ``curves="file"``
  gives its own curves, :class:`~musclesim.model.curve_sets.DeGroote2016Curves` with
  ``opensim_curves=True`` and the file's properties): OpenSim's own rules, not Millard's
  (:func:`degroote_rigid_muscle`, :func:`degroote_compliant_muscle`): no minimum fibre length
  and no clamp, so a rigid tendon's l_M = sqrt(h^2 + (l_MT - l_Ts)^2) with cos alpha = (l_MT -
  l_Ts)/l_M, negative when the path is shorter than the tendon; the fibre force is not
  floored at 0 (a damped fibre can push, as in OpenSim); the activation is not clamped. With
  a compliant tendon the state stays the normalised fibre length (OpenSim's is the
  normalised tendon force, one-to-one with it for l_MT - l_T > 0), and the fibre velocity is
  OpenSim's explicit mode's, the closed-form f_V inverse of (f_T/cos alpha - f_PE)/(a f_L):
  the damping is not in it (OpenSim's fibre force then differs from its tendon force by beta
  v_n F0), so no damping is needed. The activation law below with b = the muscle's
  ``activation_dynamics_smoothing`` (OpenSim's, default 0.1) in place of
  ``activation_smoothing``: OpenSim's own law is this smooth one.
* **Thelen2003Muscle, compliant tendon** (``tendon="compliant"`` with ``curves="file"``;
  :func:`thelen_compliant_muscle`): OpenSim 4.6's own rules, not the damped balance above (a
  Thelen fibre has no damping, and OpenSim 4.6 has no rigid-tendon Thelen2003Muscle). The
  activation is clamped to [minimum_activation, 1]; the state's fibre length to the minimum
  fibre length (the pennation model's h/sin alpha_max, 0 for an unpennated muscle), and
  alpha = asin(h/l_M) below alpha_max (alpha_max at and below the minimum); F_T = F0
  f_T((l_MT - l_M cos alpha)/l_Ts). The fibre velocity is Thelen's explicit inverse of the
  force-velocity relation (OpenSim's ``calcdlceN``, :func:`thelen_fiber_velocity`) at the
  active fibre force F_a = f_T/cos alpha - f_PE with A = a f_L and c_a = 0.25 + 0.75 a::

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
  state's largest; :meth:`~musclesim.exchange.osim_system.OsimSystem.fiber_equilibrium`
  within OpenSim's own computeInitialFiberEquilibrium tolerance (1e-8 F0; 5e-10 m). With
  ``curves="degroote2016"`` OsimSystem refuses a Thelen muscle with a compliant tendon
  (undamped, and no inverse of its own). The law has kinks (at F_a = 0, A and t Flen A, at
  the held fibre, the tendon's slack and toe ends): fine for a simulation, not smooth for an
  NLP.
* **Activation** (:func:`activation_rate`): OpenSim's first-order law (Millard's and Thelen's
  activation model; the file's ``activation_time_constant`` tau_a and
  ``deactivation_time_constant`` tau_d), with its switch between the two rates made smooth as
  De Groote et al. (2016) do::

      da/dt = (e - a) [ s / (tau_a (0.5 + 1.5 a)) + (1 - s) (0.5 + 1.5 a) / tau_d ],
      s = (1 + tanh(b (e - a))) / 2,   b = ``activation_smoothing`` (10, De Groote's value).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from ..model.backend import CA
from ..model.curve_sets import Thelen2003Curves
from .osim_muscles import OsimMuscle

#: De Groote et al. (2016)'s steepness b of the activation switch (module doc)
ACTIVATION_SMOOTHING = 10.0
#: OpenSim's class name of a Thelen 2003 muscle
THELEN = "Thelen2003Muscle"
#: SimTK::Eps (the pennation model's "no pennation" test)
EPS = float(np.finfo(float).eps)
#: the compliant tendon's fibre-velocity solve: bisection steps on [-V, V] (normalised to
#: v_max l_M0), then Newton steps (:func:`damped_fiber_velocity`); 2V/2^16 = 2.4e-4
FIBER_SPEED_BOUND = 8.0
BISECTIONS = 16
NEWTON_STEPS = 3


def muscle_law(m: OsimMuscle, c, lmt, vmt, a, fiber, *, tendon: str,
               passive_fiber_forces: bool, force_smoothing: float) -> tuple[Any, Any, Any]:
    """One muscle by its class's rules (module doc): (tendon force F_T, l_M/l_M0, fibre rate
    d(l_M/l_M0)/dt) at path length ``lmt``, lengthening speed ``vmt``, activation ``a`` and,
    with ``tendon="compliant"``, the normalised fibre length ``fiber`` (else None); ``c`` the
    curves, ``force_smoothing`` the width of the rigid Millard fibre-force floor (0: max)."""
    if m.is_degroote:
        if tendon == "rigid":
            return degroote_rigid_muscle(m, c, lmt, vmt, a,
                                         passive_fiber_forces=passive_fiber_forces)
        return degroote_compliant_muscle(m, c, lmt, a, fiber,
                                         passive_fiber_forces=passive_fiber_forces)
    if m.kind == THELEN and tendon == "compliant":
        return thelen_compliant_muscle(m, c, lmt, a, fiber,
                                       passive_fiber_forces=passive_fiber_forces)
    if tendon == "rigid":
        return millard_rigid_muscle(m, c, lmt, vmt, a, passive_fiber_forces=passive_fiber_forces,
                                    force_smoothing=force_smoothing)
    return millard_compliant_muscle(m, c, lmt, a, fiber,
                                    passive_fiber_forces=passive_fiber_forces)


def millard_rigid_muscle(m: OsimMuscle, c, lmt, vmt, a, *, passive_fiber_forces: bool,
                         force_smoothing: float) -> tuple[Any, Any, Any]:
    """Millard's rules with a rigid tendon (module doc): (F_T, l_M/l_M0, fibre rate); the
    activation read as max(a, minimum_activation), the fibre held at its minimum length, the
    fibre force floored (:func:`fiber_force_floor`)."""
    a_k = ca.fmax(a, m.minimum_activation)  # OpenSim's clamp
    h, lm0 = m.parallelogram_height, m.optimal_fiber_length
    vmax = m.max_contraction_velocity * lm0
    lmin = m.minimum_fiber_length
    along_min = math.sqrt(max(lmin * lmin - h * h, 0.0))
    along = ca.fmax(lmt - m.tendon_slack_length, along_min)
    lm = ca.sqrt(h * h + along * along)
    cos_a = along / lm
    moving = ca.if_else(lmt - m.tendon_slack_length > along_min, 1, 0)
    vn = cos_a * vmt * moving / vmax
    ln = lm / lm0
    fibre = a_k * c.active_force_length(ln, CA) * _force_velocity(c, vn, a_k) \
        + m.fiber_damping * vn
    if passive_fiber_forces:
        fibre = fibre + c.passive_force_length(ln, CA)
    # a fibre pulls, never pushes (OpenSim's rigid-tendon Millard: fm = max(fm, 0))
    force = m.max_isometric_force * fiber_force_floor(fibre, force_smoothing) * cos_a
    return force, ln, vn * vmax / lm0


def millard_compliant_muscle(m: OsimMuscle, c, lmt, a, fiber, *,
                             passive_fiber_forces: bool) -> tuple[Any, Any, Any]:
    """Millard's rules with a compliant tendon (module doc): (F_T, l_M/l_M0, fibre rate) at
    the normalised fibre length ``fiber``; the fibre velocity from the damped force balance
    (:func:`damped_fiber_velocity`), 0 where the fibre is at its minimum length and would
    shorten."""
    a_k = ca.fmax(a, m.minimum_activation)  # OpenSim's clamp
    h, lm0 = m.parallelogram_height, m.optimal_fiber_length
    vmax = m.max_contraction_velocity * lm0
    lmin = m.minimum_fiber_length
    lm = ca.fmax(fiber * lm0, lmin)
    ln = lm / lm0
    cos_a = ca.sqrt(1.0 - (h / lm) ** 2) if h > 0.0 else 1.0
    lt = lmt - lm * cos_a
    ft = c.tendon_force_length(lt / m.tendon_slack_length, CA)
    passive = c.passive_force_length(ln, CA) if passive_fiber_forces else 0.0
    vn = damped_fiber_velocity(c, m, a_k * c.active_force_length(ln, CA), ft / cos_a - passive)
    # held at the minimum fibre length (OpenSim's clamp): no further shortening
    vn = ca.if_else(ca.logic_and(fiber * lm0 <= lmin, vn < 0), 0.0, vn)
    return m.max_isometric_force * ft, ln, vn * vmax / lm0


def degroote_rigid_muscle(m: OsimMuscle, c, lmt, vmt, a, *,
                          passive_fiber_forces: bool) -> tuple[Any, Any, Any]:
    """One DeGrooteFregly2016Muscle with a rigid tendon (module doc): (F_T, l_M/l_M0, fibre
    rate). l_M = sqrt(h^2 + (l_MT - l_Ts)^2), cos alpha = (l_MT - l_Ts)/l_M (negative when
    l_MT < l_Ts), v_M = cos alpha v_MT, F_T = F0 (a f_L f_V + f_PE + beta v_n) cos alpha,
    neither clamped nor floored. The activation is used as it is (no minimum)."""
    h, lm0, lts = m.parallelogram_height, m.optimal_fiber_length, m.tendon_slack_length
    vmax = m.max_contraction_velocity * lm0
    along = lmt - lts
    lm = ca.sqrt(h * h + along * along)
    cos_a = along / lm
    vn = cos_a * vmt / vmax
    ln = lm / lm0
    fibre = a * c.active_force_length(ln, CA) * c.force_velocity(vn, CA) \
        + m.fiber_damping * vn
    if passive_fiber_forces:
        fibre = fibre + c.passive_force_length(ln, CA)
    return m.max_isometric_force * fibre * cos_a, ln, vn * vmax / lm0


def degroote_compliant_muscle(m: OsimMuscle, c, lmt, a, fiber, *,
                              passive_fiber_forces: bool) -> tuple[Any, Any, Any]:
    """One DeGrooteFregly2016Muscle with a compliant tendon, OpenSim's explicit mode (module
    doc): (F_T, l_M/l_M0, fibre rate) at the normalised fibre length ``fiber``. f_V =
    (f_T/cos alpha - f_PE)/(a f_L), v_n = f_V^-1 of it in closed form (the damping is not in
    it), F_T = F0 f_T. The activation is used as it is (no minimum)."""
    h, lm0, lts = m.parallelogram_height, m.optimal_fiber_length, m.tendon_slack_length
    vmax = m.max_contraction_velocity * lm0
    lm = fiber * lm0
    ln = fiber
    cos_a = ca.sqrt(1.0 - (h / lm) ** 2) if h > 0.0 else 1.0
    ft = c.tendon_force_length((lmt - lm * cos_a) / lts, CA)
    passive = c.passive_force_length(ln, CA) if passive_fiber_forces else 0.0
    fv = (ft / cos_a - passive) / (a * c.active_force_length(ln, CA))
    vn = c.force_velocity_inverse(fv, CA)
    return m.max_isometric_force * ft, ln, vn * vmax / lm0


def thelen_compliant_muscle(m: OsimMuscle, c, lmt, a, fiber, *,
                            passive_fiber_forces: bool) -> tuple[Any, Any, Any]:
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
    passive = c.passive_force_length(ln, CA) if passive_fiber_forces else 0.0
    vn = thelen_fiber_velocity(c, a, c.active_force_length(ln, CA), ft / cos_a - passive)
    vn = ca.if_else(ca.logic_and(fiber * lm0 <= lmin, vn <= 0.0), 0.0, vn)
    return m.max_isometric_force * ft, ln, vn * m.max_contraction_velocity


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


def fiber_force_floor(f, force_smoothing: float) -> Any:
    """max(f, 0), or with ``force_smoothing`` w > 0 the smooth (f + sqrt(f^2 + w^2))/2,
    above max(f, 0) by at most w/2 (at f = 0) and by w^2/(4 |f|) away from it."""
    w = force_smoothing
    if w == 0.0:
        return ca.fmax(f, 0.0)
    return 0.5 * (f + ca.sqrt(f * f + w * w))


def _force_velocity(c, v, a) -> Any:
    """f_V(v); Thelen's depends on the activation too (v_max scaled by 0.25 + 0.75 a)."""
    if isinstance(c, Thelen2003Curves):
        return c.force_velocity(v, CA, activation=a)
    return c.force_velocity(v, CA)


def damped_fiber_velocity(c, m: OsimMuscle, active, target) -> Any:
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


def activation_rate(muscles: Sequence[OsimMuscle], a, e, activation_smoothing: float) -> Any:
    """da/dt of the smoothed first-order law (module doc), element-wise over ``muscles``; a
    below a muscle's minimum_activation counts as that minimum (OpenSim's clamp; none for a
    DeGrooteFregly2016Muscle, whose switch steepness b is its own
    activation_dynamics_smoothing, OpenSim's law; the others' b is ``activation_smoothing``)."""
    ta = ca.DM([m.activation_time_constant for m in muscles])
    td = ca.DM([m.deactivation_time_constant for m in muscles])
    a = ca.fmax(a, ca.DM([m.minimum_activation if m.clamps_activation else -math.inf
                          for m in muscles]))
    b = ca.DM([m.activation_dynamics_smoothing if m.is_degroote
               else activation_smoothing for m in muscles])
    s = 0.5 + 0.5 * ca.tanh(b * (e - a))
    g = 0.5 + 1.5 * a
    return (e - a) * (s / (ta * g) + (1 - s) * g / td)


__all__ = ["ACTIVATION_SMOOTHING", "BISECTIONS", "EPS", "FIBER_SPEED_BOUND", "NEWTON_STEPS",
           "THELEN", "activation_rate", "damped_fiber_velocity", "degroote_compliant_muscle",
           "degroote_rigid_muscle", "fiber_force_floor", "millard_compliant_muscle",
           "millard_rigid_muscle", "muscle_law", "thelen_compliant_muscle",
           "thelen_fiber_velocity"]
