"""Dimensionless muscle curves: active force-length, passive force-length, force-velocity.

Every function is element-wise and takes the array namespace ``xp`` (``musclesim.model.backend``):
``NP`` evaluates numpy arrays, ``CA`` builds casadi expressions of the same formula.

Conventions (assets/README.md §4): normalised fibre length ``l = lM / lM0``; normalised fibre
velocity ``v = vM / (vmax lM0)``, lengthening positive, so ``v = -1`` is maximal shortening.

Provenance of the constants
---------------------------
Active force-length, f_L
    De Groote F., Kinney A.L., Rao A.V., Fregly B.J. (2016) Ann Biomed Eng 44:2922-2936,
    supplementary material, Eq. S2: sum of three Gaussian-like terms
    ``b1i exp(-1/2 (l - b2i)^2 / (b3i + b4i l)^2)``. The coefficients are the values printed in
    the supplement (rounded to three decimals), as tabulated in assets/README.md §4 and
    tests/data/default-model.json ``muscle_model.active_force_length``. With these rounded values
    f_L(1) = 0.99933 and the maximum is 1.00047 at l = 1.0136; the curve is used as is, not
    renormalised (OpenSim Moco instead carries unrounded coefficients with f_L(1) = 1).
Passive force-length, f_PE
    Thelen D.G. (2003) J Biomech Eng 125:70-77, Eq. 3 form
    ``(exp(kPE (l - 1)/e0) - 1) / (exp(kPE) - 1)`` for l > 1, zero otherwise, with kPE = 4 and
    e0 = 0.6 (assets/README.md §4), so f_PE(1.6) = 1. No offset at short lengths.
Force-velocity, f_V
    De Groote et al. (2016) supplement, Eq. S4: ``d1 asinh(d2 v + d3) + d4`` with d2 = -8.149,
    d3 = -0.374 as printed; d1 and d4 are re-solved so that f_V(0) = 1 and f_V(-1) = 0 exactly
    (the printed d1 = -0.318, d4 = 0.886 miss those points). The re-solved values are the ones
    used by OpenSim Moco's DeGrooteFregly2016Muscle and by tests/data/default-model.json
    ``muscle_model.force_velocity``. Its closed-form inverse is
    ``v = (sinh((f - d4)/d1) - d3)/d2``, defined for every real f.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from musclesim.model.backend import NP

# --- Active force-length: De Groote et al. 2016, suppl. Eq. S2 (assets/README.md §4) ---------
# One row per Gaussian-like term: (b1i amplitude, b2i centre, b3i width offset, b4i width slope).
FL_TERMS: tuple[tuple[float, float, float, float], ...] = (
    (0.815, 1.055, 0.162, 0.063),  # (b11, b21, b31, b41)
    (0.433, 0.717, -0.03, 0.2),  # (b12, b22, b32, b42); width b32 + b42 l vanishes at l = 0.15
    (0.1, 1.0, 0.354, 0.0),  # (b13, b23, b33, b43)
)
FL_PEAK_LENGTH = 1.0136
"""Normalised length of the f_L maximum (assets/README.md §4: 1.00047 at 1.0136)."""
FL_PEAK_VALUE = 1.00047
"""Maximum of f_L with the rounded coefficients (not renormalised)."""

# Floor on the squared Gaussian width. The second term's width b32 + b42 l is zero at
# l = 0.15, where the exponent is -inf and the term is 0; the floor makes that point give an
# exact 0 (and finite derivatives) instead of a division by zero. *Our choice*; it changes no
# value away from l = 0.15 by more than exp(-1e29).
_WIDTH_SQ_FLOOR = 1e-30

# --- Passive force-length: Thelen 2003 form (assets/README.md §4) --------------------------
KPE = 4.0
"""Passive exponential shape factor kPE (Thelen 2003; assets/README.md §4)."""
E0 = 0.6
"""Passive fibre strain at F0, e0 (Thelen 2003; assets/README.md §4): f_PE(1 + e0) = 1."""
_PE_DENOM = float(np.expm1(KPE))

# --- Force-velocity: De Groote et al. 2016, suppl. Eq. S4, d1 and d4 re-solved --------------
D1 = -0.3211346127989808
"""f_V coefficient d1, re-solved for f_V(0) = 1, f_V(-1) = 0 (printed: -0.318)."""
D2 = -8.149
"""f_V coefficient d2 (De Groote et al. 2016 supplement)."""
D3 = -0.374
"""f_V coefficient d3 (De Groote et al. 2016 supplement)."""
D4 = 0.8825327733249912
"""f_V coefficient d4, re-solved for f_V(0) = 1, f_V(-1) = 0 (printed: 0.886)."""


def _gaussian_terms(l_norm: Any, xp: Any):
    """Yield (value, d value/dl) of the three Gaussian-like terms of f_L."""
    for b1, b2, b3, b4 in FL_TERMS:
        width = b3 + b4 * l_norm
        width_sq = xp.maximum(width * width, _WIDTH_SQ_FLOOR)
        dev = l_norm - b2
        term = b1 * xp.exp(-0.5 * dev * dev / width_sq)
        # d/dl of -1/2 dev^2 / width^2 = -dev/width^2 + dev^2 b4 / width^3
        dexponent = -dev / width_sq + dev * dev * b4 * width / (width_sq * width_sq)
        yield term, term * dexponent


def active_force_length(l_norm: Any, xp: Any = NP) -> Any:
    """Active force-length multiplier f_L(l) (De Groote et al. 2016, suppl. Eq. S2).

    Parameters
    ----------
    l_norm : array or casadi expression
        Normalised fibre length lM / lM0 [-].
    xp : namespace
        ``NP`` or ``CA`` (musclesim.model.backend).

    Returns
    -------
    f_L [-]; 0.99933 at l = 1, maximum 1.00047 at l = 1.0136.
    """
    total = 0.0
    for term, _ in _gaussian_terms(l_norm, xp):
        total = total + term
    return total


def active_force_length_derivative(l_norm: Any, xp: Any = NP) -> Any:
    """Derivative d f_L / d l of :func:`active_force_length` [-]."""
    total = 0.0
    for _, dterm in _gaussian_terms(l_norm, xp):
        total = total + dterm
    return total


#: Smoothing width of the f_PE kink at l = 1 (normalised length; the smoothed twin only).
PASSIVE_STRETCH_WIDTH = 1e-3


def passive_force_length(l_norm: Any, xp: Any = NP) -> Any:
    """Passive fibre force f_PE(l) (Thelen 2003 form, kPE = 4, e0 = 0.6; assets/README.md §4).

    ``(exp(kPE (l - 1)/e0) - 1)/(exp(kPE) - 1)`` for l > 1 and 0 for l <= 1 (written with
    ``max(l - 1, 0)`` so that it needs no branch). f_PE(1.6) = 1.
    """
    stretch = xp.relu(l_norm - 1.0, PASSIVE_STRETCH_WIDTH)
    return (xp.exp(KPE * stretch / E0) - 1.0) / _PE_DENOM


def passive_force_length_derivative(l_norm: Any, xp: Any = NP) -> Any:
    """Derivative d f_PE / d l of :func:`passive_force_length` (0 for l <= 1)."""
    stretch = xp.maximum(l_norm - 1.0, 0.0)
    slope = (KPE / E0) * xp.exp(KPE * stretch / E0) / _PE_DENOM
    return xp.where(l_norm > 1.0, slope, 0.0 * l_norm)


def force_velocity(v_norm: Any, xp: Any = NP) -> Any:
    """Force-velocity multiplier f_V(v) = d1 asinh(d2 v + d3) + d4 (De Groote et al. 2016, S4).

    Parameters
    ----------
    v_norm : array or casadi expression
        Normalised fibre velocity vM / (vmax lM0), lengthening positive [-].

    Returns
    -------
    f_V [-]: f_V(-1) = 0, f_V(0) = 1, f_V(1) = 1.794.
    """
    return D1 * xp.asinh(D2 * v_norm + D3) + D4


def force_velocity_derivative(v_norm: Any, xp: Any = NP) -> Any:
    """Derivative d f_V / d v = d1 d2 / sqrt((d2 v + d3)^2 + 1) [-] (always positive)."""
    arg = D2 * v_norm + D3
    return D1 * D2 / xp.sqrt(arg * arg + 1.0)


def force_velocity_inverse(f_v: Any, xp: Any = NP) -> Any:
    """Closed-form inverse of :func:`force_velocity`: v = (sinh((f - d4)/d1) - d3)/d2.

    Defined for every real f_V (f_V < 0 gives v < -1, the case of a slack tendon in Eq. 30).
    For large f_V (roughly > 230) sinh overflows to inf in floating point.
    """
    return (xp.sinh((f_v - D4) / D1) - D3) / D2


def force_velocity_inverse_derivative(f_v: Any, xp: Any = NP) -> Any:
    """Derivative d v / d f_V of :func:`force_velocity_inverse` (positive).

    Written as sqrt(1 + sinh^2) instead of cosh, so only backend operations are needed.
    """
    s = xp.sinh((f_v - D4) / D1)
    return xp.sqrt(1.0 + s * s) / (D1 * D2)
