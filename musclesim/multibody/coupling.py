"""Coupled coordinates: joint coordinates of a ``pin.Model`` that are functions of others.

OpenSim couples coordinates in two ways: a CustomJoint's rotation or translation is a function
(``LinearFunction``, ``SimmSpline``, ``Constant``) of a coordinate (the knee of the gait models
translates the tibia by splines of the knee angle), and a CoordinateCouplerConstraint makes one
coordinate a function of another. Both are holonomic, scleronomic constraints
``q_d = f(q_k)`` between one-degree-of-freedom coordinates. Here the tree is the ``pin.Model``
with every such coordinate an ordinary joint (a dependent translation is a prismatic joint, a
dependent rotation a revolute one), and :class:`CoupledMultibody` gives the dynamics of the
system in its independent coordinates q_i (the model's coordinates less the dependent ones,
in the model's order).

The reduction. Write φ for the map q_i ↦ q that copies the independent coordinates and sets
each dependent one to its function. The velocities follow by the chain rule,

    v = G(q_i) v_i,    G = ∂v/∂v_i,

where G holds a 1 for every independent velocity and, in the row of a dependent coordinate
q_d = f(q_k), the slope f'(q_k) in the column of q_k. Differentiating once more,

    a = G a_i + Ġ v_i,    (Ġ v_i)_d = f''(q_k) v_k²    (zero in the independent rows).

The virtual work of the generalised forces τ of the full tree over the motions the couplings
allow, δq = G δq_i, is τᵀ G δq_i: a force on a dependent coordinate acts on the independent
ones as Gᵀ τ. The kinetic energy is ½ vᵀ M v = ½ v_iᵀ (Gᵀ M G) v_i, so d'Alembert's principle
projected on the allowed motions gives the reduced equations of motion

    M_i(q_i) a_i + h_i(q_i, v_i) = τ_i,
    M_i = Gᵀ M(φ(q_i)) G,
    h_i = Gᵀ rnea(φ(q_i), G v_i, Ġ v_i)        (velocity products, gravity, -Jᵀ f_ext),
    Gᵀ rnea(q, v, G a_i + Ġ v_i) = M_i a_i + h_i    (the reduced inverse dynamics),

with τ_i the independent coordinates' own forces plus Gᵀ τ_full for forces given per coordinate
of the full tree. Forward dynamics solves the nv_i × nv_i system M_i a_i = τ_i − h_i
(Featherstone's ABA does not apply: the reduced system is not a tree): by LAPACK's LU on
numbers, by an LᵀDL factorisation on SX and casadi's ``"ldl"`` Linsol on MX, never casadi's
default ``solve`` (unpivoted Gram-Schmidt QR on SX, whose error grows with the mass matrix's
poor scaling: ``_ltdl_solve_sx``). Kinematics (frames, COM, point Jacobians) is that of the
tree at φ(q_i); a Jacobian J of the tree becomes J G.

A dependent coordinate's force is the constraint's reaction: it is what the full tree's RNEA
returns on that coordinate at (φ(q_i), G v_i, G a_i + Ġ v_i), not something the reduced model
applies. Couplings are between one-degree-of-freedom joints (revolute or prismatic, nq = nv =
1); the independent side may be any such joint that is not itself dependent, and the other
joints of the model (free-flyers, spherical, ...) stay independent.

The coupling functions (:class:`LinearFunction`, :class:`Constant`, :class:`SimmSpline`)
evaluate their value and first two derivatives on numpy numbers or casadi ``SX``/``MX``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import casadi as ca
import numpy as np

from ..errors import UsageError
from .dynamics import Multibody, quantity_function
from .spatial import SX, Array, Backend, Placement, backend_of

#: The one-degree-of-freedom joint types a coupling may join (Pinocchio short names).
COUPLABLE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ",
                    "JointModelRevoluteUnaligned", "JointModelPX", "JointModelPY",
                    "JointModelPZ", "JointModelPrismaticUnaligned")

_SYMBOLIC = (ca.SX, ca.MX)


def _is_symbolic(x) -> bool:
    return isinstance(x, _SYMBOLIC)


# --- coupling functions ---------------------------------------------------------------------------


class CouplingFunction(Protocol):
    """A function of one coordinate with two derivatives, on numbers or casadi symbols."""

    def evaluate(self, x) -> tuple[Any, Any, Any]:
        """(f(x), f'(x), f''(x))."""
        ...


@dataclass(frozen=True)
class LinearFunction:
    """f(x) = slope x + intercept (OpenSim's LinearFunction; Pinocchio's mimic joint with
    scaling = slope and offset = intercept)."""

    slope: float
    intercept: float = 0.0

    def evaluate(self, x) -> tuple[Any, Any, Any]:
        return self.slope * x + self.intercept, float(self.slope), 0.0

    def __call__(self, x):
        return self.evaluate(x)[0]


@dataclass(frozen=True)
class Constant:
    """f(x) = value (OpenSim's Constant: the dependent coordinate is locked)."""

    value: float

    def evaluate(self, x) -> tuple[Any, Any, Any]:
        if _is_symbolic(x):
            return type(x)(float(self.value)), 0.0, 0.0
        return float(self.value) + 0.0 * x, 0.0, 0.0

    def __call__(self, x):
        return self.evaluate(x)[0]


@dataclass(frozen=True)
class SimmSpline:
    """OpenSim's ``SimmSpline`` through the knots (x, y): an interpolating cubic spline that is
    *not* the natural one. As OpenSim computes it (Forsythe, Malcolm and Moler's ``spline``):

    - n ≥ 4 knots: C2 piecewise cubic whose third derivative on the first (last) interval is
      that of the cubic through the first (last) four knots, 6 f[x0, x1, x2, x3] in divided
      differences (not zero second derivatives at the ends, as a natural spline would have);
    - n = 3: the parabola through the three knots; n = 2: the line through the two.
    - Outside [x0, x_{n-1}] it is extended by its tangent line at the end knot (the value and
      slope are continuous there, the second derivative drops to zero: C1 across the end knots).

    On the interval [x_k, x_{k+1}], with t = x - x_k, f = y_k + b_k t + c_k t² + d_k t³. The
    second derivatives m_k at the knots solve the tridiagonal system
    h_{k-1} m_{k-1} + 2 (h_{k-1} + h_k) m_k + h_k m_{k+1} = 6 (Δ_k - Δ_{k-1}) (h_k = x_{k+1} -
    x_k, Δ_k = (y_{k+1} - y_k) / h_k) with the end rows (m_1 - m_0) / h_0 = 6 f[x0..x3] and
    (m_{n-1} - m_{n-2}) / h_{n-2} = 6 f[x_{n-4}..x_{n-1}] (both zero for n = 3).

    On casadi symbols the interval is chosen by ``if_else`` on the knots: the value and the
    derivatives are exact piecewise polynomials, and casadi's own derivative of the value
    equals the first derivative given here."""

    x: tuple[float, ...]
    y: tuple[float, ...]
    _pieces: np.ndarray = field(init=False, repr=False, compare=False)

    def __init__(self, x: Sequence[float], y: Sequence[float]) -> None:
        xs = np.asarray(x, dtype=float).reshape(-1)
        ys = np.asarray(y, dtype=float).reshape(-1)
        if xs.size != ys.size:
            raise UsageError(f"SimmSpline: {xs.size} x values and {ys.size} y values")
        if xs.size < 2:
            raise UsageError("SimmSpline: at least two knots are needed")
        if not np.all(np.isfinite(xs)) or not np.all(np.isfinite(ys)):
            raise UsageError("SimmSpline: the knots must be finite")
        if np.any(np.diff(xs) <= 0):
            raise UsageError("SimmSpline: the x values must increase strictly")
        object.__setattr__(self, "x", tuple(float(v) for v in xs))
        object.__setattr__(self, "y", tuple(float(v) for v in ys))
        object.__setattr__(self, "_pieces", _spline_pieces(xs, ys))

    @property
    def coefficients(self) -> np.ndarray:
        """(n - 1) × 4 array of (y_k, b_k, c_k, d_k) per interval."""
        return self._pieces[1:-1, 1:].copy()

    def second_derivatives(self) -> np.ndarray:
        """f'' at the knots (from inside the knot range)."""
        c = self._pieces[1:-1, 3]
        last = 2.0 * c[-1] + 6.0 * self._pieces[-2, 4] * (self.x[-1] - self.x[-2])
        return np.append(2.0 * c, last)

    def _thresholds(self) -> list[tuple[float, bool]]:
        """(knot, strict) after which the next piece applies: x ≥ x0, ..., x ≥ x_{n-2},
        x > x_{n-1} (the end knot belongs to the last interval, as in OpenSim)."""
        xs = self.x
        return [(xs[k], False) for k in range(len(xs) - 1)] + [(xs[-1], True)]

    def evaluate(self, x) -> tuple[Any, Any, Any]:
        pieces = self._pieces
        if _is_symbolic(x):
            cls = type(x)
            coef = [cls(float(v)) for v in pieces[0]]
            for k, (knot, strict) in enumerate(self._thresholds()):
                cond = x > knot if strict else x >= knot
                coef = [ca.if_else(cond, float(new), old)
                        for new, old in zip(pieces[k + 1], coef, strict=True)]
            base, y0, b, c, d = coef
        else:
            xa = np.asarray(x, dtype=float)
            index = np.zeros(xa.shape, dtype=int)
            for knot, strict in self._thresholds():
                index += (xa > knot) if strict else (xa >= knot)
            base, y0, b, c, d = (pieces[index, j] for j in range(5))
        t = x - base
        value = y0 + t * (b + t * (c + t * d))
        first = b + t * (2.0 * c + 3.0 * d * t)
        second = 2.0 * c + 6.0 * d * t
        if not _is_symbolic(x) and np.ndim(x) == 0:
            return float(value), float(first), float(second)
        return value, first, second

    def __call__(self, x):
        return self.evaluate(x)[0]


def _spline_pieces(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n + 1) × 5 rows (base, y, b, c, d) of the pieces of :class:`SimmSpline`: the tangent
    line left of x0, the n - 1 cubics, the tangent line right of x_{n-1}."""
    n = x.size
    h = np.diff(x)
    delta = np.diff(y) / h
    if n == 2:
        m = np.zeros(2)
    else:
        A = np.zeros((n, n))
        r = np.zeros(n)
        for k in range(1, n - 1):
            A[k, k - 1], A[k, k], A[k, k + 1] = h[k - 1], 2.0 * (h[k - 1] + h[k]), h[k]
            r[k] = 6.0 * (delta[k] - delta[k - 1])
        A[0, 0], A[0, 1] = -1.0, 1.0
        A[-1, -2], A[-1, -1] = -1.0, 1.0
        if n > 3:
            r[0] = 6.0 * h[0] * _divided_difference3(x[0:4], y[0:4])
            r[-1] = 6.0 * h[-1] * _divided_difference3(x[-4:], y[-4:])
        m = np.linalg.solve(A, r)
    b = delta - h * (2.0 * m[:-1] + m[1:]) / 6.0
    c = m[:-1] / 2.0
    d = (m[1:] - m[:-1]) / (6.0 * h)
    b_end = delta[-1] + h[-1] * (m[-2] + 2.0 * m[-1]) / 6.0
    rows = [[x[0], y[0], b[0], 0.0, 0.0]]
    rows += [[x[k], y[k], b[k], c[k], d[k]] for k in range(n - 1)]
    rows.append([x[-1], y[-1], b_end, 0.0, 0.0])
    return np.array(rows)


def _divided_difference3(x: np.ndarray, y: np.ndarray) -> float:
    """f[x0, x1, x2, x3]."""
    d1 = np.diff(y) / np.diff(x)
    d2 = np.diff(d1) / (x[2:] - x[:-2])
    return float((d2[1] - d2[0]) / (x[3] - x[0]))


# --- the reduced mass matrix's solve on SX --------------------------------------------------------


def _ltdl_solve_sx(M: ca.SX, b: ca.SX) -> ca.SX:
    """x = M⁻¹ b for a symmetric positive definite SX matrix M, by M = Lᵀ D L (L unit lower
    triangular; Featherstone's LTDL, eliminating from the last coordinate back, so that a
    tree's mass matrix in parent-before-child order fills in no entry) and two triangular
    solves, skipping the structural zeros. Only M's lower triangle is read.

    Why not ``ca.solve``: on SX (and DM) it permutes M to block triangular form and, beyond
    3 × 3, factorises it by *modified Gram-Schmidt* QR without pivoting, x = R⁻¹ (Qᵀ b)
    (casadi's documentation of ``solve``; its ``Matrix::qr``). The computed Q is not quite
    orthogonal (‖QᵀQ - I‖ = 2e-14..6e-14 on the reduced mass matrix of OpenSim's
    DynamicJumperModel; O(cond(M) ε) at worst) and x inherits that defect times
    ‖R⁻¹‖ ‖b‖ = ‖b‖ / σ_min(M) ≈ 760 / 0.014 there. A musculoskeletal mass matrix is badly
    *scaled* (pelvis translations 75 kg, foot rotations 0.015 kg m²: cond(M) ≈ 6e3, while the
    diagonally scaled D^-1/2 M D^-1/2 has 2e2..3e2), and there the SX accelerations were off
    by 1.3e-10..4.5e-10 (|a| ≈ 10..30) at all five states tried, whereas LAPACK's LU (the numpy
    path) and this LTDL are within 2e-13 of the exact solution of the same rounded system
    (q, G and Ġ v_i are bit-identical between the paths, the right-hand side agrees to 2e-13
    of |b| ≈ 760 and M to 4e-15). A Cholesky-type factorisation of an SPD matrix needs no
    pivoting and its error is governed by the scaled condition number. On MX,
    :meth:`CoupledMultibody.aba` asks casadi for its ``"ldl"`` Linsol (within 1.5e-13 there),
    not the default ``"qr"`` (sparse Householder QR: up to 1.1e-12)."""
    n = M.shape[0]
    sp = M.sparsity()

    def nonzero(e) -> bool:
        return not e.is_zero()

    # A[i][j], j <= i: the lower triangle's nonzeros
    A: list[dict[int, ca.SX]] = [{} for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            if sp.has_nz(i, j):
                e = M[i, j]
                if nonzero(e):
                    A[i][j] = e
    D: list = [None] * n
    L: list[dict[int, ca.SX]] = [{} for _ in range(n)]
    for k in reversed(range(n)):
        d = A[k].get(k)
        if d is None:
            raise UsageError(f"aba: the reduced mass matrix has a structurally zero pivot at "
                             f"independent coordinate {k} (a massless branch?)")
        D[k] = d
        row = {j: e for j, e in A[k].items() if j < k}
        L[k] = {j: e / d for j, e in row.items()}
        for i, lki in L[k].items():
            Ai = A[i]
            for j, akj in row.items():
                if j <= i:
                    Ai[j] = Ai[j] - lki * akj if j in Ai else -(lki * akj)
    cols = []
    for c in range(b.shape[1]):
        z = [b[i, c] for i in range(n)]
        for k in reversed(range(n)):  # Lᵀ z = b (z_k final once the rows below are done)
            for j, lkj in L[k].items():
                z[j] = z[j] - lkj * z[k]
        x = [z[i] / D[i] for i in range(n)]  # D y = z
        for i in range(n):  # L x = y
            for j, lij in L[i].items():
                x[i] = x[i] - lij * x[j]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


# --- couplings ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Coupling:
    """q[dependent] = function(q[independent]); the coordinates are joints of the pin.Model
    (names or joint ids) with one degree of freedom each."""

    dependent: str | int
    independent: str | int
    function: CouplingFunction


@dataclass(frozen=True)
class _Resolved:
    dep_joint: int
    ind_joint: int
    dep_q: int  # index in the full q
    dep_v: int  # index in the full v
    ind_qi: int  # index of the independent coordinate in q_i
    ind_vi: int  # ... and in v_i
    function: CouplingFunction


class CoupledMultibody:
    """The dynamics of a :class:`~musclesim.multibody.Multibody` (or of a ``pin.Model``) in its
    independent coordinates, some of its one-degree-of-freedom coordinates being functions of
    others (see the module doc for the equations).

    Arguments and results are in the independent coordinates: ``q_i`` (:attr:`nq`), ``v_i``,
    ``a_i``, ``tau_i`` (:attr:`nv`); numpy numbers or casadi ``SX``/``MX`` columns, as for
    Multibody. :meth:`configuration`, :meth:`velocity` and :meth:`acceleration` give the full
    tree's q, v, a; :meth:`independent_q`/:meth:`independent_v` go the other way."""

    def __init__(self, model, couplings: Sequence[Coupling], source: str | None = None) -> None:
        self.multibody = model if isinstance(model, Multibody) else Multibody(model, source)
        mb = self.multibody
        joints = mb.joints
        names = {j.name: j.id for j in joints[1:]}

        def joint_of(ref, role: str) -> int:
            if isinstance(ref, str):
                if ref not in names:
                    raise UsageError(f"coupling: {role} joint '{ref}' is not in the model")
                jid = names[ref]
            else:
                jid = int(ref)
                if not 0 < jid < mb.njoints:
                    raise UsageError(f"coupling: {role} joint {jid}: the model has joints "
                                     f"1..{mb.njoints - 1}")
            j = joints[jid]
            if j.type not in COUPLABLE_JOINTS:
                raise UsageError(f"coupling: {role} joint '{j.name}' is a {j.type}; a coupling "
                                 "joins one-degree-of-freedom joints: "
                                 + ", ".join(COUPLABLE_JOINTS))
            return jid

        pairs = []
        for cp in couplings:
            if not hasattr(cp.function, "evaluate"):
                raise UsageError(f"coupling of '{cp.dependent}': its function has no evaluate()")
            d, i = joint_of(cp.dependent, "dependent"), joint_of(cp.independent, "independent")
            if d == i:
                raise UsageError(f"coupling: joint '{joints[d].name}' depends on itself")
            pairs.append((d, i, cp.function))
        deps = [d for d, _, _ in pairs]
        if len(set(deps)) != len(deps):
            raise UsageError("coupling: a joint is made dependent twice")
        for d, i, _ in pairs:
            if i in deps:
                raise UsageError(f"coupling: '{joints[d].name}' depends on "
                                 f"'{joints[i].name}', which is itself dependent (couple both "
                                 "to the independent coordinate instead)")
        dep_q = {joints[d].idx_q for d in deps}
        dep_v = {joints[d].idx_v for d in deps}
        #: indices of the independent coordinates in the full q and v
        self.q_index = [k for k in range(mb.nq) if k not in dep_q]
        self.v_index = [k for k in range(mb.nv) if k not in dep_v]
        self.nq, self.nv = len(self.q_index), len(self.v_index)
        self.couplings = [
            _Resolved(d, i, joints[d].idx_q, joints[d].idx_v,
                      self.q_index.index(joints[i].idx_q), self.v_index.index(joints[i].idx_v),
                      f)
            for d, i, f in pairs]
        self._by_dep_q = {c.dep_q: c for c in self.couplings}
        #: names of the dependent and of the independent joints (in the model's order)
        self.dependent_joints = [joints[d].name for d in sorted(deps)]
        self.independent_joints = [j.name for j in joints[1:] if j.id not in deps]

    # --- plumbing -------------------------------------------------------------------------------

    def _inputs(self, extra: Sequence = (), **named) -> tuple[Backend, dict]:
        xp = backend_of(*[x for x in named.values() if x is not None],
                        *[getattr(x, "vector", x) for x in extra if x is not None])
        sizes = {"q_i": self.nq, "v_i": self.nv, "a_i": self.nv, "tau_i": self.nv,
                 "tau_full": self.multibody.nv}
        return xp, {k: (None if x is None else xp.vector(x, sizes[k], k))
                    for k, x in named.items()}

    def _phi(self, qi, xp: Backend):
        """φ(q_i) and, per coupling, (f, f', f'') at its independent coordinate."""
        values = {c.dep_q: c.function.evaluate(qi[c.ind_qi]) for c in self.couplings}
        parts = []
        pos = 0
        for k in range(self.multibody.nq):
            if k in values:
                parts.append(values[k][0])
            else:
                parts.append(qi[pos])
                pos += 1
        if xp.symbolic:
            q = xp.vcat([xp.cls(p) if not isinstance(p, _SYMBOLIC) else p for p in parts])
        else:
            q = np.array([float(p) for p in parts])
        return q, [values[c.dep_q] for c in self.couplings]

    def _G(self, derivs, xp: Backend):
        nv = self.multibody.nv
        G = xp.zeros(nv, self.nv)
        for col, row in enumerate(self.v_index):
            G[row, col] = 1.0
        for c, (_, d1, _) in zip(self.couplings, derivs, strict=True):
            if isinstance(d1, float) and d1 == 0.0:
                continue  # a structural zero (Constant)
            G[c.dep_v, c.ind_vi] = d1
        return G

    def _bias(self, vi, derivs, xp: Backend):
        """Ġ v_i: f''(q_k) v_k² in the rows of the dependent coordinates."""
        gamma = xp.zeros(self.multibody.nv)
        for c, (_, _, d2) in zip(self.couplings, derivs, strict=True):
            if isinstance(d2, float) and d2 == 0.0:
                continue
            vk = vi[c.ind_vi]
            gamma[c.dep_v] = d2 * vk * vk
        return gamma

    def _state(self, qi, vi, xp: Backend):
        q, derivs = self._phi(qi, xp)
        G = self._G(derivs, xp)
        v = None if vi is None else G @ vi
        gamma = None if vi is None else self._bias(vi, derivs, xp)
        return q, G, v, gamma

    # --- coordinates ----------------------------------------------------------------------------

    def independent_q(self, q) -> Array:
        """q_i from a full configuration q (the dependent entries dropped)."""
        xp = backend_of(q)
        q = xp.vector(q, self.multibody.nq, "q")
        return q[self.q_index] if not xp.symbolic else xp.vcat([q[k] for k in self.q_index])

    def independent_v(self, v) -> Array:
        """v_i from a full velocity (or acceleration) v."""
        xp = backend_of(v)
        v = xp.vector(v, self.multibody.nv, "v")
        return v[self.v_index] if not xp.symbolic else xp.vcat([v[k] for k in self.v_index])

    def configuration(self, q_i) -> Array:
        """q = φ(q_i): the full tree's configuration."""
        xp, x = self._inputs(q_i=q_i)
        return self._phi(x["q_i"], xp)[0]

    def coupling_jacobian(self, q_i) -> Array:
        """G(q_i) = ∂v/∂v_i, nv(full) × nv."""
        xp, x = self._inputs(q_i=q_i)
        return self._G(self._phi(x["q_i"], xp)[1], xp)

    def coupling_bias(self, q_i, v_i) -> Array:
        """Ġ v_i, the part of the full acceleration at a_i = 0."""
        xp, x = self._inputs(q_i=q_i, v_i=v_i)
        return self._bias(x["v_i"], self._phi(x["q_i"], xp)[1], xp)

    def velocity(self, q_i, v_i) -> Array:
        """v = G v_i."""
        xp, x = self._inputs(q_i=q_i, v_i=v_i)
        return self._state(x["q_i"], x["v_i"], xp)[2]

    def acceleration(self, q_i, v_i, a_i) -> Array:
        """a = G a_i + Ġ v_i."""
        xp, x = self._inputs(q_i=q_i, v_i=v_i, a_i=a_i)
        _, G, _, gamma = self._state(x["q_i"], x["v_i"], xp)
        return G @ x["a_i"] + gamma

    def generalized_forces(self, q_i, tau_full) -> Array:
        """Gᵀ τ: generalised forces given per coordinate of the full tree (dependent ones
        included), as forces on the independent coordinates."""
        xp, x = self._inputs(q_i=q_i, tau_full=tau_full)
        G = self._G(self._phi(x["q_i"], xp)[1], xp)
        return G.T @ x["tau_full"]

    # --- dynamics -------------------------------------------------------------------------------

    def rnea(self, q_i, v_i, a_i, f_ext: Sequence | None = None) -> Array:
        """τ_i = Gᵀ rnea(φ(q_i), G v_i, G a_i + Ġ v_i, f_ext) = M_i a_i + h_i."""
        xp, x = self._inputs(f_ext or (), q_i=q_i, v_i=v_i, a_i=a_i)
        q, G, v, gamma = self._state(x["q_i"], x["v_i"], xp)
        return G.T @ self.multibody.rnea(q, v, G @ x["a_i"] + gamma, f_ext)

    def crba(self, q_i) -> Array:
        """M_i = Gᵀ M(φ(q_i)) G (symmetric)."""
        xp, x = self._inputs(q_i=q_i)
        q, G, _, _ = self._state(x["q_i"], None, xp)
        return G.T @ self.multibody.crba(q) @ G

    mass_matrix = crba

    def nonlinear_effects(self, q_i, v_i, f_ext: Sequence | None = None) -> Array:
        """h_i = Gᵀ rnea(φ(q_i), G v_i, Ġ v_i, f_ext): the reduced RNEA at a_i = 0."""
        xp, x = self._inputs(f_ext or (), q_i=q_i, v_i=v_i)
        q, G, v, gamma = self._state(x["q_i"], x["v_i"], xp)
        return G.T @ self.multibody.rnea(q, v, gamma, f_ext)

    def gravity(self, q_i) -> Array:
        """g_i = Gᵀ g(φ(q_i))."""
        xp, x = self._inputs(q_i=q_i)
        q, G, _, _ = self._state(x["q_i"], None, xp)
        return G.T @ self.multibody.gravity(q)

    generalized_gravity = gravity

    def aba(self, q_i, v_i, tau_i=None, f_ext: Sequence | None = None, *,
            tau_full=None) -> Array:
        """a_i solving M_i a_i = τ_i + Gᵀ τ_full − h_i (``tau_i`` on the independent
        coordinates, ``tau_full`` per coordinate of the full tree; both default to zero).
        The name is Multibody's: the solve is one of size nv (LU on numbers, LᵀDL on SX,
        casadi's ``"ldl"`` on MX; see ``_ltdl_solve_sx`` for why not ``ca.solve``)."""
        xp, x = self._inputs(f_ext or (), q_i=q_i, v_i=v_i, tau_i=tau_i, tau_full=tau_full)
        q, G, v, gamma = self._state(x["q_i"], x["v_i"], xp)
        mb = self.multibody
        rhs = -(G.T @ mb.rnea(q, v, gamma, f_ext))
        if x["tau_i"] is not None:
            rhs = rhs + x["tau_i"]
        if x["tau_full"] is not None:
            rhs = rhs + G.T @ x["tau_full"]
        Mi = G.T @ mb.crba(q) @ G
        if xp is SX:
            return _ltdl_solve_sx(Mi, rhs)  # not ca.solve: see _ltdl_solve_sx
        if xp.symbolic:
            return ca.solve(Mi, rhs, "ldl")  # MX: casadi's sparse LDLᵀ Linsol (not its "qr")
        return np.linalg.solve(Mi, rhs)

    forward_dynamics = aba

    def kinetic_energy(self, q_i, v_i) -> Array:
        """½ v_iᵀ M_i v_i (= ½ vᵀ M v of the full tree)."""
        xp, x = self._inputs(q_i=q_i, v_i=v_i)
        q, _, v, _ = self._state(x["q_i"], x["v_i"], xp)
        return 0.5 * (v.T @ self.multibody.crba(q) @ v)

    def potential_energy(self, q_i) -> Array:
        """Gravity's potential energy −m g·c (m the total mass, c the COM, g model.gravity)."""
        mb = self.multibody
        g = np.asarray(mb.gravity_motion[0:3], dtype=float)
        c = self.com(q_i)
        return -mb.total_mass * (g @ c if not isinstance(c, _SYMBOLIC) else
                                 ca.dot(ca.DM(g), c))

    # --- kinematics -----------------------------------------------------------------------------

    def forward_kinematics(self, q_i) -> list[Placement]:
        """oMi of every joint of the tree at φ(q_i) (:meth:`Multibody.forward_kinematics`)."""
        return self.multibody.forward_kinematics(self.configuration(q_i))

    def frame_placement(self, q_i, frame) -> Placement:
        """oMf of a frame (id or name) at φ(q_i)."""
        return self.multibody.frame_placement(self.configuration(q_i), frame)

    def frame_placements(self, q_i) -> list[Placement]:
        """oMf of every frame at φ(q_i)."""
        return self.multibody.frame_placements(self.configuration(q_i))

    def point_jacobian(self, q_i, frame, local_point=(0.0, 0.0, 0.0)) -> Array:
        """3 × nv Jacobian of a frame point's world velocity with respect to v_i: J(φ(q_i)) G."""
        xp = backend_of(q_i, local_point)
        qi = xp.vector(q_i, self.nq, "q_i")
        q, G, _, _ = self._state(qi, None, xp)
        return self.multibody.point_jacobian(q, frame, local_point) @ G

    def com(self, q_i) -> Array:
        """Centre of mass at φ(q_i)."""
        return self.multibody.com(self.configuration(q_i))

    def com_jacobian(self, q_i) -> Array:
        """∂ċ/∂v_i = J_com(φ(q_i)) G."""
        xp, x = self._inputs(q_i=q_i)
        q, G, _, _ = self._state(x["q_i"], None, xp)
        return self.multibody.com_jacobian(q) @ G

    def com_velocity(self, q_i, v_i) -> Array:
        """ċ at (φ(q_i), G v_i)."""
        xp, x = self._inputs(q_i=q_i, v_i=v_i)
        q, _, v, _ = self._state(x["q_i"], x["v_i"], xp)
        return self.multibody.com_velocity(q, v)

    # --- casadi Functions -----------------------------------------------------------------------

    def casadi_function(self, which: str, *, cse: bool = True) -> ca.Function:
        """A casadi Function on ``SX`` symbols of the independent coordinates: ``"rnea"``
        (q_i, v_i, a_i), ``"aba"`` (q_i, v_i, tau_i), ``"crba"`` (q_i), ``"nonlinear_effects"``
        (q_i, v_i), ``"gravity"`` (q_i), ``"com"`` (q_i), ``"configuration"`` (q_i),
        ``"coupling_jacobian"`` (q_i)."""
        return quantity_function(self, which, suffix="_i", cse=cse,
                                 q_only=("configuration", "coupling_jacobian"))


__all__ = ["COUPLABLE_JOINTS", "Constant", "CoupledMultibody", "Coupling", "CouplingFunction",
           "LinearFunction", "SimmSpline"]
