"""Orientation: the seed's stance-gated Mahony-type IMU AHRS, or VQF.

``"mahony"`` is the IMU-only filter of Madgwick's gait-tracking script (x-io's ``AHRS``
class, after Mahony et al. 2008) as the seed used it: 2000 updates from the identity
with gain ``kp_init`` (1) on the mean accelerometer of the initial rest and zero rate;
then per sample a proportional correction of gain ``kp_stance`` (0.5) in stance and
``kp_motion`` (0) in motion, first-order (Euler) quaternion integration and
renormalisation.

Bias and initial rest (gaitcal's, not the script's)
---------------------------------------------------
The script took the gyroscope bias and the initial attitude from the first stance run,
which is decided by the acceleration magnitude alone: on a recording that opens with the
wearer shifting weight, or walking, that run is motion (a real foot recording's first
stance run had a rate SD of 7 deg/s and gave a bias 4.6 deg/s off the one at its final
rest; with ``kp_stance`` 0.5 such a bias holds the attitude about 9 degrees off in every
stance, and one foot read 11 % short). Here both come from samples that are really
still (:func:`pipeline.stance.detect_still`, gyroscope and accelerometer):

- the bias is the mean rate over *every* still sample given (:func:`gyro_bias`); where
  nothing is still it is not estimated (0), and the caller warns;
- the initial rest is the first still run (at most ``init_rest_max_s``), or, where
  nothing is still, the first stance run as in the script (:func:`initial_rest`);
- the AHRS's start is the converged attitude of that rest carried back to the first
  sample by the bias-corrected rate (:func:`start_quaternion`): when the rest is not at
  the start of the recording, the opening is integrated backwards from it instead of
  being given the rest's attitude. On a recording that starts still this is the
  script's start exactly.

``"vqf"`` is the Versatile Quaternion-based Filter (Laidig and Seel, Information Fusion
2023) in its 6D form, from the ``vqf`` package, with its own rest detection and gyroscope
bias estimation (on a rate from which the still bias is already removed). Its heading is
arbitrary, like the Mahony filter's.

Quaternions follow :mod:`pipeline.constants`: scalar first, sensor to earth.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .errors import InputError
from .params import DEFAULTS
from .stance import detect_still, runs

__all__ = [
    "gyro_bias",
    "initial_rest",
    "initial_quaternion",
    "start_quaternion",
    "mahony",
    "estimate_orientation",
    "run_attitudes",
    "OrientationInfo",
]


class OrientationInfo(NamedTuple):
    gyr_bias_rad_s: np.ndarray
    """``(3,)`` bias subtracted from the angular rate (zeros where nothing was still)."""
    init_rest: tuple[int, int]
    """Samples ``[start, end)`` of the initial rest, used for the initial convergence."""
    q_start: np.ndarray
    """``(4,)`` the AHRS's start (the attitude before the first sample)."""


def gyro_bias(gyr_rad_s: np.ndarray, still: np.ndarray) -> np.ndarray:
    """Mean rate over the still samples, ``(3,)``; zeros where none is still (not
    estimated: the caller says so)."""
    k = int(np.count_nonzero(still))
    if k == 0:
        return np.zeros(3)
    return gyr_rad_s[still].mean(axis=0)


def initial_rest(
    stance: np.ndarray,
    fs_hz: float,
    max_s: float = DEFAULTS.init_rest_max_s,
    still: np.ndarray | None = None,
) -> tuple[int, int]:
    """``[start, end)`` of the first still run (``still``), at most ``max_s`` long; where
    none is still (or ``still`` is None), of the first stance run.

    Raises
    ------
    InputError
        When nothing is still and no stance is detected at all (orientation cannot be
        initialised).
    """
    r = runs(still) if still is not None else np.zeros((0, 2), dtype=np.int64)
    if r.shape[0] == 0:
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
def _rate_back(q0, gyr, dt):
    """The attitude before sample 0, from ``q0`` before sample ``len(gyr)``: the rate
    integrated backwards (the Euler step with the rate negated, no correction)."""
    w, x, y, z = q0[0], q0[1], q0[2], q0[3]
    for t in range(gyr.shape[0] - 1, -1, -1):
        w, x, y, z = _mahony_step(
            w, x, y, z, -gyr[t, 0], -gyr[t, 1], -gyr[t, 2], 0.0, 0.0, 0.0, 0.0, dt
        )
    return w, x, y, z


@numba.njit(cache=True)
def _run_attitudes(gyr, start, dt):
    """``(n, 4)`` attitude of each sample relative to the last sample where ``start`` is
    True (the rate integrated forwards from the identity there, no correction): rotating
    a vector of sample ``k``'s frame by it gives it in that start sample's frame."""
    n = gyr.shape[0]
    out = np.empty((n, 4))
    w, x, y, z = 1.0, 0.0, 0.0, 0.0
    for t in range(n):
        if start[t]:
            w, x, y, z = 1.0, 0.0, 0.0, 0.0
        out[t, 0] = w
        out[t, 1] = x
        out[t, 2] = y
        out[t, 3] = z
        w, x, y, z = _mahony_step(
            w, x, y, z, gyr[t, 0], gyr[t, 1], gyr[t, 2], 0.0, 0.0, 0.0, 0.0, dt
        )
    return out


@numba.njit(cache=True)
def _mahony_run(gyr, acc, stance, dt, kp_stance, kp_motion, q0):
    n = gyr.shape[0]
    out = np.empty((n, 4))
    w, x, y, z = q0[0], q0[1], q0[2], q0[3]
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


def run_attitudes(gyr_rad_s: np.ndarray, start: np.ndarray, fs_hz: float) -> np.ndarray:
    """``(n, 4)`` scalar-first attitude of each sample relative to the last sample where
    ``start`` is True, from the rate alone (identity at each start, then the Euler step of
    :func:`mahony` without correction): :func:`pipeline.quaternion.rotate` with it takes a
    vector of sample ``k``'s frame into that start sample's frame. Before the first start
    the reference is sample 0."""
    return _run_attitudes(
        np.ascontiguousarray(gyr_rad_s, dtype=np.float64),
        np.ascontiguousarray(start, dtype=np.bool_),
        1.0 / fs_hz,
    )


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


def start_quaternion(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    init_rest: tuple[int, int],
    *,
    kp_init: float = DEFAULTS.kp_init,
    init_iterations: int = DEFAULTS.init_iterations,
) -> np.ndarray:
    """The AHRS's start, ``(4,)``: converged on the mean acceleration of ``init_rest``
    (:func:`initial_quaternion`), then carried back from the rest's first sample to
    before sample 0 by ``gyr_rad_s`` (bias-corrected). A rest at sample 0 is the
    script's start."""
    s, e = init_rest
    q = initial_quaternion(
        acc_m_s2[s:e].mean(axis=0), fs_hz, kp_init=kp_init, init_iterations=init_iterations
    )
    if s == 0:
        return q
    return np.array(
        _rate_back(q, np.ascontiguousarray(gyr_rad_s[:s], dtype=np.float64), 1.0 / fs_hz)
    )


def mahony(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    stance: np.ndarray,
    *,
    init_acc_m_s2: np.ndarray | None = None,
    q_init: np.ndarray | None = None,
    kp_init: float = DEFAULTS.kp_init,
    kp_stance: float = DEFAULTS.kp_stance,
    kp_motion: float = DEFAULTS.kp_motion,
    init_iterations: int = DEFAULTS.init_iterations,
) -> np.ndarray:
    """Stance-gated Mahony AHRS; returns ``(n, 4)`` quaternions (sensor to earth).

    ``gyr_rad_s`` should already be bias-corrected. The start is ``q_init``, or the
    convergence on ``init_acc_m_s2`` (:func:`initial_quaternion`); give one of them.
    """
    if (q_init is None) == (init_acc_m_s2 is None):
        raise ValueError("give exactly one of init_acc_m_s2 and q_init")
    if q_init is None:
        q_init = initial_quaternion(
            init_acc_m_s2, fs_hz, kp_init=kp_init, init_iterations=init_iterations
        )
    return _mahony_run(
        np.ascontiguousarray(gyr_rad_s, dtype=np.float64),
        np.ascontiguousarray(acc_m_s2, dtype=np.float64),
        np.ascontiguousarray(stance, dtype=np.bool_),
        1.0 / fs_hz,
        float(kp_stance),
        float(kp_motion),
        np.ascontiguousarray(q_init, dtype=np.float64),
    )


def estimate_orientation(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    stance: np.ndarray,
    *,
    still: np.ndarray | None = None,
    gyr_bias_rad_s: np.ndarray | None = None,
    method: str = DEFAULTS.ahrs,
    kp_init: float = DEFAULTS.kp_init,
    kp_stance: float = DEFAULTS.kp_stance,
    kp_motion: float = DEFAULTS.kp_motion,
    init_iterations: int = DEFAULTS.init_iterations,
    init_rest_max_s: float = DEFAULTS.init_rest_max_s,
) -> tuple[np.ndarray, OrientationInfo]:
    """Orientation of every sample, ``(n, 4)``, and diagnostics.

    Parameters
    ----------
    still:
        ``(n,)`` bool, the samples that are really still
        (:func:`pipeline.stance.detect_still`; computed with the default settings when
        None). The bias is their mean rate, the initial rest their first run.
    gyr_bias_rad_s:
        ``(3,)``: use this bias instead of the still samples' (a bout with no still
        sample of its own takes its recording's).
    """
    if still is None:
        still = detect_still(acc_m_s2, gyr_rad_s, fs_hz)
    bias = gyro_bias(gyr_rad_s, still) if gyr_bias_rad_s is None else gyr_bias_rad_s
    bias = np.asarray(bias, dtype=np.float64)
    rest = initial_rest(stance, fs_hz, init_rest_max_s, still)
    gyr_c = gyr_rad_s - bias
    q0 = start_quaternion(
        acc_m_s2, gyr_c, fs_hz, rest, kp_init=kp_init, init_iterations=init_iterations
    )
    if method == "mahony":
        q = mahony(
            acc_m_s2,
            gyr_c,
            fs_hz,
            stance,
            q_init=q0,
            kp_stance=kp_stance,
            kp_motion=kp_motion,
        )
    elif method == "vqf":
        from vqf import offlineVQF

        res = offlineVQF(
            np.ascontiguousarray(gyr_c),
            np.ascontiguousarray(acc_m_s2),
            None,
            1.0 / fs_hz,
        )
        q = np.ascontiguousarray(res["quat6D"], dtype=np.float64)
    else:
        raise InputError(f"unknown AHRS {method!r}; choose 'mahony' or 'vqf'")
    return q, OrientationInfo(bias, rest, q0)
