"""6-D spatial algebra on numpy numbers and casadi symbols alike.

Conventions are Pinocchio's (and Featherstone's, *Rigid Body Dynamics Algorithms*, 2008, ch. 2,
with the two halves swapped): a motion vector is ``[v; ω]`` (linear velocity of the body point at
the frame's origin, then angular velocity), a force vector ``[f; n]`` (force, then moment about
the origin). A placement ``aMb = (R, p)`` maps coordinates in frame b to frame a,
``x_a = R x_b + p`` (``pin.SE3``'s rotation and translation).

Every function takes its operands as numpy arrays (vectors 1-D, matrices 2-D) or as casadi
``SX``/``MX`` (columns and matrices) and returns the same family: the :class:`Backend` of the
operands is found by :func:`backend_of` and supplies the handful of primitives that differ
(concatenation, cross products, solves). Constants (placements, inertias read from a
``pin.Model``) are numpy arrays; :meth:`Backend.const` turns them into casadi ``DM`` with
structural zeros, so that a symbolic expression carries no operation on a known zero.
Motion and force vectors may also be 6×k matrices (k vectors side by side, e.g. a joint's motion
subspace).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import UsageError

#: A vector or matrix of one family: ``np.ndarray``, ``ca.SX``, ``ca.MX`` (or ``ca.DM`` constants).
Array = Any
#: A placement ``(R, p)``: rotation 3×3 and translation 3.
Placement = tuple[Array, Array]


class Backend:
    """The primitives that differ between numpy and casadi."""

    name = "abstract"
    symbolic = False

    def __repr__(self) -> str:
        return f"<Backend {self.name}>"


class NumpyBackend(Backend):
    """Floats in numpy arrays: vectors are 1-D, matrices 2-D."""

    name = "numpy"
    symbolic = False

    def vector(self, x, n: int | None = None, what: str = "vector") -> np.ndarray:
        """``x`` as a float vector (of length ``n`` when given)."""
        if isinstance(x, ca.DM):
            x = x.full()
        a = np.asarray(x, dtype=float).reshape(-1)
        if n is not None and a.shape != (n,):
            raise UsageError(f"{what}: expected {n} numbers, got {a.size}")
        return a

    def const(self, a) -> np.ndarray:
        """A numpy constant in this family."""
        return np.asarray(a, dtype=float)

    def vcat(self, parts) -> np.ndarray:
        """Stack vectors (or matrices) vertically."""
        return np.concatenate([np.asarray(p, float) if np.ndim(p) else np.atleast_1d(p)
                               for p in parts], axis=0)

    def hcat(self, parts) -> np.ndarray:
        """Put matrices (or vectors, as columns) side by side."""
        return np.column_stack(parts)

    def matrix(self, rows) -> np.ndarray:
        """A matrix from nested lists of scalars."""
        return np.array(rows, dtype=float)

    def zeros(self, *shape: int) -> np.ndarray:
        return np.zeros(shape)

    def eye(self, n: int) -> np.ndarray:
        return np.eye(n)

    def sin(self, x):
        return np.sin(x)

    def cos(self, x):
        return np.cos(x)

    def cross(self, a, b) -> np.ndarray:
        """a × b for a 3-vector ``a`` and a 3-vector or 3×k matrix ``b`` (column-wise)."""
        return np.cross(a, b, axisa=0, axisb=0, axisc=0)

    def solve(self, A, B) -> np.ndarray:
        """A⁻¹ B (a division when A is 1×1)."""
        if A.shape == (1, 1):
            return B / A[0, 0]
        return np.linalg.solve(A, B)

    def assign(self, M, rows: slice, cols: slice, X):
        """``M[rows, cols] = X``, returning M."""
        M[rows, cols] = np.reshape(X, M[rows, cols].shape)
        return M


class CasadiBackend(Backend):
    """casadi symbols of one class (``ca.SX`` or ``ca.MX``): everything is a matrix, vectors
    are columns."""

    symbolic = True

    def __init__(self, cls) -> None:
        self.cls = cls
        self.name = cls.__name__

    def vector(self, x, n: int | None = None, what: str = "vector"):
        """``x`` as a column of this class (of length ``n`` when given)."""
        if isinstance(x, (ca.SX, ca.MX, ca.DM)):
            if isinstance(x, ca.MX) and self.cls is not ca.MX:
                raise UsageError(f"{what}: an MX argument among SX ones")
            if isinstance(x, ca.SX) and self.cls is not ca.SX:
                raise UsageError(f"{what}: an SX argument among MX ones")
            v = self.cls(x)
            if v.shape[1] != 1 and v.shape[0] == 1:
                v = v.T
        elif isinstance(x, (list, tuple)):
            v = ca.vertcat(*[self.cls(e) for e in x]) if len(x) else self.cls(0, 1)
        else:
            v = self.cls(ca.DM(np.asarray(x, dtype=float).reshape(-1)))
        if v.shape[1] != 1 or (n is not None and v.shape[0] != n):
            raise UsageError(f"{what}: expected a column of {n} entries, got shape {v.shape}")
        return v

    def const(self, a) -> ca.DM:
        """A numpy constant as a ``DM`` whose zeros are structural."""
        a = np.asarray(a, dtype=float)
        return ca.sparsify(ca.DM(a if a.ndim else float(a)))

    def vcat(self, parts):
        return ca.vertcat(*parts)

    def hcat(self, parts):
        return ca.horzcat(*parts)

    def matrix(self, rows):
        return ca.vertcat(*[ca.horzcat(*[self.cls(e) for e in r]) for r in rows])

    def zeros(self, *shape: int):
        return self.cls(*shape) if len(shape) == 2 else self.cls(shape[0], 1)

    def eye(self, n: int):
        return ca.DM.eye(n)

    def sin(self, x):
        return ca.sin(x)

    def cos(self, x):
        return ca.cos(x)

    def cross(self, a, b):
        if b.shape[1] == 1:
            return ca.cross(a, b)
        return ca.horzcat(*[ca.cross(a, b[:, k]) for k in range(b.shape[1])])

    def solve(self, A, B):
        if A.shape == (1, 1):
            return B / A
        return ca.solve(A, B)

    def assign(self, M, rows: slice, cols: slice, X):
        M[rows, cols] = X
        return M


NUMPY = NumpyBackend()
SX = CasadiBackend(ca.SX)
MX = CasadiBackend(ca.MX)


def backend_of(*xs) -> Backend:
    """The family of the operands: MX if any is MX, SX if any is SX, else numpy. Mixing SX
    and MX is an error (casadi cannot combine them)."""
    has_sx = has_mx = False
    for x in xs:
        if isinstance(x, ca.MX):
            has_mx = True
        elif isinstance(x, ca.SX):
            has_sx = True
        elif isinstance(x, (list, tuple)):
            for e in x:
                has_mx |= isinstance(e, ca.MX)
                has_sx |= isinstance(e, ca.SX)
    if has_sx and has_mx:
        raise UsageError("arguments mix casadi SX and MX")
    return MX if has_mx else SX if has_sx else NUMPY


def _xp(xp: Backend | None, *xs) -> Backend:
    return backend_of(*xs) if xp is None else xp


def _lin(x):
    """The first three rows (the linear part) of a motion or force vector, or of 6×k of them.
    (casadi reads ``x[0:3]`` of a matrix as linear indexing, hence the explicit column.)"""
    return x[0:3] if isinstance(x, np.ndarray) else x[0:3, :]


def _ang(x):
    """The last three rows (the angular part)."""
    return x[3:6] if isinstance(x, np.ndarray) else x[3:6, :]


# --- 3-D helpers ----------------------------------------------------------------------------------


def skew(a, xp: Backend | None = None) -> Array:
    """[a]×, the matrix of the cross product: [a]× b = a × b."""
    xp = _xp(xp, a)
    return xp.matrix([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rotation_about(axis, c, s, xp: Backend | None = None) -> Array:
    """The rotation by the angle with cosine ``c`` and sine ``s`` about the numeric unit
    ``axis`` (Rodrigues: R = c 1 + s [u]× + (1 - c) u uᵀ; Featherstone eq. 2.5's rotation).
    The three coordinate axes get their explicit matrices (no 1 - c + c left symbolic)."""
    xp = _xp(xp, c, s)
    u = np.asarray(axis, dtype=float)
    for k, e in enumerate(np.eye(3)):
        if np.array_equal(u, e):
            i, j = (k + 1) % 3, (k + 2) % 3
            rows = [[0.0] * 3 for _ in range(3)]
            rows[k][k] = 1.0
            rows[i][i], rows[i][j], rows[j][i], rows[j][j] = c, -s, s, c
            return xp.matrix(rows)
    w = 1.0 - c
    rows = [[(c if i == j else 0.0) + w * (u[i] * u[j])
             + s * (0.0 if i == j else (-u[3 - i - j] if (j - i) % 3 == 1 else u[3 - i - j]))
             for j in range(3)] for i in range(3)]
    return xp.matrix(rows)


def quaternion_rotation(x, y, z, w, xp: Backend | None = None) -> Array:
    """The rotation matrix of the unit quaternion ``w + x i + y j + z k`` (Pinocchio stores
    quaternions as x, y, z, w). The usual quadratic form; it is a rotation only for unit
    quaternions, which is what Pinocchio assumes too."""
    xp = _xp(xp, x, y, z, w)
    tx, ty, tz = 2 * x, 2 * y, 2 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return xp.matrix([[1 - (tyy + tzz), txy - twz, txz + twy],
                      [txy + twz, 1 - (txx + tzz), tyz - twx],
                      [txz - twy, tyz + twx, 1 - (txx + tyy)]])


# --- placements -----------------------------------------------------------------------------------


def placement(M) -> Placement:
    """``(R, p)`` of a ``pin.SE3`` as numpy arrays."""
    return np.array(M.rotation, dtype=float), np.array(M.translation, dtype=float)


def compose(A: Placement, B: Placement, xp: Backend | None = None) -> Placement:
    """aMc = aMb bMc: (R_A R_B, R_A p_B + p_A)."""
    xp = _xp(xp, *A, *B)
    (Ra, pa), (Rb, pb) = A, B
    return Ra @ Rb, Ra @ pb + pa


def inverse(A: Placement, xp: Backend | None = None) -> Placement:
    """bMa from aMb: (Rᵀ, -Rᵀ p)."""
    R, p = A
    return R.T, -(R.T @ p)


def act_point(A: Placement, x, xp: Backend | None = None) -> Array:
    """A point's coordinates in a from those in b: R x + p."""
    R, p = A
    return R @ x + p


# --- motion and force transforms (Featherstone §2.8, eqs. 2.24-2.27 in [lin; ang] order) ------


def motion_act(A: Placement, m, xp: Backend | None = None) -> Array:
    """aX_b m: a motion given in b, in a: [R v + p × (R ω); R ω]."""
    xp = _xp(xp, *A, m)
    R, p = A
    w = R @ _ang(m)
    return xp.vcat([R @ _lin(m) + xp.cross(p, w), w])


def motion_act_inv(A: Placement, m, xp: Backend | None = None) -> Array:
    """bX_a m: a motion given in a, in b: [Rᵀ (v - p × ω); Rᵀ ω]."""
    xp = _xp(xp, *A, m)
    R, p = A
    w = _ang(m)
    return xp.vcat([R.T @ (_lin(m) - xp.cross(p, w)), R.T @ w])


def force_act(A: Placement, f, xp: Backend | None = None) -> Array:
    """aX*_b f: a force given in b, in a: [R f; p × (R f) + R n]."""
    xp = _xp(xp, *A, f)
    R, p = A
    fl = R @ _lin(f)
    return xp.vcat([fl, xp.cross(p, fl) + R @ _ang(f)])


def force_act_inv(A: Placement, f, xp: Backend | None = None) -> Array:
    """bX*_a f: a force given in a, in b: [Rᵀ f; Rᵀ (n - p × f)]."""
    xp = _xp(xp, *A, f)
    R, p = A
    fl = _lin(f)
    return xp.vcat([R.T @ fl, R.T @ (_ang(f) - xp.cross(p, fl))])


def motion_matrix(A: Placement, xp: Backend | None = None) -> Array:
    """The 6×6 matrix of :func:`motion_act`: [[R, [p]× R], [0, R]]."""
    xp = _xp(xp, *A)
    R, p = A
    Z = xp.zeros(3, 3)
    return xp.vcat([xp.hcat([R, skew(p, xp) @ R]), xp.hcat([Z, R])])


def force_matrix(A: Placement, xp: Backend | None = None) -> Array:
    """The 6×6 matrix of :func:`force_act`: [[R, 0], [[p]× R, R]] (= motion_matrix(A)⁻ᵀ)."""
    xp = _xp(xp, *A)
    R, p = A
    Z = xp.zeros(3, 3)
    return xp.vcat([xp.hcat([R, Z]), xp.hcat([skew(p, xp) @ R, R])])


# --- cross products (Featherstone §2.9, eqs. 2.31-2.33) -------------------------------------------


def crm(v, m, xp: Backend | None = None) -> Array:
    """v × m, the motion cross product: [ω × u + v × w; ω × w] for v = [v; ω], m = [u; w]
    (the rate of change of m carried along with velocity v)."""
    xp = _xp(xp, v, m)
    lin, ang = _lin(v), _ang(v)
    return xp.vcat([xp.cross(ang, _lin(m)) + xp.cross(lin, _ang(m)), xp.cross(ang, _ang(m))])


def crf(v, f, xp: Backend | None = None) -> Array:
    """v ×* f, the force cross product: [ω × f; ω × n + v × f] (= -(v×)ᵀ f)."""
    xp = _xp(xp, v, f)
    lin, ang = _lin(v), _ang(v)
    return xp.vcat([xp.cross(ang, _lin(f)), xp.cross(ang, _ang(f)) + xp.cross(lin, _lin(f))])


def crm_matrix(v, xp: Backend | None = None) -> Array:
    """The 6×6 matrix of ``crm(v, ·)``: [[[ω]×, [v]×], [0, [ω]×]]."""
    xp = _xp(xp, v)
    W, V = skew(_ang(v), xp), skew(_lin(v), xp)
    return xp.vcat([xp.hcat([W, V]), xp.hcat([xp.zeros(3, 3), W])])


def crf_matrix(v, xp: Backend | None = None) -> Array:
    """The 6×6 matrix of ``crf(v, ·)``: [[[ω]×, 0], [[v]×, [ω]×]]."""
    xp = _xp(xp, v)
    W, V = skew(_ang(v), xp), skew(_lin(v), xp)
    return xp.vcat([xp.hcat([W, xp.zeros(3, 3)]), xp.hcat([V, W])])


# --- inertias (Featherstone §2.13, eqs. 2.62-2.66) ------------------------------------------------


@dataclass(frozen=True)
class RigidInertia:
    """The spatial inertia of a rigid body about a frame's origin, by its ten parameters:
    mass ``m``, first moment ``h = m c`` (c: centre of mass) and rotational inertia ``Ibar``
    about the origin (= I_c - m [c]×², the parallel-axis theorem). Its 6×6 matrix in
    [lin; ang] order is [[m 1, -[h]×], [[h]×, Ibar]]. The parameters are additive (two bodies
    in one frame: add them, Featherstone eq. 2.67), which makes it the representation of the
    composite inertias of the CRBA. Entries are numbers or casadi symbols."""

    m: Array
    h: Array
    Ibar: Array

    @classmethod
    def from_pin(cls, inertia) -> RigidInertia:
        """From a ``pin.Inertia`` (mass, lever c, rotational inertia about the COM)."""
        m = float(inertia.mass)
        c = np.array(inertia.lever, dtype=float)
        Ic = np.array(inertia.inertia, dtype=float)
        return cls(m, m * c, Ic + m * (c @ c * np.eye(3) - np.outer(c, c)))

    def in_backend(self, xp: Backend) -> RigidInertia:
        """The numeric parameters as constants of ``xp``."""
        return RigidInertia(self.m, xp.const(self.h), xp.const(self.Ibar))

    def matrix(self, xp: Backend | None = None) -> Array:
        """The 6×6 matrix."""
        xp = _xp(xp, self.h, self.Ibar)
        H = skew(self.h, xp)
        return xp.vcat([xp.hcat([self.m * xp.eye(3), -H]), xp.hcat([H, self.Ibar])])

    def mul(self, v, xp: Backend | None = None) -> Array:
        """I v (a momentum, or a force from an acceleration): [m v - h × ω; h × v + Ibar ω]."""
        xp = _xp(xp, self.h, self.Ibar, v)
        lin, ang = _lin(v), _ang(v)
        return xp.vcat([self.m * lin - xp.cross(self.h, ang),
                        xp.cross(self.h, lin) + self.Ibar @ ang])

    def transform(self, A: Placement, xp: Backend | None = None) -> RigidInertia:
        """The same inertia about a's origin, from this one about b's (A = aMb):
        aX*_b I bX_a. h' = R h + m p and, with a = R h,
        Ibar' = R Ibar Rᵀ - (a pᵀ + p aᵀ - 2 (a·p) 1) - m (p pᵀ - (p·p) 1)
        (the parallel-axis theorem written with [x]×[y]× = y xᵀ - (x·y) 1)."""
        xp = _xp(xp, *A, self.h, self.Ibar)
        R, p = A
        a = R @ self.h
        apT = _outer(a, p, xp)
        pa = _dot(a, p, xp)
        pp = _dot(p, p, xp)
        Ibar = (R @ self.Ibar @ R.T - (apT + apT.T) - self.m * _outer(p, p, xp)
                + (2 * pa + self.m * pp) * xp.eye(3))
        return RigidInertia(self.m, a + self.m * p, Ibar)

    def __add__(self, other: RigidInertia) -> RigidInertia:
        return RigidInertia(self.m + other.m, self.h + other.h, self.Ibar + other.Ibar)


def _outer(a, b, xp: Backend) -> Array:
    return np.outer(a, b) if xp is NUMPY else a @ b.T


def _dot(a, b, xp: Backend) -> Array:
    return a @ b if xp is NUMPY else a.T @ b


def inertia_to_parent(A: Placement, I, xp: Backend | None = None) -> Array:
    """aX*_b I bX_a for a general 6×6 inertia I about b's origin (e.g. an articulated-body
    inertia, Featherstone eq. 7.43's transform), A = aMb. With I = [[A0, B], [Bᵀ, C]], the
    blocks rotated to a's axes (A' = R A0 Rᵀ, ...) and P = [p]×:
    [[A', B' - A' P], [B'ᵀ + P A', C' + P B' - (B'ᵀ + P A') P]]."""
    xp = _xp(xp, *A, I)
    R, p = A
    A1 = R @ I[0:3, 0:3] @ R.T
    B1 = R @ I[0:3, 3:6] @ R.T
    C1 = R @ I[3:6, 3:6] @ R.T
    lower = B1.T + xp.cross(p, A1)  # B'ᵀ + P A'
    upper = lower.T  # B' - A' P (A' symmetric, Pᵀ = -P)
    # C' + P B' - lower P, where lower P = -(P lowerᵀ)ᵀ
    C2 = C1 + xp.cross(p, B1) + xp.cross(p, lower.T).T
    return xp.vcat([xp.hcat([A1, upper]), xp.hcat([lower, C2])])
