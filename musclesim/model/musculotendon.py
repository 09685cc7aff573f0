"""Musculotendon contraction dynamics with tendon force as the state (Eq. 30).

Model (assets/README.md §4): constant-width pennation ``w = lM0 sin(alpha0)``, linear tendon
``F_T = kT (l_T - lTs)`` with ``kT = F0 / (strain lTs)``, fibre force
``F_M / F0 = a f_L(l) f_V(v) + f_PE(l)`` and ``F_T = F_M cos(alpha)``. All functions are
vectorised over the n muscles: inputs of shape (n,) (numpy) or (n, 1) (casadi symbols);
parameters are numpy arrays of shape (n,) held by :class:`MuscleParameters`.

Functions taking ``xp`` are written with backend operations only, so ``xp=CA`` builds the
casadi expression of the same formula.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from musclesim.errors import EquilibriumError
from musclesim.model import curves
from musclesim.model.backend import NP

FIBRE_PROJECTION_FLOOR = 0.1
"""Floor of the fibre projection lM cos(alpha) = l_MT - l_T, as a fraction of lM0.

*Our choice* (assets/README.md §4 asks for a guard and leaves its value open). Eq. 30 needs
l_MT - l_T > 0; below the floor the projection is held at 0.1 lM0. No oracle state comes near
it (the smallest projection in the standing state and the Eq. 30 spot checks is 0.66 lM0).
Over the countermovement-jump box of assets/README.md §4 the zero-force projection at each
muscle's shortest length is >= 0.22 lM0 (RF at 90 deg hip flexion with a straight knee),
except for GAS at full plantarflexion with 110 deg knee flexion (0.018 lM0: l/lM0 = 0.293
against sin(alpha0) = 0.292), a corner that does not occur in jumping and where the guard
engages. 0.1 keeps clear of l = 0.15, where the width of f_L's second Gaussian term vanishes
(this matters for unpennated muscles, whose guarded length is 0.1 lM0).
"""


FIBRE_VELOCITY_LIMIT = 50.0
"""Bound on |normalised fibre velocity| in Eq. 30, in units of vmax (i.e. 500 lM0/s).

*Our choice*, a numerical guard like the projection floor. The inverse force–velocity curve is
exponential beyond its plateau (f_V > 1.8): a stretched, nearly inactive muscle whose tendon
holds more than ~1.8 a f_L F0 would need a lengthening speed that overflows sinh (f_V ≳ 230)
and makes Eq. 30 arbitrarily stiff. The required f_V is therefore clipped to
[f_V(−50), f_V(50)] = [−1.27, 3.03] before the inversion. Physiological contractions stay
within |ṽ| ≤ 1, and no oracle state comes near the bound; the guard only keeps the integration
finite in non-physiological states (e.g. a trial step of the optimiser, or the pinned foot after
lift-off).
"""


@dataclass(frozen=True)
class MuscleParameters:
    """Parameters of n musculotendon actuators (one leg), SI units.

    Attributes
    ----------
    names : tuple of str
        Muscle names, in state order.
    F0 : ndarray (n,)
        Peak isometric force [N].
    lM0 : ndarray (n,)
        Optimal fibre length [m].
    lTs : ndarray (n,)
        Tendon slack length [m].
    alpha0 : ndarray (n,)
        Pennation angle at optimal fibre length [rad], 0 <= alpha0 < pi/2.
    vmax : ndarray (n,)
        Maximum shortening velocity in optimal fibre lengths per second [lM0/s]
        (10 means 10 lM0 per second).
    tendon_strain : ndarray (n,)
        Tendon strain at F0 [-] (0.033, Zajac 1989).
    """

    names: tuple[str, ...]
    F0: np.ndarray
    lM0: np.ndarray
    lTs: np.ndarray
    alpha0: np.ndarray
    vmax: np.ndarray
    tendon_strain: np.ndarray

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        object.__setattr__(self, "names", names)
        n = len(names)
        if n == 0:
            raise ValueError("MuscleParameters: at least one muscle is needed")
        if len(set(names)) != n:
            raise ValueError(f"MuscleParameters: duplicate muscle names in {names}")
        for field in ("F0", "lM0", "lTs", "alpha0", "vmax", "tendon_strain"):
            value = np.array(getattr(self, field), dtype=float)
            if value.ndim == 0:
                value = np.full(n, float(value))
            if value.shape != (n,):
                raise ValueError(
                    f"MuscleParameters: field '{field}' has shape {value.shape}, "
                    f"expected ({n},) for muscles {names}"
                )
            value.setflags(write=False)
            object.__setattr__(self, field, value)
            for name, x in zip(names, value, strict=True):
                if not np.isfinite(x):
                    raise ValueError(f"muscle '{name}': {field} = {x} is not finite")
                if field == "alpha0":
                    if not 0.0 <= x < 0.5 * np.pi:
                        raise ValueError(f"muscle '{name}': alpha0 = {x} rad not in [0, pi/2)")
                elif x <= 0.0:
                    raise ValueError(f"muscle '{name}': {field} = {x} must be positive")

    @property
    def n(self) -> int:
        """Number of muscles."""
        return len(self.names)

    @property
    def width(self) -> np.ndarray:
        """Constant fibre width w = lM0 sin(alpha0) [m] (assets/README.md §4)."""
        return self.lM0 * np.sin(self.alpha0)

    @property
    def kT(self) -> np.ndarray:
        """Linear tendon stiffness kT = F0 / (tendon_strain lTs) [N/m]."""
        return self.F0 / (self.tendon_strain * self.lTs)

    def with_F0(self, new_F0: np.ndarray) -> MuscleParameters:
        """Return a copy with peak isometric forces ``new_F0`` [N] (kT scales with F0)."""
        return MuscleParameters(
            names=self.names,
            F0=np.array(new_F0, dtype=float),
            lM0=self.lM0,
            lTs=self.lTs,
            alpha0=self.alpha0,
            vmax=self.vmax,
            tendon_strain=self.tendon_strain,
        )

    def index(self, name: str) -> int:
        """Position of muscle ``name`` in the state order."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no muscle '{name}'; valid: {', '.join(self.names)}") from None


#: Smoothing widths of the kinks of Eq. 30 (used only by the smoothed twin that direct
#: collocation solves, :func:`musclesim.model.backend.smooth_casadi`; *our choice*, small
#: against the scale of each quantity): slack tendon, in units of F0; fibre-projection floor,
#: in units of lM0; fibre-velocity guard, in units of f_V; slack-tendon hold of the rate, in
#: F0 per second.
TENDON_FORCE_WIDTH = 1e-3
PROJECTION_WIDTH = 1e-3
FV_WIDTH = 1e-3
RATE_WIDTH = 1.0

_FV_MIN = float(curves.force_velocity(-FIBRE_VELOCITY_LIMIT))
_FV_MAX = float(curves.force_velocity(FIBRE_VELOCITY_LIMIT))


def _projection_floor(p: MuscleParameters) -> np.ndarray:
    return FIBRE_PROJECTION_FLOOR * p.lM0


def fibre_state(
    F_T: Any, l_MT: Any, p: MuscleParameters, xp: Any = NP
) -> tuple[Any, Any, Any, Any]:
    """Tendon length, fibre length and pennation from tendon force (assets/README.md §4).

    ``l_T = lTs + max(F_T, 0)/kT`` (linear tendon, slack at F_T <= 0); fibre projection
    ``x = max(l_MT - l_T, 0.1 lM0)`` (the fibre-projection guard, *our choice*, see
    :data:`FIBRE_PROJECTION_FLOOR`); ``lM = sqrt(x^2 + w^2)``, ``cos(alpha) = x / lM``.

    Parameters
    ----------
    F_T : tendon force [N], shape (n,)
    l_MT : musculotendon length [m], shape (n,)
    p : MuscleParameters
    xp : ``NP`` or ``CA``

    Returns
    -------
    (l_T [m], l_M [m], cos_alpha [-], l_norm = l_M / lM0 [-])
    """
    F_pos = xp.relu(F_T, TENDON_FORCE_WIDTH * p.F0)
    l_T = p.lTs + F_pos / p.kT
    proj = xp.floor(l_MT - l_T, _projection_floor(p), PROJECTION_WIDTH * p.lM0)
    w = p.width
    l_M = xp.sqrt(proj * proj + w * w)
    cos_alpha = proj / l_M
    return l_T, l_M, cos_alpha, l_M / p.lM0


def fibre_guard_active(F_T: np.ndarray, l_MT: np.ndarray, p: MuscleParameters) -> np.ndarray:
    """Boolean mask (n,): True where the fibre-projection guard of :func:`fibre_state` clamps."""
    l_T = p.lTs + np.maximum(np.asarray(F_T, dtype=float), 0.0) / p.kT
    return np.asarray(l_MT, dtype=float) - l_T < _projection_floor(p)


def _required_fv(F_pos: Any, a: Any, cos_alpha: Any, l_norm: Any, p: MuscleParameters, xp: Any):
    f_pe = curves.passive_force_length(l_norm, xp)
    f_l = curves.active_force_length(l_norm, xp)
    return (F_pos / (p.F0 * cos_alpha) - f_pe) / (a * f_l)


def tendon_force_rate(
    F_T: Any, l_MT: Any, v_MT: Any, a: Any, p: MuscleParameters, xp: Any = NP
) -> Any:
    """Rate of tendon force dF_T/dt [N/s], Eq. 30 (Pandy, Anderson & Hull 1992).

    The chain of assets/README.md §4: l_T = lTs + F_T/kT -> lM, cos(alpha) ->
    required f_V = (F_T/(F0 cos alpha) - f_PE)/(a f_L) -> v = f_V^-1 -> vM = v vmax lM0 ->
    dF_T/dt = kT (v_MT - vM / cos alpha). (vM / cos alpha is the rate of lM cos alpha under
    constant width.)

    Slack tendon: the chain uses max(F_T, 0), and where F_T <= 0 the rate is max(dF_T/dt, 0),
    so a slack tendon's force never becomes negative. Valid for a >= a_min > 0.

    Parameters
    ----------
    F_T : tendon force [N]
    l_MT : musculotendon length [m]
    v_MT : musculotendon lengthening velocity [m/s]
    a : activation [-]
    p : MuscleParameters
    xp : ``NP`` or ``CA``
    """
    F_pos = xp.relu(F_T, TENDON_FORCE_WIDTH * p.F0)
    _, _, cos_alpha, l_norm = fibre_state(F_pos, l_MT, p, xp)
    f_v = _required_fv(F_pos, a, cos_alpha, l_norm, p, xp)
    # fibre-velocity guard: f_v clipped to [_FV_MIN, _FV_MAX]
    f_v = xp.clip(f_v, _FV_MIN, _FV_MAX, FV_WIDTH)
    v_M = curves.force_velocity_inverse(f_v, xp) * p.vmax * p.lM0
    rate = p.kT * (v_MT - v_M / cos_alpha)
    # slack-tendon hold: where F_T <= 0 the rate is max(rate, 0)
    slack = 1.0 - xp.step(F_T, TENDON_FORCE_WIDTH * p.F0)
    return rate + slack * xp.relu(-rate, RATE_WIDTH * p.F0)


def fibre_diagnostics(F_T: np.ndarray, l_MT: np.ndarray, a: np.ndarray,
                      p: MuscleParameters) -> dict[str, np.ndarray]:
    """What Eq. 30 does inside, for auditing a trajectory: arrays (..., n) of

    ``l_norm`` (lM / lM0), ``v_norm`` (vM / (vmax lM0), lengthening positive; at the guard's
    bound where it clips), and the numerical guards' masks: ``velocity_clipped`` (required f_V
    outside [f_V(−50), f_V(50)], :data:`FIBRE_VELOCITY_LIMIT`), ``projection_guard`` (fibre
    projection held at :data:`FIBRE_PROJECTION_FLOOR`) and ``slack_tendon`` (F_T ≤ 0: the tendon
    transmits nothing and the rate is clipped at 0). Same chain as :func:`tendon_force_rate`.
    """
    F_T, l_MT, a = (np.asarray(v, dtype=float) for v in (F_T, l_MT, a))
    F_pos = np.maximum(F_T, 0.0)
    _, _, cos_alpha, l_norm = fibre_state(F_pos, l_MT, p)
    f_v = _required_fv(F_pos, a, cos_alpha, l_norm, p, NP)
    clipped = (f_v < _FV_MIN) | (f_v > _FV_MAX)
    v_norm = curves.force_velocity_inverse(np.clip(f_v, _FV_MIN, _FV_MAX))
    return {"l_norm": l_norm, "v_norm": v_norm, "velocity_clipped": clipped,
            "projection_guard": fibre_guard_active(F_pos, l_MT, p), "slack_tendon": F_T <= 0.0}


def tendon_force_rate_dF(
    F_T: np.ndarray, l_MT: np.ndarray, v_MT: np.ndarray, a: np.ndarray, p: MuscleParameters
) -> np.ndarray:
    """Analytic partial derivative d(dF_T/dt)/dF_T [1/s] of Eq. 30 (numpy), shape (n,).

    Differentiates the chain of :func:`tendon_force_rate` with the fibre projection
    x = l_MT - l_T (dx/dF_T = -1/kT, or 0 where the guard clamps):
    dlM = cos(alpha) dx, dcos(alpha) = sin^2(alpha)/lM dx, dl = dlM/lM0.
    Where F_T < 0 (and where F_T = 0 with the slack-tendon rule clipping the rate) it is 0; at
    F_T = 0 with a positive rate it is the derivative from the right. Used by semi-implicit
    integrators and for the stiffness of the tendon state (assets/README.md §6: -5767 1/s for
    GMAX at the standing state).
    """
    F_T = np.asarray(F_T, dtype=float)
    l_MT = np.asarray(l_MT, dtype=float)
    a = np.asarray(a, dtype=float)
    F_pos = np.maximum(F_T, 0.0)
    _, l_M, cos_alpha, l_norm = fibre_state(F_pos, l_MT, p)
    guard = fibre_guard_active(F_pos, l_MT, p)
    dx = np.where(guard, 0.0, -1.0 / p.kT)
    sin_sq = 1.0 - cos_alpha * cos_alpha
    dcos = sin_sq / l_M * dx
    dl = cos_alpha * dx / p.lM0

    f_l = curves.active_force_length(l_norm)
    f_pe = curves.passive_force_length(l_norm)
    num = F_pos / (p.F0 * cos_alpha) - f_pe
    den = a * f_l
    f_v = num / den
    dnum = 1.0 / (p.F0 * cos_alpha) - F_pos * dcos / (p.F0 * cos_alpha**2)
    dnum = dnum - curves.passive_force_length_derivative(l_norm) * dl
    dden = a * curves.active_force_length_derivative(l_norm) * dl
    dfv = (dnum - f_v * dden) / den

    clipped = (f_v < _FV_MIN) | (f_v > _FV_MAX)  # fibre-velocity guard: flat outside
    f_v = np.clip(f_v, _FV_MIN, _FV_MAX)
    v_norm = curves.force_velocity_inverse(f_v)
    dv_norm = np.where(clipped, 0.0, curves.force_velocity_inverse_derivative(f_v) * dfv)
    scale = p.vmax * p.lM0
    # d(vM / cos) = scale (dv / cos - v dcos / cos^2)
    d_ratio = scale * (dv_norm / cos_alpha - v_norm * dcos / cos_alpha**2)
    deriv = -p.kT * d_ratio

    rate = tendon_force_rate(F_T, l_MT, v_MT, a, p)
    active = (F_T > 0.0) | ((F_T == 0.0) & (rate > 0.0))
    return np.where(active, deriv, 0.0)


def _isometric_residual(F: np.ndarray, l_MT: np.ndarray, a: np.ndarray, p: MuscleParameters):
    """G(F) = F - F0 (a f_L + f_PE) cos(alpha) and dG/dF on the guarded fibre state."""
    _, l_M, cos_alpha, l_norm = fibre_state(F, l_MT, p)
    guard = fibre_guard_active(F, l_MT, p)
    dx = np.where(guard, 0.0, -1.0 / p.kT)
    dcos = (1.0 - cos_alpha**2) / l_M * dx
    dl = cos_alpha * dx / p.lM0
    force = a * curves.active_force_length(l_norm) + curves.passive_force_length(l_norm)
    dforce = (
        a * curves.active_force_length_derivative(l_norm)
        + curves.passive_force_length_derivative(l_norm)
    ) * dl
    G = F - p.F0 * force * cos_alpha
    dG = 1.0 - p.F0 * (dforce * cos_alpha + force * dcos)
    return G, dG


def isometric_tendon_force(
    l_MT: np.ndarray,
    a: np.ndarray,
    p: MuscleParameters,
    rtol: float = 1e-12,
    max_iter: int = 100,
) -> np.ndarray:
    """Static (isometric) tendon force [N]: v_MT = 0, dF_T/dt = 0 in Eq. 30 (so f_V = 1).

    Solves F_T = F0 (a f_L(l) + f_PE(l)) cos(alpha), with l and alpha from
    :func:`fibre_state`, on 0 <= F_T <= kT (l_MT - lTs), where the residual changes sign
    (for the default parameters the root is unique there, assets/README.md §4). Safeguarded
    Newton iteration, vectorised over the muscles: a Newton step that leaves the current
    bracket is replaced by bisection. Converges to |dF| <= rtol (F_T + 1 N).

    F_T = 0 where l_MT <= lTs (slack tendon), and where the fibre is at or below its passive
    slack length with a = 0 (the passive case).

    Raises
    ------
    EquilibriumError
        If the residual does not change sign on the bracket (the fibre guard is active even at
        F_T = kT (l_MT - lTs), i.e. l_MT hardly exceeds lTs), or the iteration does not converge.
    """
    l_MT = np.broadcast_to(np.asarray(l_MT, dtype=float), (p.n,)).copy()
    a = np.broadcast_to(np.asarray(a, dtype=float), (p.n,)).copy()
    slack = l_MT <= p.lTs
    lo = np.zeros(p.n)
    hi = np.where(slack, 0.0, p.kT * (l_MT - p.lTs))
    G_lo, _ = _isometric_residual(lo, l_MT, a, p)
    G_hi, _ = _isometric_residual(hi, l_MT, a, p)
    done = slack | (G_lo >= 0.0)
    bad = ~done & (G_hi < 0.0)
    if np.any(bad):
        names = ", ".join(np.asarray(p.names)[bad])
        raise EquilibriumError(
            f"no isometric tendon force for muscle(s) {names}: F_T - F0 (a f_L + f_PE) cos(alpha)"
            " does not change sign on [0, kT (l_MT - lTs)]"
        )
    F = np.where(done, 0.0, 0.5 * (lo + hi))
    for _ in range(max_iter):
        G, dG = _isometric_residual(F, l_MT, a, p)
        below = G < 0.0
        lo = np.where(below, F, lo)
        hi = np.where(below, hi, F)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = F - G / dG
        ok = np.isfinite(newton) & (newton > lo) & (newton < hi)
        F_new = np.where(ok, newton, 0.5 * (lo + hi))
        F_new = np.where(done, F, F_new)
        step = np.abs(F_new - F)
        F = F_new
        if np.all(done | (step <= rtol * (np.abs(F) + 1.0))):
            return np.where(done, 0.0, F)
    names = ", ".join(np.asarray(p.names)[~done])
    raise EquilibriumError(f"isometric tendon force did not converge for muscle(s) {names}")


def isometric_activation(F_T: np.ndarray, l_MT: np.ndarray, p: MuscleParameters) -> np.ndarray:
    """Activation that holds tendon force F_T isometrically: (F_T/(F0 cos a) - f_PE)/f_L [-].

    Eq. 30 with dF_T/dt = 0 and v_MT = 0 (f_V = 1); used for the biarticular muscles of the
    standing initial state (assets/README.md §7). May be negative or above 1 if F_T is not
    reachable with 0 <= a <= 1.
    """
    F_T = np.asarray(F_T, dtype=float)
    _, _, cos_alpha, l_norm = fibre_state(F_T, np.asarray(l_MT, dtype=float), p)
    return (
        F_T / (p.F0 * cos_alpha) - curves.passive_force_length(l_norm)
    ) / curves.active_force_length(l_norm)
