"""Quaternions in gaitcal's one convention (see :mod:`pipeline.constants`).

Scalar first ``[w, x, y, z]``; ``q`` rotates sensor-frame vectors into the earth frame.
All functions broadcast over leading axes.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["multiply", "conjugate", "rotate", "to_scipy", "from_scipy", "shortest_arc"]


def multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q``; shapes ``(..., 4)``."""
    pw, px, py, pz = np.moveaxis(np.asarray(p, dtype=np.float64), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


@numba.njit(cache=True, inline="always")
def rotate1(w, x, y, z, vx, vy, vz):
    """One vector ``(vx, vy, vz)`` rotated by the unit quaternion ``(w, x, y, z)``:
    ``v + w t + u x t`` with ``t = 2 u x v`` (compiled code's scalar form of
    :func:`rotate`)."""
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


@numba.njit(cache=True)
def _rotate_rows(q, v):
    n = v.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        a, b, c = rotate1(q[i, 0], q[i, 1], q[i, 2], q[i, 3], v[i, 0], v[i, 1], v[i, 2])
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c
    return out


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate sensor-frame vectors ``v`` (..., 3) into the earth frame: ``q v q*``."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if q.ndim == 2 and v.ndim == 2 and q.shape[0] == v.shape[0] and q.shape[0] > 64:
        return _rotate_rows(np.ascontiguousarray(q), np.ascontiguousarray(v))
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def to_scipy(q: np.ndarray) -> np.ndarray:
    """``[w, x, y, z]`` -> scipy's scalar-last ``[x, y, z, w]``."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def from_scipy(q_xyzw: np.ndarray) -> np.ndarray:
    q = np.asarray(q_xyzw, dtype=np.float64)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unit quaternion of the smallest rotation taking direction ``a`` onto ``b`` (3-vectors)."""
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    c = np.cross(a, b)
    d = float(np.dot(a, b))
    if d < -1.0 + 1e-12:  # opposite: rotate pi about any axis orthogonal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    q = np.array([1.0 + d, *c])
    return q / np.linalg.norm(q)
