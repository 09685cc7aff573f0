"""Muscle paths: points fixed on links → musculotendon length, lengthening speed, moment arms.

A path is a polyline through origin, via and insertion points, each fixed in a link frame.
l_MT = Σ_k |p_{k+1} − p_k|; its Jacobian is Σ_k e_kᵀ (J_{k+1} − J_k) with e_k the unit vector
along segment k and J the linear frame Jacobians from Pinocchio (not finite differences).
Moment arms r = −∂l_MT/∂q (assets/README.md §1), so that a tension F contributes r·F to the
generalised force, and the lengthening speed is v_MT = ∂l_MT/∂q · q̇ = −r · q̇.

The point-to-point structure leaves room for wrapping surfaces: a wrapping segment only has to
provide its length and its Jacobian in the same form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .skeleton import BodyPoint, Skeleton


@dataclass(frozen=True)
class PathKinematics:
    """Lengths (n,), moment arms (n, nq), and the world path points of every muscle."""

    length: np.ndarray
    moment_arms: np.ndarray
    points: list[np.ndarray]


class MusclePaths:
    """Polyline muscle paths on a :class:`Skeleton`."""

    def __init__(self, skeleton: Skeleton, names: tuple[str, ...],
                 points: list[list[tuple[str, tuple[float, float, float]]]]) -> None:
        self.skeleton = skeleton
        self.names = names
        unique: list[BodyPoint] = []
        index: dict[int, int] = {}
        self._idx: list[np.ndarray] = []
        for pts in points:
            ids = []
            for link, xyz in pts:
                bp = skeleton.add_point(link, xyz)
                if bp.frame_id not in index:
                    index[bp.frame_id] = len(unique)
                    unique.append(bp)
                ids.append(index[bp.frame_id])
            self._idx.append(np.array(ids))
        self._points = unique
        # segment endpoints as flat index arrays for vectorised length/Jacobian sums
        self._seg_a = np.concatenate([ix[:-1] for ix in self._idx])
        self._seg_b = np.concatenate([ix[1:] for ix in self._idx])
        self._seg_owner = np.concatenate([np.full(len(ix) - 1, m) for m, ix in
                                          enumerate(self._idx)])

    @property
    def n(self) -> int:
        return len(self.names)

    def body_points(self) -> list[BodyPoint]:
        return list(self._points)

    def kinematics(self, q: np.ndarray) -> PathKinematics:
        """Lengths, moment arms r = −∂l/∂q and world points at configuration q."""
        pos, jac = self.skeleton.points_and_jacobians(q, self._points)
        d = pos[self._seg_b] - pos[self._seg_a]
        seg_len = np.linalg.norm(d, axis=1)
        e = d / seg_len[:, None]
        dl = np.einsum("si,siq->sq", e, jac[self._seg_b] - jac[self._seg_a])
        length = np.bincount(self._seg_owner, seg_len, minlength=self.n)
        grad = np.zeros((self.n, self.skeleton.nq))
        np.add.at(grad, self._seg_owner, dl)
        return PathKinematics(length, -grad, [pos[ix] for ix in self._idx])

    def lengths(self, q: np.ndarray) -> np.ndarray:
        pos = self.skeleton.point_positions(q, self._points)
        seg_len = np.linalg.norm(pos[self._seg_b] - pos[self._seg_a], axis=1)
        return np.bincount(self._seg_owner, seg_len, minlength=self.n)

    def world_points(self, q: np.ndarray) -> list[np.ndarray]:
        """World coordinates (k_i, 3) of each muscle's path points, for drawing."""
        pos = self.skeleton.point_positions(q, self._points)
        return [pos[ix] for ix in self._idx]
