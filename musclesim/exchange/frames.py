"""Axes and rotations shared by the OpenSim exporter and importer.

musclesim frames (assets/README.md §1): x anterior, z superior, y = every joint axis, pointing
to the subject's left. OpenSim frames: x anterior, y superior, z to the subject's right. A
vector with musclesim components v has the OpenSim components ``OSIM_FROM_MS @ v``:
(x, y, z)_ms -> (x, z, -y)_osim. The matrix is a proper rotation (Rx(-90 deg)) with entries 0
and ±1 only, so the conversion is exact in floating point both ways.
"""

from __future__ import annotations

import math

import numpy as np

OSIM_FROM_MS = np.array([[1.0, 0.0, 0.0],
                         [0.0, 0.0, 1.0],
                         [0.0, -1.0, 0.0]])
"""Components of a musclesim vector in OpenSim axes: ``v_osim = OSIM_FROM_MS @ v_ms``."""

MS_FROM_OSIM = OSIM_FROM_MS.T
"""The inverse map, ``v_ms = MS_FROM_OSIM @ v_osim``."""


def snap(a: np.ndarray, tol: float = 1e-14) -> np.ndarray:
    """Entries within ``tol`` of -1, 0 or 1 set to those values (rotation matrices built from
    angles such as pi carry 1e-16 residues; snapping keeps axis-aligned frames exact)."""
    a = np.array(a, float)
    for v in (-1.0, 0.0, 1.0):
        a[np.abs(a - v) < tol] = v
    return a


def rot_x(t: float) -> np.ndarray:
    """Rotation about x by ``t`` rad."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(t: float) -> np.ndarray:
    """Rotation about y by ``t`` rad."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(t: float) -> np.ndarray:
    """Rotation about z by ``t`` rad."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def matrix_from_body_xyz(angles) -> np.ndarray:
    """OpenSim ``orientation``: body-fixed x-y-z angles (rad) -> rotation R = Rx Ry Rz
    (maps frame components to parent components). Snapped (see :func:`snap`)."""
    a, b, c = (float(v) for v in angles)
    return snap(rot_x(a) @ rot_y(b) @ rot_z(c))


def body_xyz_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`matrix_from_body_xyz` (body-fixed x-y-z angles, rad)."""
    R = np.asarray(R, float)
    b = math.asin(max(-1.0, min(1.0, R[0, 2])))
    if abs(R[0, 2]) < 1.0 - 1e-12:
        a = math.atan2(-R[1, 2], R[2, 2])
        c = math.atan2(-R[0, 1], R[0, 0])
    else:  # gimbal lock: put everything into a
        a = math.atan2(R[2, 1], R[1, 1])
        c = 0.0
    return _clean(a), _clean(b), _clean(c)


def matrix_from_rpy(rpy) -> np.ndarray:
    """URDF ``rpy`` (fixed-axis roll, pitch, yaw) -> R = Rz(yaw) Ry(pitch) Rx(roll), snapped."""
    r, p, y = (float(v) for v in rpy)
    return snap(rot_z(y) @ rot_y(p) @ rot_x(r))


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`matrix_from_rpy`."""
    R = np.asarray(R, float)
    p = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        r = math.atan2(R[2, 1], R[2, 2])
        y = math.atan2(R[1, 0], R[0, 0])
    else:
        r = math.atan2(-R[1, 2], R[1, 1])
        y = 0.0
    return _clean(r), _clean(p), _clean(y)


def frame_with_z_along(axis: np.ndarray) -> np.ndarray:
    """A rotation Q whose third column is the unit vector ``axis`` (Q e_z = axis).

    The first column is the x axis made orthogonal to ``axis`` (y if ``axis`` is along x), so an
    axis along ±y gives an exact matrix of 0 and ±1.
    """
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return snap(np.column_stack([x, y, z]))


def _clean(v: float) -> float:
    """-0.0 -> 0.0 and 1e-17 residues -> 0 (tidy numbers in the files)."""
    return 0.0 if abs(v) < 1e-15 else v
