"""Twin of :mod:`pipeline.orientation`: the stance-gated Mahony AHRS as a ``lax.scan``,
with the gain blended by the soft stance weight, ``kp_t = w_t kp_stance + (1 - w_t)
kp_motion`` (the runtime's switch when ``w`` is 0 or 1).

The still samples (:func:`pipeline.stance.detect_still`: the gyroscope bias is their mean
rate), the initial rest (their first run, else the first stance run, at most
``init_rest_max_s``) and the AHRS's start (converged on that rest and carried back to
the first sample, :func:`pipeline.orientation.start_quaternion`) are fixed when the
structure is built (:func:`calib.layout.build_leg`); the start follows the rate to first
order.
Quaternions follow :mod:`pipeline.constants`: scalar first, sensor to earth.
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from ._jax import SCAN_UNROLL, jnp

__all__ = [
    "InitialRest",
    "OrientationInfo",
    "mahony_step",
    "initial_quaternion",
    "gyro_bias",
    "mahony",
    "initial_orientation",
    "estimate_orientation",
]


class InitialRest(NamedTuple):
    """What the runtime decides about the initial rest, fixed when the structure is built
    (:func:`calib.layout.build_leg`)."""

    mask: jnp.ndarray
    """``(N,)`` float, 1 on the initial rest (:func:`pipeline.orientation.initial_rest`)."""
    still: jnp.ndarray
    """``(N,)`` float, 1 on the still samples whose mean rate is the gyroscope bias
    (:func:`pipeline.stance.detect_still`); all 0 where none is (bias 0)."""
    q_build: jnp.ndarray
    """``(4,)`` the AHRS's start at ``fs_build_hz`` (the runtime's own
    :func:`pipeline.orientation.start_quaternion`)."""
    dq_dfs_per_hz: jnp.ndarray
    """``(4,)`` its derivative with respect to the rate, per Hz."""
    fs_build_hz: jnp.ndarray
    """Scalar: the rate the structure was built at."""


class OrientationInfo(NamedTuple):
    """Diagnostics of the orientation (outputs apart from the quaternions)."""

    gyr_bias_rad_s: jnp.ndarray
    """``(3,)`` bias subtracted from the angular rate."""
    q_init: jnp.ndarray
    """``(4,)`` the AHRS's start (after the initial convergence) at the rate used."""


def mahony_step(q, gyr_rad_s, acc_m_s2, kp, dt_s):
    """One update of the runtime's ``_mahony_step`` (same algebra, same order)."""
    w, x, y, z = q
    an = jnp.sqrt(jnp.sum(acc_m_s2 * acc_m_s2))
    safe = jnp.where(an > 0.0, an, 1.0)
    ax, ay, az = acc_m_s2 / safe
    vx = 2.0 * (x * z - w * y)
    vy = 2.0 * (y * z + w * x)
    vz = w * w - x * x - y * y + z * z
    on = jnp.where(an > 0.0, kp, 0.0)
    gx = gyr_rad_s[0] + on * (ay * vz - az * vy)
    gy = gyr_rad_s[1] + on * (az * vx - ax * vz)
    gz = gyr_rad_s[2] + on * (ax * vy - ay * vx)
    dw = 0.5 * (-x * gx - y * gy - z * gz)
    dx = 0.5 * (w * gx + y * gz - z * gy)
    dy = 0.5 * (w * gy - x * gz + z * gx)
    dz = 0.5 * (w * gz + x * gy - y * gx)
    qn = jnp.stack([w + dw * dt_s, x + dx * dt_s, y + dy * dt_s, z + dz * dt_s])
    return qn / jnp.sqrt(jnp.sum(qn * qn))


def initial_quaternion(q_build, dq_dfs_per_hz, fs_build_hz, fs_hz):
    """The runtime's converged start (:func:`pipeline.orientation.initial_quaternion`),
    expanded to first order about the rate the structure was built at (see
    :func:`calib.layout.build_leg`): exact there, within 2e-6 rad for a 1 % change."""
    q = q_build + dq_dfs_per_hz * (fs_hz - fs_build_hz)
    return q / jnp.sqrt(jnp.sum(q * q))


def gyro_bias(gyr_rad_s, still):
    """Mean rate over the still samples (``still`` 1 there, 0 elsewhere), ``(3,)``; zeros
    where none is still (as :func:`pipeline.orientation.gyro_bias`)."""
    k = jnp.sum(still)
    return jnp.sum(gyr_rad_s * still[:, None], axis=0) / jnp.maximum(k, 1.0)


def mahony(acc_m_s2, gyr_rad_s, fs_hz, stance, *, q_init, kp_stance, kp_motion):
    """Soft stance-gated Mahony AHRS; returns ``(N, 4)`` quaternions (sensor to earth).

    ``gyr_rad_s`` should already be bias-corrected; ``stance`` is the soft weight
    ``(N,)``; ``q_init`` the start (the runtime's ``init_acc_m_s2``, ``kp_init`` and
    ``init_iterations`` made it, :func:`initial_quaternion`).
    """
    dt = 1.0 / fs_hz

    def step(q, inp):
        g, a, w = inp
        q = mahony_step(q, g, a, w * kp_stance + (1.0 - w) * kp_motion, dt)
        return q, q

    _, qs = jax.lax.scan(step, q_init, (gyr_rad_s, acc_m_s2, stance), unroll=SCAN_UNROLL)
    return qs


def initial_orientation(gyr_rad_s, fs_hz, *, init: InitialRest) -> OrientationInfo:
    """The gyroscope bias and the AHRS's start at ``fs_hz``, from the still samples and
    the initial rest fixed at build time; what :func:`estimate_orientation` starts
    from."""
    return OrientationInfo(
        gyro_bias(gyr_rad_s, init.still),
        initial_quaternion(init.q_build, init.dq_dfs_per_hz, init.fs_build_hz, fs_hz),
    )


def estimate_orientation(
    acc_m_s2,
    gyr_rad_s,
    fs_hz,
    stance,
    *,
    init: InitialRest,
    kp_stance,
    kp_motion,
):
    """Orientation of every sample, ``(N, 4)``, and diagnostics; the twin of
    :func:`pipeline.orientation.estimate_orientation` (``"mahony"``) with the soft
    stance weight ``stance`` and the initial rest of the build."""
    info = initial_orientation(gyr_rad_s, fs_hz, init=init)
    q = mahony(
        acc_m_s2,
        gyr_rad_s - info.gyr_bias_rad_s,
        fs_hz,
        stance,
        q_init=info.q_init,
        kp_stance=kp_stance,
        kp_motion=kp_motion,
    )
    return q, info
