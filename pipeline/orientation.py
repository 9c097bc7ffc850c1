"""Orientation: the seed's stance-gated Mahony-type IMU AHRS, or VQF.

``"mahony"`` is the IMU-only filter of Madgwick's gait-tracking script (x-io's ``AHRS``
class, after Mahony et al. 2008) as the seed used it: starting from the identity, 2000
updates with gain ``kp_init`` (1) on the mean accelerometer of the first rest and zero
rate; then per sample a proportional correction of gain ``kp_stance`` (0.5) in stance and
``kp_motion`` (0) in motion, first-order (Euler) quaternion integration and
renormalisation. The gyroscope bias is the mean rate over the first rest.

``"vqf"`` is the Versatile Quaternion-based Filter (Laidig and Seel, Information Fusion
2023) in its 6D form, from the ``vqf`` package, with its own rest detection and gyroscope
bias estimation. Its heading is arbitrary, like the Mahony filter's.

Quaternions follow :mod:`pipeline.constants`: scalar first, sensor to earth.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .errors import InputError
from .params import DEFAULTS
from .stance import runs

__all__ = [
    "initial_rest",
    "initial_quaternion",
    "mahony",
    "estimate_orientation",
    "OrientationInfo",
]


class OrientationInfo(NamedTuple):
    gyr_bias_rad_s: np.ndarray
    """``(3,)`` bias subtracted from the angular rate."""
    init_rest: tuple[int, int]
    """Samples ``[start, end)`` of the first rest, used for the initial convergence."""


def initial_rest(
    stance: np.ndarray, fs_hz: float, max_s: float = DEFAULTS.init_rest_max_s
) -> tuple[int, int]:
    """``[start, end)`` of the first stance run, at most ``max_s`` long.

    Raises
    ------
    InputError
        When no stance is detected at all (orientation cannot be initialised).
    """
    r = runs(stance)
    if r.shape[0] == 0:
        raise InputError(
            "no stance detected in the recording; check the stationary threshold "
            "(stationary_threshold_m_s2) and that the sensor rests at some point"
        )
    start, end = int(r[0, 0]), int(r[0, 1])
    return start, min(end, start + max(1, int(round(max_s * fs_hz))))


@numba.njit(cache=True, inline="always")
def _mahony_step(w, x, y, z, gx, gy, gz, ax, ay, az, kp, dt):
    """One update of x-io's ``AHRS.UpdateIMU`` (Mahony), in gaitcal's convention."""
    an = np.sqrt(ax * ax + ay * ay + az * az)
    if an > 0.0 and kp != 0.0:
        ax, ay, az = ax / an, ay / an, az / an
        # earth "up" in the sensor frame: third row of R(q)
        vx = 2.0 * (x * z - w * y)
        vy = 2.0 * (y * z + w * x)
        vz = w * w - x * x - y * y + z * z
        # a_hat x v: the rotation rate that turns the estimate towards the measurement
        gx += kp * (ay * vz - az * vy)
        gy += kp * (az * vx - ax * vz)
        gz += kp * (ax * vy - ay * vx)
    # q_dot = 0.5 q * (0, g), first-order integration, renormalised
    dw = 0.5 * (-x * gx - y * gy - z * gz)
    dx = 0.5 * (w * gx + y * gz - z * gy)
    dy = 0.5 * (w * gy - x * gz + z * gx)
    dz = 0.5 * (w * gz + x * gy - y * gx)
    w += dw * dt
    x += dx * dt
    y += dy * dt
    z += dz * dt
    nq = np.sqrt(w * w + x * x + y * y + z * z)
    return w / nq, x / nq, y / nq, z / nq


@numba.njit(cache=True)
def _mahony_init(init_acc, dt, kp_init, init_iterations):
    w, x, y, z = 1.0, 0.0, 0.0, 0.0
    ia0, ia1, ia2 = init_acc[0], init_acc[1], init_acc[2]
    for _ in range(init_iterations):
        w, x, y, z = _mahony_step(w, x, y, z, 0.0, 0.0, 0.0, ia0, ia1, ia2, kp_init, dt)
    return w, x, y, z


@numba.njit(cache=True)
def _mahony_run(gyr, acc, stance, dt, kp_init, kp_stance, kp_motion, init_acc, init_iterations):
    n = gyr.shape[0]
    out = np.empty((n, 4))
    w, x, y, z = _mahony_init(init_acc, dt, kp_init, init_iterations)
    for t in range(n):
        kp = kp_stance if stance[t] else kp_motion
        w, x, y, z = _mahony_step(
            w, x, y, z, gyr[t, 0], gyr[t, 1], gyr[t, 2], acc[t, 0], acc[t, 1], acc[t, 2], kp, dt
        )
        out[t, 0] = w
        out[t, 1] = x
        out[t, 2] = y
        out[t, 3] = z
    return out


def initial_quaternion(
    init_acc_m_s2: np.ndarray,
    fs_hz: float,
    *,
    kp_init: float = DEFAULTS.kp_init,
    init_iterations: int = DEFAULTS.init_iterations,
) -> np.ndarray:
    """The orientation :func:`mahony` starts from: ``init_iterations`` updates from the
    identity with gain ``kp_init`` on ``init_acc_m_s2`` and zero rate, ``(4,)``."""
    return np.array(
        _mahony_init(
            np.ascontiguousarray(init_acc_m_s2, dtype=np.float64),
            1.0 / fs_hz,
            float(kp_init),
            int(init_iterations),
        )
    )


def mahony(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    stance: np.ndarray,
    *,
    init_acc_m_s2: np.ndarray,
    kp_init: float = DEFAULTS.kp_init,
    kp_stance: float = DEFAULTS.kp_stance,
    kp_motion: float = DEFAULTS.kp_motion,
    init_iterations: int = DEFAULTS.init_iterations,
) -> np.ndarray:
    """Stance-gated Mahony AHRS; returns ``(n, 4)`` quaternions (sensor to earth).

    ``gyr_rad_s`` should already be bias-corrected.
    """
    return _mahony_run(
        np.ascontiguousarray(gyr_rad_s, dtype=np.float64),
        np.ascontiguousarray(acc_m_s2, dtype=np.float64),
        np.ascontiguousarray(stance, dtype=np.bool_),
        1.0 / fs_hz,
        float(kp_init),
        float(kp_stance),
        float(kp_motion),
        np.ascontiguousarray(init_acc_m_s2, dtype=np.float64),
        int(init_iterations),
    )


def estimate_orientation(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    stance: np.ndarray,
    *,
    method: str = DEFAULTS.ahrs,
    kp_init: float = DEFAULTS.kp_init,
    kp_stance: float = DEFAULTS.kp_stance,
    kp_motion: float = DEFAULTS.kp_motion,
    init_iterations: int = DEFAULTS.init_iterations,
    init_rest_max_s: float = DEFAULTS.init_rest_max_s,
) -> tuple[np.ndarray, OrientationInfo]:
    """Orientation of every sample, ``(n, 4)``, and diagnostics."""
    start, end = initial_rest(stance, fs_hz, init_rest_max_s)
    bias = gyr_rad_s[start:end].mean(axis=0)
    if method == "mahony":
        q = mahony(
            acc_m_s2,
            gyr_rad_s - bias,
            fs_hz,
            stance,
            init_acc_m_s2=acc_m_s2[start:end].mean(axis=0),
            kp_init=kp_init,
            kp_stance=kp_stance,
            kp_motion=kp_motion,
            init_iterations=init_iterations,
        )
    elif method == "vqf":
        from vqf import offlineVQF

        res = offlineVQF(
            np.ascontiguousarray(gyr_rad_s - bias),
            np.ascontiguousarray(acc_m_s2),
            None,
            1.0 / fs_hz,
        )
        q = np.ascontiguousarray(res["quat6D"], dtype=np.float64)
    else:
        raise InputError(f"unknown AHRS {method!r}; choose 'mahony' or 'vqf'")
    return q, OrientationInfo(bias, (start, end))
