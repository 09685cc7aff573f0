"""Named sets of dimensionless Hill-muscle curves, the curves of OpenSim's muscle classes.

Each set gives, element-wise and for either array namespace ``xp`` (``NP`` numpy, ``CA`` casadi;
:mod:`musclesim.model.backend`):

- ``active_force_length(l)``: active force-length multiplier f_L(l), l = lM/lM0;
- ``passive_force_length(l)``: passive fibre force f_PE(l) [F0];
- ``force_velocity(v)``: force-velocity multiplier f_V(v), v = vM/(vmax lM0), lengthening
  positive, v = -1 maximal shortening (the convention of :mod:`musclesim.model.curves`);
- ``force_velocity_inverse(f)``: v as a function of f_V, where the class has an inverse
  (``has_force_velocity_inverse``);
- ``tendon_force_length(lt)``: tendon force [F0] as a function of the normalised tendon length
  lt = lT/lTs (strain lt - 1).

Pick one with :func:`curve_set` (names in :data:`CURVE_SETS`). The jumper's Model does not use them;
:class:`musclesim.exchange.osim_system.OsimSystem` (real OpenSim models) does.

The sets
--------
``"degroote2016"`` (:class:`DeGroote2016Curves`)
    musclesim's own curves (:mod:`musclesim.model.curves`, assets/README.md §4), delegated, not
    copied: De Groote et al. (2016) f_L with the published rounded coefficients, f_V with d1 and
    d4 re-solved (as OpenSim's DeGrooteFregly2016Muscle), and the Thelen-form passive curve with
    kPE = 4, e0 = 0.6, zero at l <= 1. The tendon is OpenSim's DeGrooteFregly2016Muscle tendon
    curve, c1 exp(kT (lt - c2)) - c3 with c1 = 0.2, c2 = 1, c3 = 0.2 (OpenSim's choice; the paper
    prints c2 = 0.995, c3 = 0.25) and kT = ln((1 + c3)/c1)/(1 + e_T - c2) from the strain at one
    F0, e_T = 0.049 (kT = 36.57). It is 0 at lt = 1 and negative below (asymptote -0.2), as in
    OpenSim. Where this set differs from DeGrooteFregly2016Muscle: OpenSim carries unrounded
    f_L coefficients (f_L(1) = 1 there, 0.99933 here; at most 2.4e-3 apart, near l = 0.61),
    and a passive curve shifted so that it vanishes at l = 0.2 instead of being zero below 1,
    (exp(kPE (l - 1)/e0) - o)/(exp(kPE) - o) with o = exp(kPE (0.2 - 1)/e0) = 0.0048: OpenSim's
    is 0.018 at l = 1 where this one is 0, the two meet at l = 1.6 (both 1), and OpenSim's is
    up to 1.6 % lower beyond. ``DeGroote2016Curves(opensim_curves=True, ...)`` is
    DeGrooteFregly2016Muscle's own set (OpenSim's f_L coefficients and shifted passive curve,
    with its properties ``active_force_width_scale``, ``passive_fiber_strain_at_one_norm_force``,
    ``tendon_strain_at_one_norm_force`` and ``ignore_passive_fiber_force`` as fields): what
    :mod:`musclesim.exchange.osim_muscles` reads such a muscle into; the named set keeps
    musclesim's curves.
``"thelen2003"`` (:class:`Thelen2003Curves`)
    OpenSim's Thelen2003Muscle with its 4.6 defaults (Thelen 2003, J Biomech Eng 125:70-77, as
    implemented in OpenSim's Thelen2003Muscle.cpp): f_L = exp(-(l - 1)^2/gamma) with gamma =
    KshapeActive = 0.45 (no floor, never exactly zero); f_PE = (exp(kPE (l - 1)/e0) - 1) /
    (exp(kPE) - 1) for l > 1 and 0 below, with kPE = KshapePassive = 5 (OpenSim's default;
    assets/README.md's own curve uses 4) and e0 = FmaxMuscleStrain = 0.6; the tendon is
    exponential up to the toe strain e_toe = 99 e_T e^3/(166 e^3 - 67) = 0.609 e_T, where it
    reaches F_toe = 0.33, then linear with slope k_lin = 0.67/(e_T - e_toe) (C1 at the toe),
    with e_T = FmaxTendonStrain = 0.04 (k_lin = 42.8, f_T(1.04) = 1). The force-velocity
    relation is Thelen's Eqs. 6-7 written, as OpenSim does, as the fibre velocity given the
    force: with Af = 0.25, Flen = 1.4,
    v = c (f - 1)/(1 + f/Af) for 0 < f <= 1 (shortening) and
    v = c (f - 1)(Flen - 1)/((2 + 2/Af)(Flen - f)) for 1 < f < 0.95 Flen (lengthening), continued
    by the tangent lines below f = 0 and above f = 0.95 Flen (fv_linear_extrap_threshold), where
    c = 0.25 + 0.75 a is Thelen's activation-dependent vmax. The curve depends on the
    activation a (``activation`` argument, default 1, c = 1); it is kinked at v = 0 (slope
    (1 + Af)/(Af c) on the shortening side, (2 + 2/Af)/c on the lengthening side: 5 and 10 at
    c = 1) and its closed-form forward f_V(v) is the inverse of that piecewise map.
``"millard2012"`` (:class:`Millard2012Curves`)
    OpenSim's Millard2012EquilibriumMuscle default curves (Millard et al. 2013, J Biomech Eng
    135:021005; OpenSim's ActiveForceLengthCurve, FiberForceLengthCurve, ForceVelocityCurve and
    TendonForceLengthCurve): chains of C-shaped quintic Bézier corners built, exactly as
    OpenSim's SmoothSegmentedFunctionFactory builds them, from the curves' default properties,
    with linear extrapolation outside their domains. A Bézier curve is a parametric pair
    (x(u), y(u)); y(x) needs the root u of x(u) = x, found here by 16 bisection steps and 4
    Newton steps (x(u) is strictly increasing in every segment), which keeps the expression
    differentiable in casadi. The default force-velocity curve has zero slope at v = -1 and
    v = 1, so it has no inverse (Millard2012EquilibriumMuscle's default fibre damping, 0.1, is
    what lets it do without one); :data:`MILLARD2012_INVERTIBLE` is the set with the defaults
    of OpenSim's ForceVelocityInverseCurve (slope 0.1 at both ends), whose force-velocity
    inverse is the same Bézier curve with x and y swapped.

The sets side by side (rounded; .5 stands for 0.5; the tendon at 3 % strain, lt = 1.03)::

                 f_L(.5) f_L(1) f_L(1.5) f_PE(1) f_PE(1.5) f_V(-.5) f_V(0) f_V(.5) f_T(1.03)
    degroote2016  0.0538 0.9993   0.2243       0    0.5043   0.2340      1  1.5884    0.3990
    thelen2003    0.5738      1   0.5738       0    0.4308   0.1667      1  1.4254    0.5720
    millard2012   0.1177      1   0.4034       0    0.4603   0.1581      1  1.3311    0.4794

Reading the table. Active force-length: Thelen's Gaussian is symmetric and wide (0.57 at both
l = 0.5 and 1.5); De Groote's is the narrowest on both sides (0.05 at 0.5, 0.22 at 1.5);
Millard's lies between on the long side and has a floor of 0.1 below l = 0.444 and above 1.812
(its 0.12 at l = 0.5 is near that floor). Passive: all three are zero at l = 1 and within 0.08
of each other at 1.5; Thelen's and De Groote's reach F0 at l = 1.6, Millard's at 1.7.
Force-velocity: in shortening the three are within 0.08 at v = -0.5; in lengthening De Groote's
is the strongest (1.59 at v = 0.5, 1.79 at v = 1), Millard's saturates at 1.4 at v = 1, and
Thelen's hyperbola, which tends to Flen = 1.4, is continued past f = 0.95 Flen = 1.33 (v = 0.19)
by its tangent line, so it keeps rising (1.43 at v = 0.5, 1.58 at v = 1). Tendon: at 3 % strain
Thelen's carries 0.57 F0 (F0 at 4 %), Millard's 0.48 and De Groote's 0.40 (both F0 at 4.9 %);
musclesim's own linear tendon (assets/README.md §4, F0 at 3.3 %) would carry 0.91 F0.
tests/test_curve_sets.py checks this table against the code.

Sources: Thelen D.G. (2003) J Biomech Eng 125:70-77; Millard M., Uchida T., Seth A., Delp S.L.
(2013) J Biomech Eng 135:021005; De Groote F. et al. (2016) Ann Biomed Eng 44:2922-2936; and,
for the exact formulas and defaults, OpenSim's sources (opensim-org/opensim-core:
Thelen2003Muscle.cpp, DeGrooteFregly2016Muscle.h, ActiveForceLengthCurve.cpp,
FiberForceLengthCurve.cpp, ForceVelocityCurve.cpp, TendonForceLengthCurve.cpp,
SmoothSegmentedFunctionFactory.cpp, SegmentedQuinticBezierToolkit.cpp), with every default
read back from the installed opensim 4.6. The code here is our own; tests/test_curve_sets.py
compares every curve with OpenSim 4.6 evaluated in a child process (about 1e-14 apart where
the formula is the same).
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar, Protocol

from musclesim.errors import UsageError, closest
from musclesim.model import curves
from musclesim.model.backend import NP

__all__ = [
    "CURVE_SETS",
    "MILLARD2012_INVERTIBLE",
    "OPENSIM_FL_TERMS",
    "CurveSet",
    "DeGroote2016Curves",
    "Millard2012Curves",
    "Thelen2003Curves",
    "curve_set",
]


class CurveSet(Protocol):
    """What every curve set offers (all functions element-wise, ``xp`` = ``NP`` or ``CA``)."""

    @property
    def name(self) -> str: ...

    @property
    def has_force_velocity_inverse(self) -> bool: ...

    def active_force_length(self, l_norm: Any, xp: Any = NP) -> Any: ...

    def passive_force_length(self, l_norm: Any, xp: Any = NP) -> Any: ...

    def force_velocity(self, v_norm: Any, xp: Any = NP) -> Any: ...

    def force_velocity_inverse(self, f_v: Any, xp: Any = NP) -> Any: ...

    def tendon_force_length(self, lt_norm: Any, xp: Any = NP) -> Any: ...


def _clamp(x: Any, lo: float, hi: float, xp: Any) -> Any:
    """min(max(x, lo), hi) with the exact operations (never smoothed: only keeps a branch's
    argument inside its domain)."""
    return xp.minimum(xp.maximum(x, lo), hi)


# =============================================================================================
# De Groote et al. 2016: musclesim's curves, with DeGrooteFregly2016Muscle's tendon
# =============================================================================================
#: OpenSim's DeGrooteFregly2016Muscle active force-length coefficients (b1i, b2i, b3i, b4i), one
#: row per Gaussian-like term: the unrounded values OpenSim carries (f_L(1) = 1), as opposed to
#: the rounded published ones of :data:`musclesim.model.curves.FL_TERMS`.
OPENSIM_FL_TERMS: tuple[tuple[float, float, float, float], ...] = (
    (0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
    (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
    (0.1, 1.0, 0.353553390593274, 0.0),
)
#: the normalised fibre length at which OpenSim's passive curve is zero (its
#: ``getMinNormalizedFiberLength``)
OPENSIM_PASSIVE_ZERO_LENGTH = 0.2


def _gaussian_sum(terms: tuple[tuple[float, float, float, float], ...], x: Any, xp: Any) -> Any:
    """sum b1 exp(-1/2 (x - b2)^2/(b3 + b4 x)^2), with the squared width floored as in
    :mod:`musclesim.model.curves` (the second term's width vanishes near x = 0.15)."""
    total = 0.0
    for b1, b2, b3, b4 in terms:
        width = b3 + b4 * x
        dev = x - b2
        total = total + b1 * xp.exp(-0.5 * dev * dev / xp.maximum(width * width, 1e-30))
    return total


@dataclass(frozen=True)
class DeGroote2016Curves:
    """The De Groote et al. (2016) curves: by default musclesim's own
    (:mod:`musclesim.model.curves`) with OpenSim's DeGrooteFregly2016Muscle tendon curve (module
    docstring); with ``opensim_curves=True`` exactly DeGrooteFregly2016Muscle's (unrounded f_L
    coefficients, :data:`OPENSIM_FL_TERMS`; the passive curve shifted to vanish at l = 0.2 and
    negative below it). The other fields are that class's properties of the same names, with
    its defaults:

    - ``tendon_strain_at_one_norm_force`` e_T (0.049): f_T(1 + e_T) = 1;
    - ``passive_fiber_strain_at_one_norm_force`` e0 (0.6): f_PE(1 + e0) = 1;
    - ``active_force_width_scale`` s >= 1 (1): f_L is evaluated at (l - 1)/s + 1;
    - ``ignore_passive_fiber_force`` (false): f_PE = 0.

    With the defaults and ``opensim_curves=False`` every curve is the function of
    :mod:`musclesim.model.curves` itself, unchanged."""

    tendon_strain_at_one_norm_force: float = 0.049
    passive_fiber_strain_at_one_norm_force: float = 0.6
    active_force_width_scale: float = 1.0
    ignore_passive_fiber_force: bool = False
    opensim_curves: bool = False

    name: ClassVar[str] = "degroote2016"
    has_force_velocity_inverse: ClassVar[bool] = True
    TENDON_C1: ClassVar[float] = 0.2
    TENDON_C2: ClassVar[float] = 1.0
    TENDON_C3: ClassVar[float] = 0.2

    def __post_init__(self) -> None:
        for field_name in ("tendon_strain_at_one_norm_force",
                           "passive_fiber_strain_at_one_norm_force"):
            value = getattr(self, field_name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise UsageError(f"DeGroote2016Curves: {field_name} must be > 0, got {value}")
        s = self.active_force_width_scale
        if not (isinstance(s, (int, float)) and math.isfinite(s) and s >= 1.0):
            raise UsageError("DeGroote2016Curves: active_force_width_scale must be >= 1 "
                             f"(OpenSim's rule), got {s}")

    @property
    def tendon_stiffness(self) -> float:
        """kT = ln((1 + c3)/c1)/(1 + e_T - c2) (36.57 for e_T = 0.049)."""
        c1, c2, c3 = self.TENDON_C1, self.TENDON_C2, self.TENDON_C3
        return math.log((1.0 + c3) / c1) / (1.0 + self.tendon_strain_at_one_norm_force - c2)

    def active_force_length(self, l_norm: Any, xp: Any = NP) -> Any:
        """:func:`musclesim.model.curves.active_force_length` (``opensim_curves``: the same
        sum with OpenSim's coefficients) at (l - 1)/s + 1, s = ``active_force_width_scale``."""
        s = self.active_force_width_scale
        x = l_norm if s == 1.0 else (l_norm - 1.0) / s + 1.0
        if self.opensim_curves:
            return _gaussian_sum(OPENSIM_FL_TERMS, x, xp)
        return curves.active_force_length(x, xp)

    def passive_force_length(self, l_norm: Any, xp: Any = NP) -> Any:
        """:func:`musclesim.model.curves.passive_force_length` with e0 =
        ``passive_fiber_strain_at_one_norm_force`` (zero at l <= 1); ``opensim_curves``:
        (exp(kPE (l - 1)/e0) - o)/(exp(kPE) - o), o = exp(kPE (0.2 - 1)/e0), kPE = 4 (zero at
        l = 0.2, negative below); 0 with ``ignore_passive_fiber_force``."""
        if self.ignore_passive_fiber_force:
            return 0.0 * l_norm
        e0, kpe = self.passive_fiber_strain_at_one_norm_force, curves.KPE
        if self.opensim_curves:
            offset = math.exp(kpe * (OPENSIM_PASSIVE_ZERO_LENGTH - 1.0) / e0)
            return (xp.exp(kpe * (l_norm - 1.0) / e0) - offset) / (math.exp(kpe) - offset)
        if e0 == curves.E0:
            return curves.passive_force_length(l_norm, xp)
        stretch = xp.relu(l_norm - 1.0, curves.PASSIVE_STRETCH_WIDTH)
        return (xp.exp(kpe * stretch / e0) - 1.0) / math.expm1(kpe)

    def force_velocity(self, v_norm: Any, xp: Any = NP) -> Any:
        """:func:`musclesim.model.curves.force_velocity` (OpenSim's too)."""
        return curves.force_velocity(v_norm, xp)

    def force_velocity_inverse(self, f_v: Any, xp: Any = NP) -> Any:
        """:func:`musclesim.model.curves.force_velocity_inverse` (OpenSim's too)."""
        return curves.force_velocity_inverse(f_v, xp)

    def tendon_force_length(self, lt_norm: Any, xp: Any = NP) -> Any:
        """c1 exp(kT (lt - c2)) - c3: 0 at lt = 1, 1 at lt = 1 + e_T, -> -0.2 as lt -> -inf."""
        return (self.TENDON_C1 * xp.exp(self.tendon_stiffness * (lt_norm - self.TENDON_C2))
                - self.TENDON_C3)

    def tendon_force_length_inverse(self, f_t: Any, xp: Any = NP) -> Any:
        """lt = ln((f + c3)/c1)/kT + c2, the inverse of :meth:`tendon_force_length` (f > -c3;
        OpenSim's ``calcTendonForceLengthInverseCurve``)."""
        return xp.log((f_t + self.TENDON_C3) / self.TENDON_C1) / self.tendon_stiffness \
            + self.TENDON_C2


# =============================================================================================
# Thelen 2003, as OpenSim's Thelen2003Muscle
# =============================================================================================
#: Smoothing width of the kinks at l = 1 (passive) and lt = 1 (tendon), used only by a smoothed
#: casadi namespace (:func:`musclesim.model.backend.smooth_casadi`); the same as curves.py's.
KINK_WIDTH = curves.PASSIVE_STRETCH_WIDTH


@dataclass(frozen=True)
class Thelen2003Curves:
    """OpenSim's Thelen2003Muscle curves; the fields are its properties, with its 4.6 defaults
    (module docstring). ``force_velocity`` and its inverse take the activation (default 1)."""

    fmax_tendon_strain: float = 0.04
    fmax_muscle_strain: float = 0.6
    kshape_active: float = 0.45
    kshape_passive: float = 5.0
    af: float = 0.25
    flen: float = 1.4
    fv_linear_extrap_threshold: float = 0.95

    name: ClassVar[str] = "thelen2003"
    has_force_velocity_inverse: ClassVar[bool] = True
    TENDON_KTOE: ClassVar[float] = 3.0
    TENDON_FTOE: ClassVar[float] = 0.33

    def __post_init__(self) -> None:
        for field in ("fmax_tendon_strain", "fmax_muscle_strain", "kshape_active",
                      "kshape_passive", "af"):
            if not getattr(self, field) > 0.0:
                raise UsageError(f"Thelen2003Curves: {field} must be > 0, "
                                 f"got {getattr(self, field)}")
        if not self.flen > 1.0:
            raise UsageError(f"Thelen2003Curves: flen must be > 1, got {self.flen}")
        if not 1.0 / self.flen < self.fv_linear_extrap_threshold < 1.0:
            raise UsageError("Thelen2003Curves: fv_linear_extrap_threshold must lie in "
                             f"(1/flen, 1) = ({1.0 / self.flen:.6g}, 1), got "
                             f"{self.fv_linear_extrap_threshold}")

    # --- active and passive force-length --------------------------------------------------
    def active_force_length(self, l_norm: Any, xp: Any = NP) -> Any:
        """exp(-(l - 1)^2 / KshapeActive)."""
        d = l_norm - 1.0
        return xp.exp(-(d * d) / self.kshape_active)

    def passive_force_length(self, l_norm: Any, xp: Any = NP) -> Any:
        """(exp(kPE (l - 1)/e0) - 1)/(exp(kPE) - 1) for l > 1, 0 for l <= 1."""
        stretch = xp.relu(l_norm - 1.0, KINK_WIDTH)
        return (xp.exp(self.kshape_passive * stretch / self.fmax_muscle_strain) - 1.0) / (
            math.expm1(self.kshape_passive))

    # --- tendon ---------------------------------------------------------------------------
    @property
    def tendon_toe_strain(self) -> float:
        """e_toe = 99 e_T e^3/(166 e^3 - 67), the strain where the toe ends (0.609 e_T)."""
        e3 = math.exp(3.0)
        return 99.0 * self.fmax_tendon_strain * e3 / (166.0 * e3 - 67.0)

    @property
    def tendon_linear_stiffness(self) -> float:
        """k_lin = 0.67/(e_T - e_toe), the slope of the linear part [F0 per unit strain]."""
        return 0.67 / (self.fmax_tendon_strain - self.tendon_toe_strain)

    def tendon_force_length(self, lt_norm: Any, xp: Any = NP) -> Any:
        """0 for lt <= 1; F_toe (exp(kToe x/e_toe) - 1)/(exp(kToe) - 1) for 0 < x = lt - 1 <=
        e_toe; F_toe + k_lin (x - e_toe) above."""
        etoe, ktoe, ftoe = self.tendon_toe_strain, self.TENDON_KTOE, self.TENDON_FTOE
        strain = xp.relu(lt_norm - 1.0, KINK_WIDTH)
        toe_strain = xp.minimum(strain, etoe)
        toe = ftoe / math.expm1(ktoe) * (xp.exp(ktoe * toe_strain / etoe) - 1.0)
        linear = ftoe + self.tendon_linear_stiffness * (strain - etoe)
        return xp.where(strain > etoe, linear, toe)

    # --- force-velocity -------------------------------------------------------------------
    @property
    def _fv_constants(self) -> tuple[float, float, float, float]:
        """(K, f0, v0, s0): lengthening hyperbola v = (f - 1)/(K (Flen - f)), its end f0 =
        threshold Flen at v0, and its slope dv/df there, s0 (all at c = 1)."""
        k = (2.0 + 2.0 / self.af) / (self.flen - 1.0)
        f0 = self.fv_linear_extrap_threshold * self.flen
        v0 = (f0 - 1.0) / (k * (self.flen - f0))
        s0 = (self.flen - 1.0) / (k * (self.flen - f0) ** 2)
        return k, f0, v0, s0

    def force_velocity_inverse(self, f_v: Any, xp: Any = NP, activation: Any = 1.0) -> Any:
        """Normalised fibre velocity for the multiplier f_V at activation a (OpenSim's
        ``Thelen2003Muscle::calcdlceN`` divided by a f_L; module docstring)."""
        af, flen = self.af, self.flen
        k, f0, v0, s0 = self._fv_constants
        fc = _clamp(f_v, 0.0, 1.0, xp)
        shortening = af * (fc - 1.0) / (af + fc)
        fe = _clamp(f_v, 1.0, f0, xp)
        lengthening = (fe - 1.0) / (k * (flen - fe))
        below = -1.0 + (1.0 + 1.0 / af) * f_v
        above = v0 + s0 * (f_v - f0)
        v = xp.where(f_v <= 0.0, below,
                     xp.where(f_v <= 1.0, shortening,
                              xp.where(f_v < f0, lengthening, above)))
        return (0.25 + 0.75 * activation) * v

    def force_velocity(self, v_norm: Any, xp: Any = NP, activation: Any = 1.0) -> Any:
        """f_V(v) at activation a, the exact inverse of :meth:`force_velocity_inverse`: with
        w = v/(0.25 + 0.75 a), Af (1 + w)/(Af - w) on -1 <= w <= 0, (1 + K Flen w)/(1 + K w)
        on 0 < w <= v0, and the tangent lines beyond."""
        af, flen = self.af, self.flen
        k, f0, v0, s0 = self._fv_constants
        w = v_norm / (0.25 + 0.75 * activation)
        wc = _clamp(w, -1.0, 0.0, xp)
        shortening = af * (1.0 + wc) / (af - wc)
        we = _clamp(w, 0.0, v0, xp)
        lengthening = (1.0 + k * flen * we) / (1.0 + k * we)
        below = (w + 1.0) / (1.0 + 1.0 / af)
        above = f0 + (w - v0) / s0
        return xp.where(w < -1.0, below,
                        xp.where(w <= 0.0, shortening,
                                 xp.where(w <= v0, lengthening, above)))


# =============================================================================================
# Millard 2012: quintic Bézier curves of OpenSim's SmoothSegmentedFunctionFactory
# =============================================================================================
_BISECTIONS = 16
_NEWTON_STEPS = 4
_ROOT_EPS = math.sqrt(2.220446049250313e-16)

Ctrl = tuple[float, float, float, float, float, float]


def _bezier(p: Ctrl, u: Any) -> Any:
    """Quintic Bézier polynomial with control values p at parameter u (Bernstein form)."""
    s = 1.0 - u
    u2, s2 = u * u, s * s
    return (p[0] * s2 * s2 * s + 5.0 * p[1] * u * s2 * s2 + 10.0 * p[2] * u2 * s2 * s
            + 10.0 * p[3] * u2 * u * s2 + 5.0 * p[4] * u2 * u2 * s + p[5] * u2 * u2 * u)


def _bezier_du(p: Ctrl, u: Any) -> Any:
    """d/du of :func:`_bezier`."""
    d = [5.0 * (p[i + 1] - p[i]) for i in range(5)]
    s = 1.0 - u
    u2, s2 = u * u, s * s
    return (d[0] * s2 * s2 + 4.0 * d[1] * u * s2 * s + 6.0 * d[2] * u2 * s2
            + 4.0 * d[3] * u2 * u * s + d[4] * u2 * u2)


def _corner(x0: float, y0: float, dydx0: float, x1: float, y1: float, dydx1: float,
            curviness: float) -> tuple[Ctrl, Ctrl]:
    """Control points of a C-shaped quintic Bézier corner from (x0, y0) with slope dydx0 to
    (x1, y1) with slope dydx1 (OpenSim's ``calcQuinticBezierCornerControlPoints``): the two
    tangent lines meet at C; the inner control points sit at the fraction ``curviness`` of the
    way from each end point towards C, doubled."""
    if abs(dydx0 - dydx1) > _ROOT_EPS:
        xc = (y1 - y0 - x1 * dydx1 + x0 * dydx0) / (dydx0 - dydx1)
    else:
        xc = 0.5 * (x1 + x0)
    yc = (xc - x1) * dydx1 + y1
    a = (xc - x0) ** 2 + (yc - y0) ** 2
    b = (xc - x1) ** 2 + (yc - y1) ** 2
    c = (x1 - x0) ** 2 + (y1 - y0) ** 2
    if not (c > a and c > b):
        raise UsageError(f"Bézier corner from ({x0:.6g}, {y0:.6g}) slope {dydx0:.6g} to "
                         f"({x1:.6g}, {y1:.6g}) slope {dydx1:.6g} is not C-shaped: the curve "
                         "parameters are inconsistent")
    x0m, y0m = x0 + curviness * (xc - x0), y0 + curviness * (yc - y0)
    x1m, y1m = x1 + curviness * (xc - x1), y1 + curviness * (yc - y1)
    return (x0, x0m, x0m, x1m, x1m, x1), (y0, y0m, y0m, y1m, y1m, y1)


def _scale_curviness(curviness: float) -> float:
    """OpenSim's mapping of a curviness in [0, 1] to the corner fraction 0.1 + 0.8 c."""
    if not 0.0 <= curviness <= 1.0:
        raise UsageError(f"curviness must lie in [0, 1], got {curviness}")
    return 0.1 + 0.8 * curviness


@dataclass(frozen=True)
class _SegmentedBezier:
    """y(x) along a chain of quintic Bézier segments, linear outside [x0, x1] (OpenSim's
    ``SmoothSegmentedFunction``). Every segment's x control values increase."""

    xs: tuple[Ctrl, ...]
    ys: tuple[Ctrl, ...]
    x0: float
    x1: float
    y0: float
    y1: float
    dydx0: float
    dydx1: float

    @classmethod
    def from_corners(cls, corners: list[tuple[Ctrl, Ctrl]], dydx0: float,
                     dydx1: float) -> _SegmentedBezier:
        xs = tuple(c[0] for c in corners)
        ys = tuple(c[1] for c in corners)
        return cls(xs, ys, xs[0][0], xs[-1][5], ys[0][0], ys[-1][5], dydx0, dydx1)

    def swapped(self) -> _SegmentedBezier:
        """The inverse function x(y): the same curve with the coordinates exchanged (needs
        nonzero end slopes and increasing y control values)."""
        for py in self.ys:
            if any(b < a for a, b in zip(py, py[1:], strict=False)):
                raise UsageError("this Bézier curve is not increasing: it has no inverse")
        return _SegmentedBezier(self.ys, self.xs, self.y0, self.y1, self.x0, self.x1,
                                1.0 / self.dydx0, 1.0 / self.dydx1)

    @staticmethod
    def _parameter(px: Ctrl, x: Any, xp: Any) -> Any:
        """u in [0, 1] with x(u) = x (x inside the segment): bisection, then Newton steps,
        which carry the exact derivative du/dx = 1/x'(u) into casadi."""
        lo = 0.0 * x
        hi = lo + 1.0
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            below = _bezier(px, mid) < x
            lo = xp.where(below, mid, lo)
            hi = xp.where(below, hi, mid)
        u = 0.5 * (lo + hi)
        for _ in range(_NEWTON_STEPS):
            u = _clamp(u - (_bezier(px, u) - x) / _bezier_du(px, u), 0.0, 1.0, xp)
        return u

    def __call__(self, x: Any, xp: Any = NP) -> Any:
        y = self.y0 + self.dydx0 * (x - self.x0)
        for px, py in zip(self.xs, self.ys, strict=True):
            u = self._parameter(px, _clamp(x, px[0], px[5], xp), xp)
            y = xp.where(x >= px[0], _bezier(py, u), y)
        return xp.where(x > self.x1, self.y1 + self.dydx1 * (x - self.x1), y)


@dataclass(frozen=True)
class Millard2012Curves:
    """OpenSim's Millard2012EquilibriumMuscle curves; the fields are the properties of its
    four curve objects with their OpenSim 4.6 defaults (``None``: OpenSim's derived default,
    see the fields). Curves are built on first use."""

    # ActiveForceLengthCurve (its curviness is fixed at 1 in OpenSim)
    active_min_norm_fiber_length: float = 0.4441
    active_transition_norm_fiber_length: float = 0.73
    active_max_norm_fiber_length: float = 1.8123
    active_shallow_ascending_slope: float = 0.8616
    active_minimum_value: float = 0.1
    # FiberForceLengthCurve; stiffness at one F0 None -> 2/(e1 - e0)
    passive_strain_at_zero_force: float = 0.0
    passive_strain_at_one_norm_force: float = 0.7
    passive_stiffness_at_low_force: float = 0.2
    passive_stiffness_at_one_norm_force: float | None = None
    passive_curviness: float = 0.75
    # ForceVelocityCurve
    fv_concentric_slope_at_vmax: float = 0.0
    fv_concentric_slope_near_vmax: float = 0.25
    fv_isometric_slope: float = 5.0
    fv_eccentric_slope_at_vmax: float = 0.0
    fv_eccentric_slope_near_vmax: float = 0.15
    fv_max_eccentric_velocity_force_multiplier: float = 1.4
    fv_concentric_curviness: float = 0.6
    fv_eccentric_curviness: float = 0.9
    # TendonForceLengthCurve; stiffness None -> 1.375/e_T
    tendon_strain_at_one_norm_force: float = 0.049
    tendon_stiffness_at_one_norm_force: float | None = None
    tendon_norm_force_at_toe_end: float = 2.0 / 3.0
    tendon_curviness: float = 0.5

    name: ClassVar[str] = "millard2012"

    def __post_init__(self) -> None:
        # build every curve now so that invalid parameters fail here, not on first use
        for curve in ("_active", "_passive", "_velocity", "_tendon"):
            getattr(self, curve)

    @property
    def has_force_velocity_inverse(self) -> bool:
        """True when both end slopes of the force-velocity curve are nonzero."""
        return self.fv_concentric_slope_at_vmax > 0.0 and self.fv_eccentric_slope_at_vmax > 0.0

    # --- curve construction (SmoothSegmentedFunctionFactory) ------------------------------
    @cached_property
    def _active(self) -> _SegmentedBezier:
        x0 = self.active_min_norm_fiber_length
        x1 = self.active_transition_norm_fiber_length
        x2 = 1.0
        x3 = self.active_max_norm_fiber_length
        ylow, dydx = self.active_minimum_value, self.active_shallow_ascending_slope
        if not (x0 >= 0.0 and x1 > x0 + _ROOT_EPS and x2 > x1 + _ROOT_EPS
                and x3 > x2 + _ROOT_EPS):
            raise UsageError("Millard2012Curves: need 0 <= active_min_norm_fiber_length < "
                             "active_transition_norm_fiber_length < 1 < "
                             "active_max_norm_fiber_length")
        if not (ylow >= 0.0 and 0.0 <= dydx < (1.0 - ylow) / (x2 - x1)):
            raise UsageError("Millard2012Curves: need active_minimum_value >= 0 and 0 <= "
                             "active_shallow_ascending_slope < (1 - minimum)/(1 - transition)")
        c = _scale_curviness(1.0)
        dx = 0.05 * x2  # half-width of the plateau corner
        xs = x2 - dx
        y1 = 1.0 - dydx * (xs - x1)
        dydx01 = 1.25 * y1 / (x1 - x0)
        x01, y01 = x0 + 0.5 * (x1 - x0), 0.5 * y1
        x1s, y1s = x1 + 0.5 * (xs - x1), y1 + 0.5 * (1.0 - y1)
        x23 = (x2 + dx) + 0.5 * (x3 - (x2 + dx))
        y23 = 0.5
        dydx23 = -1.0 / ((x3 - dx) - (x2 + dx))
        return _SegmentedBezier.from_corners([
            _corner(x0, ylow, 0.0, x01, y01, dydx01, c),
            _corner(x01, y01, dydx01, x1s, y1s, dydx, c),
            _corner(x1s, y1s, dydx, x2, 1.0, 0.0, c),
            _corner(x2, 1.0, 0.0, x23, y23, dydx23, c),
            _corner(x23, y23, dydx23, x3, ylow, 0.0, c),
        ], 0.0, 0.0)

    @cached_property
    def _passive(self) -> _SegmentedBezier:
        e0, e1 = self.passive_strain_at_zero_force, self.passive_strain_at_one_norm_force
        if not e1 > e0:
            raise UsageError("Millard2012Curves: need passive_strain_at_one_norm_force > "
                             "passive_strain_at_zero_force")
        kiso = self.passive_stiffness_at_one_norm_force
        kiso = 2.0 / (e1 - e0) if kiso is None else kiso
        klow = self.passive_stiffness_at_low_force
        if not (kiso > 1.0 / (e1 - e0) and 0.0 < klow < 1.0 / (e1 - e0)):
            raise UsageError("Millard2012Curves: need passive stiffness at one F0 > "
                             "1/(e1 - e0) > passive_stiffness_at_low_force > 0")
        c = _scale_curviness(self.passive_curviness)
        x_zero, x_iso = 1.0 + e0, 1.0 + e1
        delta = min(0.1 / kiso, 0.1 * (x_iso - x_zero))
        x_low = x_zero + delta
        x_foot = x_zero + 0.5 * (x_low - x_zero)
        y_low = klow * (x_low - x_foot)
        return _SegmentedBezier.from_corners([
            _corner(x_zero, 0.0, 0.0, x_low, y_low, klow, c),
            _corner(x_low, y_low, klow, x_iso, 1.0, kiso, c),
        ], 0.0, kiso)

    @cached_property
    def _velocity(self) -> _SegmentedBezier:
        fmax = self.fv_max_eccentric_velocity_force_multiplier
        dc, dnc = self.fv_concentric_slope_at_vmax, self.fv_concentric_slope_near_vmax
        diso = self.fv_isometric_slope
        de, dne = self.fv_eccentric_slope_at_vmax, self.fv_eccentric_slope_near_vmax
        if not (fmax > 1.0 and 0.0 <= dc < 1.0 and dc < dnc <= 1.0 and diso > 1.0
                and 0.0 <= de < fmax - 1.0 and de <= dne < fmax - 1.0):
            raise UsageError("Millard2012Curves: force-velocity parameters out of range (need "
                             "fmax > 1, 0 <= slope at vmax < slope near vmax <= 1 (shortening), "
                             "isometric slope > 1, 0 <= slope at vmax <= slope near vmax < "
                             "fmax - 1 (lengthening))")
        cc = _scale_curviness(self.fv_concentric_curviness)
        ce = _scale_curviness(self.fv_eccentric_curviness)
        x_near_c = -0.9
        y_near_c = 0.5 * dnc * (x_near_c + 1.0) + 0.5 * dc * (x_near_c + 1.0)
        x_near_e = 0.9
        y_near_e = fmax + 0.5 * dne * (x_near_e - 1.0) + 0.5 * de * (x_near_e - 1.0)
        return _SegmentedBezier.from_corners([
            _corner(-1.0, 0.0, dc, x_near_c, y_near_c, dnc, cc),
            _corner(x_near_c, y_near_c, dnc, 0.0, 1.0, diso, cc),
            _corner(0.0, 1.0, diso, x_near_e, y_near_e, dne, ce),
            _corner(x_near_e, y_near_e, dne, 1.0, fmax, de, ce),
        ], dc, de)

    @cached_property
    def _velocity_inverse(self) -> _SegmentedBezier:
        if not self.has_force_velocity_inverse:
            raise UsageError(
                "the millard2012 force-velocity curve has zero slope at v = -1 or v = 1 "
                f"(fv_concentric_slope_at_vmax = {self.fv_concentric_slope_at_vmax}, "
                f"fv_eccentric_slope_at_vmax = {self.fv_eccentric_slope_at_vmax}) and has no "
                "inverse; use MILLARD2012_INVERTIBLE (both 0.1, OpenSim's "
                "ForceVelocityInverseCurve defaults) or set both slopes > 0")
        return self._velocity.swapped()

    @cached_property
    def _tendon(self) -> _SegmentedBezier:
        e_iso = self.tendon_strain_at_one_norm_force
        kiso = self.tendon_stiffness_at_one_norm_force
        kiso = 1.375 / e_iso if kiso is None else kiso
        ftoe = self.tendon_norm_force_at_toe_end
        if not (e_iso > 0.0 and 0.0 < ftoe < 1.0 and kiso > 1.0 / e_iso):
            raise UsageError("Millard2012Curves: need tendon strain > 0, 0 < force at toe "
                             "end < 1 and tendon stiffness > 1/strain")
        c = _scale_curviness(self.tendon_curviness)
        x_iso = 1.0 + e_iso
        x_toe = (ftoe - 1.0) / kiso + x_iso
        x_foot = 1.0 + (x_toe - 1.0) / 10.0
        y_toe_mid = 0.5 * ftoe
        x_toe_mid = (y_toe_mid - 1.0) / kiso + x_iso
        dydx_toe_mid = y_toe_mid / (x_toe_mid - x_foot)
        x_toe_ctrl = x_foot + 0.5 * (x_toe_mid - x_foot)
        y_toe_ctrl = dydx_toe_mid * (x_toe_ctrl - x_foot)
        return _SegmentedBezier.from_corners([
            _corner(1.0, 0.0, 0.0, x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, c),
            _corner(x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, x_toe, ftoe, kiso, c),
        ], 0.0, kiso)

    # --- the curves -----------------------------------------------------------------------
    def active_force_length(self, l_norm: Any, xp: Any = NP) -> Any:
        """ActiveForceLengthCurve: 5 Bézier corners on [0.4441, 1.8123], 0.1 outside."""
        return self._active(l_norm, xp)

    def passive_force_length(self, l_norm: Any, xp: Any = NP) -> Any:
        """FiberForceLengthCurve: 2 corners on [1, 1.7], 0 below, slope 2/0.7 above."""
        return self._passive(l_norm, xp)

    def force_velocity(self, v_norm: Any, xp: Any = NP) -> Any:
        """ForceVelocityCurve: 4 corners on [-1, 1], constant (0, 1.4) outside."""
        return self._velocity(v_norm, xp)

    def force_velocity_inverse(self, f_v: Any, xp: Any = NP) -> Any:
        """ForceVelocityInverseCurve of these parameters (UsageError when
        ``has_force_velocity_inverse`` is false)."""
        return self._velocity_inverse(f_v, xp)

    def tendon_force_length(self, lt_norm: Any, xp: Any = NP) -> Any:
        """TendonForceLengthCurve: 2 corners up to the toe end (2/3 F0 at strain 0.0249),
        linear with slope 1.375/0.049 above, 0 below lt = 1."""
        return self._tendon(lt_norm, xp)


MILLARD2012_INVERTIBLE = Millard2012Curves(fv_concentric_slope_at_vmax=0.1,
                                           fv_eccentric_slope_at_vmax=0.1)
"""The millard2012 set with the force-velocity end slopes of OpenSim's
ForceVelocityInverseCurve defaults (0.1 at v = -1 and v = 1), so that f_V has an inverse."""


CURVE_SETS: Mapping[str, CurveSet] = types.MappingProxyType({
    "degroote2016": DeGroote2016Curves(),
    "thelen2003": Thelen2003Curves(),
    "millard2012": Millard2012Curves(),
})
"""The named curve sets (read-only), each with its OpenSim 4.6 defaults."""


def curve_set(name: str) -> CurveSet:
    """The curve set called ``name`` (a key of :data:`CURVE_SETS`); UsageError naming the valid
    names otherwise."""
    if isinstance(name, str) and name in CURVE_SETS:
        return CURVE_SETS[name]
    hint = closest(name, CURVE_SETS) if isinstance(name, str) else ""
    raise UsageError(f"unknown muscle curve set {name!r}"
                     + (f" ({hint})" if hint else "")
                     + f"; valid: {', '.join(CURVE_SETS)}")
