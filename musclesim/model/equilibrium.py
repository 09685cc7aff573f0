"""Static standing state by the paper's procedure (1992, 'Optimal Control Problem').

Posture from the model file, zero velocities; uniaxial muscles at a(0) = a_stand with tendon
forces from Eq. 30 at dF_T/dt = 0 (isometric equilibrium); the biarticular forces from the joint
equations at zero acceleration, legs · Σᵢ r_ij Fᵢ = g_j(q) for the ankle, knee and hip (a linear
solve), and their activations from isometric equilibrium. The contact-joint equation is closed by
the heel spring: q_contact = −g_contact(q)/k (assets/README.md §7), iterated to a fixed point
because g depends slightly on q_contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import EquilibriumError
from .musculotendon import isometric_activation, isometric_tendon_force


@dataclass(frozen=True)
class StandingState:
    """The standing initial state and what the procedure computed on the way."""

    x: np.ndarray
    q: np.ndarray
    activations: np.ndarray
    tendon_forces: np.ndarray
    biarticular: tuple[str, ...]
    heel_torque: float
    residual_acceleration: float


def spanned_joints(model, q: np.ndarray, tol: float = 1e-9) -> list[list[int]]:
    """Indices of the joints each muscle spans (nonzero moment arm at q)."""
    r = model.moment_arms(q)
    return [list(np.flatnonzero(np.abs(row) > tol)) for row in r]


def standing_posture(model) -> np.ndarray:
    """Joint angles of the standing posture with the contact hinge at 0 (rad)."""
    st = model.description.standing
    q = np.zeros(model.nq)
    q[model.joint_index["ankle"]] = st.ankle_dorsiflexion
    q[model.joint_index["knee"]] = -st.knee_flexion
    q[model.joint_index["hip"]] = st.hip_flexion
    return q


def standing_state(model, q: np.ndarray | None = None,
                   uniaxial_activation: float | None = None) -> StandingState:
    """Run the standing procedure; raise EquilibriumError if it has no admissible solution."""
    q = standing_posture(model) if q is None else np.array(q, float)
    a_u = model.description.standing.uniaxial_activation if uniaxial_activation is None \
        else uniaxial_activation
    c = model.contact_index
    k = model.heel.stiffness
    def demand(q):  # what muscles and the heel spring must hold: gravity less passive moments
        return model.gravity(q) - model.passive_torque(q)

    for _ in range(50):  # fixed point q_c = -g_c(q)/k; contraction factor ~ |∂g_c/∂q_c|/k << 1
        g = demand(q)
        q_new = -g[c] / k
        if abs(q_new - q[c]) < 1e-15:
            break
        q[c] = q_new
    g = demand(q)
    if g[c] <= 0:
        raise EquilibriumError(
            f"standing posture puts the whole-body COM behind the heel-toe hinge (g_contact = "
            f"{g[c]:.3g} N m ≤ 0): the heel spring cannot hold it; lean further forward")
    spans = spanned_joints(model, q)
    other = [j for j in range(model.nq) if j != c]
    bi = [i for i, s in enumerate(spans) if len(s) > 1]
    uni = [i for i, s in enumerate(spans) if len(s) == 1]
    names = model.muscle_names
    if len(bi) != len(other):
        raise EquilibriumError(
            f"the standing procedure needs as many multi-joint muscles as joints above the "
            f"contact ({len(other)}); this model has {len(bi)}: {[names[i] for i in bi]}")
    l_mt = model.musculotendon_lengths(q)
    p = model.muscles
    F = np.zeros(model.n_muscles)
    a = np.full(model.n_muscles, float(a_u))
    F_all = isometric_tendon_force(l_mt, a, p)
    F[uni] = F_all[uni]
    r = model.moment_arms(q)
    rhs = g[other] - model.legs * (r[np.ix_(uni, other)].T @ F[uni])
    A = model.legs * r[np.ix_(bi, other)].T
    F_bi = np.linalg.solve(A, rhs)
    if np.any(F_bi < 0):
        bad = [f"{names[i]} = {f:.1f} N" for i, f in zip(bi, F_bi, strict=True) if f < 0]
        raise EquilibriumError("standing equilibrium needs negative (pushing) biarticular "
                               f"forces: {', '.join(bad)}; change the posture (knee flexion, COM "
                               "position) or the uniaxial activation")
    F[bi] = F_bi
    a_bi = isometric_activation(F_bi, l_mt[bi], _subset(p, bi))
    a_min = model.activation.a_min
    bad = [(names[i], ai) for i, ai in zip(bi, a_bi, strict=True) if not a_min <= ai <= 1.0]
    if bad:
        raise EquilibriumError(
            "standing equilibrium has no solution within [a_min, 1]: "
            + ", ".join(f"{n} needs a = {v:.4f}" for n, v in bad)
            + f" (a_min = {a_min}); change the standing posture in the model file")
    a[bi] = a_bi
    x = model.pack(q, np.zeros(model.nq), a, F)
    res = float(np.max(np.abs(model.accelerations(x))))
    return StandingState(x=x, q=q, activations=a, tendon_forces=F,
                         biarticular=tuple(names[i] for i in bi),
                         heel_torque=float(-k * q[c]), residual_acceleration=res)


def _subset(p, idx):
    return type(p)(names=tuple(p.names[i] for i in idx), F0=p.F0[idx], lM0=p.lM0[idx],
                   lTs=p.lTs[idx], alpha0=p.alpha0[idx], vmax=p.vmax[idx],
                   tendon_strain=p.tendon_strain[idx])


def static_state(model, q: np.ndarray, a_floor: float | None = None) -> StandingState:
    """A static state at posture ``q`` (rad; the contact hinge from the heel spring as in
    :func:`standing_state`) held by the least total squared activation: min Σ aᵢ² over
    a ∈ [a_floor, 1] (default: the standing procedure's uniaxial activation, 0.05 in the
    shipped model, above the a_min where inverting force-velocity is ill-conditioned) with
    every muscle isometric (Eq. 30 at dF_T/dt = 0) and legs · Σᵢ r_ij Fᵢ(a)
    = g_j(q) − passive_j(q) at the ankle, knee and hip (SLSQP). For postures the paper's
    standing procedure cannot hold (a deep squat: the fixed uniaxial activations already
    over-hold a joint and a biarticular force would have to push). Raises EquilibriumError
    when no admissible activations hold the posture."""
    from scipy.optimize import minimize

    q = np.array(q, float)
    c = model.contact_index
    k = model.heel.stiffness
    for _ in range(50):
        g = model.gravity(q) - model.passive_torque(q)
        q_new = -g[c] / k
        if abs(q_new - q[c]) < 1e-15:
            break
        q[c] = q_new
    g = model.gravity(q) - model.passive_torque(q)
    other = [j for j in range(model.nq) if j != c]
    l_mt = model.musculotendon_lengths(q)
    r = model.moment_arms(q)
    p = model.muscles
    a_min = model.description.standing.uniaxial_activation if a_floor is None else a_floor
    a_min = max(float(a_min), model.activation.a_min)
    scale = max(1.0, float(np.max(np.abs(g[other]))))

    def held(a):
        F = isometric_tendon_force(l_mt, a, p)
        return (model.legs * (r[:, other].T @ F) - g[other]) / scale

    res = minimize(lambda a: float(a @ a), np.full(model.n_muscles, 0.2), jac=lambda a: 2 * a,
                   method="SLSQP", bounds=[(a_min, 1.0)] * model.n_muscles,
                   constraints=[{"type": "eq", "fun": held}],
                   options={"ftol": 1e-12, "maxiter": 500})
    if not res.success or np.max(np.abs(held(res.x))) > 1e-8:
        raise EquilibriumError(f"no activations in [{a_min}, 1] hold this posture statically "
                               f"({res.message}); choose a shallower posture")
    a = res.x
    F = isometric_tendon_force(l_mt, a, p)
    x = model.pack(q, np.zeros(model.nq), a, F)
    return StandingState(x=x, q=q, activations=a, tendon_forces=F, biarticular=(),
                         heel_torque=float(-k * q[c]),
                         residual_acceleration=float(np.max(np.abs(model.accelerations(x)))))


def seated_posture(model, ankle: float = 0.0) -> np.ndarray:
    """Joint angles of the seated posture of ``[seat]`` (knee and hip flexion) with the ankle
    at ``ankle`` (rad, dorsiflexion) and the contact hinge at 0."""
    st = model.description.seat
    q = np.zeros(model.nq)
    q[model.joint_index["ankle"]] = ankle
    q[model.joint_index["knee"]] = -st.knee_flexion
    q[model.joint_index["hip"]] = st.hip_flexion
    return q


def seated_state(model, a_floor: float | None = None) -> StandingState:
    """The static seated state: the knee and hip of ``[seat]``, feet flat, thighs on the seat,
    held by the least total squared activation (assets/README.md §11).

    Unknowns: the activations a (every muscle isometric, Eq. 30 at dF_T/dt = 0), the ankle angle
    (it sets how deep the thighs sink into the seat, hence how much weight the seat takes) and
    the contact hinge q_c (the heel spring's deflection). Conditions: all joint equations at
    rest, legs · rᵀ F(a) + heel + seat + passive = g(q), with a in [a_floor, 1] (default: the
    standing procedure's uniaxial activation) and the ankle inside its range; minimised Σ aᵢ²
    (SLSQP). Raises EquilibriumError when the model has no seat or no admissible state exists
    (e.g. a seat too high for the feet to reach the floor or too low to be sat on)."""
    from scipy.optimize import minimize

    if model.seat is None:
        raise EquilibriumError("seated_state needs a model with its seat enabled "
                               "(Model.with_seat())")
    c, ia = model.contact_index, model.joint_index["ankle"]
    lo, up = model.limits.lower[ia], model.limits.upper[ia]
    p = model.muscles
    nm = model.n_muscles
    a_min = model.description.standing.uniaxial_activation if a_floor is None else a_floor
    a_min = max(float(a_min), model.activation.a_min)
    zero = np.zeros(model.nq)

    def posture(z):
        q = seated_posture(model, z[nm])
        q[c] = z[nm + 1]
        return q

    def residual(z):
        q = posture(z)
        F = isometric_tendon_force(model.musculotendon_lengths(q), z[:nm], p)
        tau = (model.muscle_torques(q, F) + model.heel_torque(q, zero)
               + model.seat_forces(q, zero)[1] + model.passive_torque(q))
        return tau - model.gravity(q)

    scale = max(1.0, float(np.max(np.abs(model.gravity(seated_posture(model))))))
    best = None
    for ankle0 in np.linspace(lo, up, 7)[1:-1]:  # a few starts: the seat's depth is nonlinear
        z0 = np.concatenate([np.full(nm, 0.1), [ankle0, -1e-3]])
        res = minimize(lambda z: float(z[:nm] @ z[:nm]), z0, method="SLSQP",
                       jac=lambda z: np.concatenate([2 * z[:nm], [0.0, 0.0]]),
                       bounds=[(a_min, 1.0)] * nm + [(lo, up), (-0.05, 0.0)],
                       constraints=[{"type": "eq", "fun": lambda z: residual(z) / scale}],
                       options={"ftol": 1e-12, "maxiter": 500})
        ok = res.success and np.max(np.abs(residual(res.x))) < 1e-6 * scale
        if ok and (best is None or res.fun < best.fun):
            best = res
    if best is None:
        raise EquilibriumError(
            f"no static seated state: no activations in [{a_min}, 1] and ankle angle in its "
            f"range hold knee flexion {np.degrees(model.description.seat.knee_flexion):g} deg "
            f"and hip flexion {np.degrees(model.description.seat.hip_flexion):g} deg on a "
            f"seat {model.seat.height:g} m high; change the seat height or the seated posture "
            f"in [seat]")
    q = posture(best.x)
    a = best.x[:nm]
    F = isometric_tendon_force(model.musculotendon_lengths(q), a, p)
    x = model.pack(q, np.zeros(model.nq), a, F)
    return StandingState(x=x, q=q, activations=a, tendon_forces=F, biarticular=(),
                         heel_torque=float(model.heel_torque(q, zero)[c]),
                         residual_acceleration=float(np.max(np.abs(model.accelerations(x)))))
