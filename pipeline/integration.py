"""Integration with zero-velocity updates (ZUPT) and linear drift removal.

As in Madgwick's gait-tracking script: earth-frame acceleration minus gravity; velocity
by forward Euler, ``v[t] = v[t-1] + a[t] dt``, set to the stance reference in stance;
over every moving period ``[s, e)`` that ends in stance, the velocity error at its last
sample is spread linearly over the period, ``v[s+j] -= (j+1)/(e-s) * err``; position by
forward Euler of the corrected velocity, ``p[t] = p[t-1] + v[t] dt``, then multiplied by
the leg's scale.

The stance reference is zero (``"plain"``), or with ``"pivot"`` the velocity of a point
moving on an arc about the ankle, ``v = R (omega x r)`` with ``r`` the ankle-to-sensor
vector in the sensor frame (a shank sensor is never still in stance).

A moving period that runs to the end of the recording has no stance to close it: it is
left uncorrected and reported, so that strides in it are flagged ``edge``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .constants import GRAVITY_M_S2
from .params import DEFAULTS
from .quaternion import rotate
from .stance import runs

__all__ = ["earth_acceleration", "integrate", "pivot_velocity", "IntegrationResult"]


def earth_acceleration(q: np.ndarray, acc_m_s2: np.ndarray) -> np.ndarray:
    """Earth-frame acceleration with gravity removed, ``(n, 3)`` m/s^2."""
    a = rotate(q, acc_m_s2)
    a[:, 2] -= GRAVITY_M_S2
    return a


def yaw_rate(q: np.ndarray, gyr_rad_s: np.ndarray) -> np.ndarray:
    """Earth-frame vertical angular rate (heading rate), ``(n,)`` rad/s."""
    return _yaw_rate(np.ascontiguousarray(q), np.ascontiguousarray(gyr_rad_s))


@numba.njit(cache=True)
def _yaw_rate(q, g):
    n = g.shape[0]
    out = np.empty(n)
    for i in range(n):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        # third row of R(q) dotted with the body rate
        out[i] = (
            2.0 * (x * z - w * y) * g[i, 0]
            + 2.0 * (y * z + w * x) * g[i, 1]
            + (w * w - x * x - y * y + z * z) * g[i, 2]
        )
    return out


def pivot_velocity(q: np.ndarray, gyr_rad_s: np.ndarray, r_sensor_m: np.ndarray) -> np.ndarray:
    """Earth-frame velocity of the sensor rotating about a fixed pivot, ``R (omega x r)``."""
    return rotate(q, np.cross(gyr_rad_s, r_sensor_m))


class IntegrationResult(NamedTuple):
    velocity_m_s: np.ndarray
    """``(n, 3)`` drift-corrected earth-frame velocity."""
    position_m: np.ndarray
    """``(n, 3)`` earth-frame position (scaled), starting at 0."""
    open_end: int
    """First sample of a final moving period left without drift removal (``n`` if none)."""


@numba.njit(cache=True)
def _integrate(acc, stance, vref, dt):
    n = acc.shape[0]
    v = np.zeros((n, 3))
    for t in range(1, n):
        if stance[t]:
            v[t] = vref[t]
        else:
            for k in range(3):
                v[t, k] = v[t - 1, k] + acc[t, k] * dt
    if stance[0]:
        v[0] = vref[0]
    return v


@numba.njit(cache=True)
def _remove_drift(v, vref, starts, ends):
    for i in range(starts.shape[0]):
        s, e = starts[i], ends[i]
        length = e - s
        for k in range(3):
            err = v[e - 1, k] - vref[e, k]
            for j in range(length):
                v[s + j, k] -= (j + 1) * err / length


@numba.njit(cache=True)
def _cumulate(v, dt, scale):
    n = v.shape[0]
    p = np.empty((n, 3))
    acc0 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    p[0, 0] = p[0, 1] = p[0, 2] = 0.0
    for t in range(1, n):
        acc0 += v[t, 0] * dt
        acc1 += v[t, 1] * dt
        acc2 += v[t, 2] * dt
        p[t, 0] = acc0 * scale
        p[t, 1] = acc1 * scale
        p[t, 2] = acc2 * scale
    return p


def integrate(
    acc_earth_m_s2: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
    *,
    scale: float = DEFAULTS.scale,
    stance_velocity_m_s: np.ndarray | None = None,
) -> IntegrationResult:
    """ZUPT integration with linear drift removal.

    Parameters
    ----------
    acc_earth_m_s2:
        ``(n, 3)`` earth-frame acceleration, gravity removed.
    stance:
        ``(n,)`` bool stance mask.
    fs_hz:
        The rate used for dt.
    scale:
        Multiplies the positions.
    stance_velocity_m_s:
        ``(n, 3)`` velocity to hold in stance (zero when ``None``).
    """
    n = acc_earth_m_s2.shape[0]
    dt = 1.0 / fs_hz
    stance = np.ascontiguousarray(stance, dtype=np.bool_)
    vref = (
        np.zeros((n, 3))
        if stance_velocity_m_s is None
        else np.ascontiguousarray(stance_velocity_m_s, dtype=np.float64)
    )
    v = _integrate(np.ascontiguousarray(acc_earth_m_s2, dtype=np.float64), stance, vref, dt)
    moving = runs(~stance)
    closed = moving[moving[:, 1] < n] if moving.size else moving.reshape(0, 2)
    _remove_drift(v, vref, closed[:, 0].astype(np.int64), closed[:, 1].astype(np.int64))
    open_end = int(moving[-1, 0]) if moving.size and moving[-1, 1] == n else n
    p = _cumulate(v, dt, float(scale))
    return IntegrationResult(v, p, open_end)
