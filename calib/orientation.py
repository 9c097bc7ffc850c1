"""Twin of :mod:`pipeline.orientation`: the stance-gated Mahony AHRS as a ``lax.scan``,
with the gain blended by the soft stance weight, ``kp_t = w_t kp_stance + (1 - w_t)
kp_motion`` (the runtime's switch when ``w`` is 0 or 1)."""

from __future__ import annotations

import jax

from ._jax import jnp

__all__ = ["mahony_update", "initial_quaternion", "mahony", "gyro_bias"]


def mahony_update(q, gyr, acc, kp, dt):
    """One step of the runtime's ``_mahony_step`` (same algebra, same order)."""
    w, x, y, z = q
    an = jnp.sqrt(jnp.sum(acc * acc))
    safe = jnp.where(an > 0.0, an, 1.0)
    ax, ay, az = acc / safe
    vx = 2.0 * (x * z - w * y)
    vy = 2.0 * (y * z + w * x)
    vz = w * w - x * x - y * y + z * z
    on = jnp.where(an > 0.0, kp, 0.0)
    gx = gyr[0] + on * (ay * vz - az * vy)
    gy = gyr[1] + on * (az * vx - ax * vz)
    gz = gyr[2] + on * (ax * vy - ay * vx)
    dw = 0.5 * (-x * gx - y * gy - z * gz)
    dx = 0.5 * (w * gx + y * gz - z * gy)
    dy = 0.5 * (w * gy - x * gz + z * gx)
    dz = 0.5 * (w * gz + x * gy - y * gx)
    qn = jnp.stack([w + dw * dt, x + dx * dt, y + dy * dt, z + dz * dt])
    return qn / jnp.sqrt(jnp.sum(qn * qn))


def initial_quaternion(q_build, dq_dfs, fs_build_hz, fs_hz):
    """The runtime's converged start (:func:`pipeline.orientation.initial_quaternion`),
    expanded to first order about the rate the structure was built at (see
    :func:`calib.layout.build_leg`): exact there, within 2e-6 rad for a 1 % change."""
    q = q_build + dq_dfs * (fs_hz - fs_build_hz)
    return q / jnp.sqrt(jnp.sum(q * q))


def mahony(acc, gyr, fs_hz, weight, *, q_init, kp_stance, kp_motion):
    """``(N, 4)`` quaternions from ``q_init``; ``gyr`` bias-corrected, ``weight`` the soft
    stance weight."""
    dt = 1.0 / fs_hz
    q0 = q_init

    def step(q, inp):
        g, a, w = inp
        q = mahony_update(q, g, a, w * kp_stance + (1.0 - w) * kp_motion, dt)
        return q, q

    _, qs = jax.lax.scan(step, q0, (gyr, acc, weight), unroll=8)
    return qs


def gyro_bias(gyr, init_mask):
    """Mean rate over the initial rest (``init_mask`` 1 there, 0 elsewhere)."""
    return jnp.sum(gyr * init_mask[:, None], axis=0) / jnp.sum(init_mask)
