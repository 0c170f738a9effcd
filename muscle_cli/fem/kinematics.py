"""Rigid motion of keyed manipulators and bones: quaternions, slerp between keys, the pose at a
time and its action on points (plain numpy; the constraints file's keys are parsed into `Key` by
`muscle_cli.io.constraints`, the solver's constraints and colliders move by them).

Rotations are unit quaternions [w, x, y, z]; ``rotate`` Euler angles are XYZ in degrees (extrinsic
x, then y, then z: Maya's default ``xyz`` rotate order). Between keys the translation is
interpolated linearly and the rotation by slerp; the first key is held before it and the last
after it; no keys means fixed.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Key:
    """One manipulator key: ``time`` s, ``translate`` (3,) m, ``quat`` (4,) unit [w, x, y, z]."""

    time: float
    translate: np.ndarray
    quat: np.ndarray


def euler_xyz_to_quat(deg: np.ndarray) -> np.ndarray:
    """XYZ Euler angles (3,) in degrees (extrinsic x, y, z) -> unit quaternion [w, x, y, z]."""
    hx, hy, hz = np.radians(deg) / 2.0
    qx = np.array([np.cos(hx), np.sin(hx), 0, 0])
    qy = np.array([np.cos(hy), 0, np.sin(hy), 0])
    qz = np.array([np.cos(hz), 0, 0, np.sin(hz)])
    return quat_mul(qz, quat_mul(qy, qx))  # R = Rz Ry Rx


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] -> (3,3) rotation matrix."""
    w, x, y, z = (float(c) for c in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Shortest-arc spherical interpolation of unit quaternions, ``s`` in [0, 1] (scalar
    arithmetic: it runs once per manipulator per step)."""
    a = [float(c) for c in q0]
    b = [float(c) for c in q1]
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    if d < 0:
        b, d = [-c for c in b], -d
    if d > 0.9995:  # nearly parallel: normalised lerp is exact to round-off here
        q = [ai + s * (bi - ai) for ai, bi in zip(a, b)]
        nq = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        return np.array([c / nq for c in q])
    th = math.acos(d)
    sa, sb, st = math.sin((1 - s) * th), math.sin(s * th), math.sin(th)
    return np.array([(sa * ai + sb * bi) / st for ai, bi in zip(a, b)])


def manipulator_pose(keys: list[Key], t: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3,3) and translation (3,) m of a keyed manipulator at time ``t`` s."""
    if not keys:
        return np.eye(3), np.zeros(3)
    if t <= keys[0].time:
        k = keys[0]
        return quat_to_matrix(k.quat), k.translate.copy()
    if t >= keys[-1].time:
        k = keys[-1]
        return quat_to_matrix(k.quat), k.translate.copy()
    i = bisect.bisect_right([k.time for k in keys], t) - 1
    a, b = keys[i], keys[i + 1]
    s = (t - a.time) / (b.time - a.time)
    return quat_to_matrix(slerp(a.quat, b.quat, s)), a.translate + s * (b.translate - a.translate)


def apply_pose(X0: np.ndarray, pivot: np.ndarray, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Positions (k,3) m of points that were at ``X0`` (k,3) m, moved by rotation ``R`` about
    ``pivot`` (3,) m and translation ``T`` (3,) m."""
    return pivot + T + (X0 - pivot) @ R.T
