"""Twin of :mod:`pipeline.integration`: ZUPT integration with a soft reset and soft
linear drift removal.

With the soft stance weight ``w``:

- velocity before drift removal, ``u[t] = (1 - w_t)(u[t-1] + a_t dt) + w_t vref_t``;
- samples since the last stance, ``c[t] = (1 - w_t)(c[t-1] + 1)``;
- a backward scan carries the end-of-period values: the error ``E[t] = w_{t+1}(u[t] -
  vref_{t+1}) + (1 - w_{t+1}) E[t+1]`` and the period length ``L[t] = w_{t+1} c[t] +
  (1 - w_{t+1}) L[t+1]``, started open (``E = 0``, ``L = 1``) past the last sample;
- ``v[t] = u[t] - (1 - w_t) c[t] / L[t] E[t]``.

When every ``w`` is 0 or 1 this is the runtime's removal exactly: within a moving period
``[s, e)``, ``c = j + 1``, ``L = e - s`` and ``E = u[e-1] - vref[e]``; a final period
that no stance closes keeps ``E = 0`` (left uncorrected, as the runtime does).

:func:`integrate` is the stage as the runtime has it, on the earth-frame acceleration.
:func:`strapdown` is the stage the twin runs: the AHRS (:func:`calib.orientation.mahony`),
the removal of gravity, the stance velocity and the forward recurrences of ``u`` and
``c`` in one scan with its own JVP (it never stores the orientation or its tangents),
then the drift removal and the position; it equals
:func:`calib.orientation.estimate_orientation` followed by :func:`integrate`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
from jax.custom_derivatives import SymbolicZero

from pipeline.constants import GRAVITY_M_S2

from ._jax import SCAN_UNROLL, jnp, linear_recurrence
from .orientation import mahony_step

__all__ = [
    "IntegrationResult",
    "IntegrationInfo",
    "rotate",
    "earth_acceleration",
    "pivot_velocity",
    "integrate",
    "strapdown",
    "position_per_radius",
    "remove_drift",
    "position",
]


class IntegrationResult(NamedTuple):
    """As :class:`pipeline.integration.IntegrationResult`, without ``open_end``: a final
    moving period that no stance closes is left uncorrected by the soft removal itself
    (its flags are the runtime's, fixed with the structure)."""

    velocity_m_s: jnp.ndarray
    """``(N, 3)`` drift-corrected earth-frame velocity."""
    position_m: jnp.ndarray
    """``(N, 3)`` earth-frame position (scaled), starting at 0."""


class IntegrationInfo(NamedTuple):
    """Intermediate values of :func:`strapdown` that :func:`position_per_radius` reuses."""

    samples_since_stance: jnp.ndarray
    """``(N,)`` the soft count ``c`` (module docstring)."""
    stance_velocity_m_s: jnp.ndarray
    """``(N, 3)`` the velocity held in stance, ``vref`` (zero for the plain update)."""


_G = (0.0, 0.0, GRAVITY_M_S2)  # an array at each use: made on import it could be float32


def rotate(q, v):
    """Sensor-to-earth rotation of ``v`` (..., 3) by ``q`` (..., 4), as pipeline.quaternion."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * jnp.cross(u, v)
    return v + w * t + jnp.cross(u, t)


def earth_acceleration(q, acc_m_s2):
    """Earth-frame acceleration with gravity removed, ``(N, 3)`` m/s^2."""
    return rotate(q, acc_m_s2) - jnp.asarray(_G)


def pivot_velocity(q, gyr_rad_s, r_sensor_m):
    """Earth-frame velocity of the sensor rotating about a fixed pivot, ``R (omega x r)``."""
    return rotate(q, jnp.cross(gyr_rad_s, r_sensor_m))


def integrate(acc_earth_m_s2, stance, fs_hz, *, valid, scale, stance_velocity_m_s=None):
    """Soft ZUPT integration with linear drift removal.

    Parameters
    ----------
    acc_earth_m_s2:
        ``(N, 3)`` earth-frame acceleration, gravity removed.
    stance:
        ``(N,)`` soft stance weight in ``[0, 1]``.
    fs_hz:
        The rate used for dt.
    valid:
        ``(N,)`` bool, the leg's samples (not padding): past the last one the drift scan
        starts open.
    scale:
        Multiplies the positions.
    stance_velocity_m_s:
        ``(N, 3)`` velocity to hold in stance (zero when ``None``).
    """
    dt = 1.0 / fs_hz
    vref = jnp.zeros_like(acc_earth_m_s2) if stance_velocity_m_s is None else stance_velocity_m_s
    w = stance[:, None]
    a_in = acc_earth_m_s2.at[0].set(0.0)  # the runtime starts integrating at t = 1
    # u (3 components) and c share the recurrence coefficient: one scan for both
    uc = linear_recurrence(
        1.0 - stance,
        jnp.concatenate([(1.0 - w) * a_in * dt + w * vref, (1.0 - stance)[:, None]], axis=1),
    )
    v = remove_drift(uc[:, :3], uc[:, 3], stance, vref, valid)
    return IntegrationResult(v, position(v, dt, scale))


def remove_drift(u, c, weight, vref, valid):
    """The soft drift removal: velocity ``v`` from ``u`` and ``c`` (module docstring)."""
    # w_{t+1}, with "no stance" past the end of the valid samples
    w_next = jnp.concatenate([weight[1:], jnp.zeros(1)])
    valid_next = jnp.concatenate([valid[1:], jnp.zeros(1, dtype=bool)])
    w_next = jnp.where(valid_next, w_next, 0.0)
    vref_next = jnp.concatenate([vref[1:], jnp.zeros((1, 3))])
    beta = jnp.where(valid, 1.0 - w_next, 0.0)
    e_in = jnp.where(valid[:, None], w_next[:, None] * (u - vref_next), 0.0)
    l_in = jnp.where(valid, w_next * c, 1.0)
    # the end-of-period error (3) and length share the backward scan
    el = linear_recurrence(beta, jnp.concatenate([e_in, l_in[:, None]], axis=1), reverse=True)
    err, length = el[:, :3], el[:, 3]
    frac = (1.0 - weight) * c / jnp.maximum(length, 1e-12)
    return u - frac[:, None] * err


def position(v, dt, scale=1.0):
    """Rectangle rule from ``p[0] = 0``, times the scale, as the runtime."""
    return scale * dt * (jnp.cumsum(v, axis=0) - v[:1])


def _strapdown_step(carry, inp, dt, kp_stance, kp_motion, pivot_r):
    q, u, c = carry
    g, a, w, integrating = inp
    q = mahony_step(q, g, a, w * kp_stance + (1.0 - w) * kp_motion, dt)
    a_e = earth_acceleration(q, a) * integrating
    c = (1.0 - w) * (c + 1.0)
    if pivot_r is None:  # plain update: the stance velocity is zero (not stored)
        u = (1.0 - w) * (u + a_e * dt)
        return (q, u, c), (u, c)
    vref = pivot_velocity(q, g, pivot_r)
    u = (1.0 - w) * (u + a_e * dt) + w * vref
    return (q, u, c), (u, c, vref)


def _strapdown_scan(q0, gyr, acc, weight, dt, kp_stance, kp_motion, pivot_r):
    integrating = jnp.ones_like(weight).at[0].set(0.0)  # the runtime starts at t = 1
    carry = (q0, jnp.zeros(3), jnp.zeros((), weight.dtype))
    _, out = jax.lax.scan(
        lambda cr, x: _strapdown_step(cr, x, dt, kp_stance, kp_motion, pivot_r),
        carry,
        (gyr, acc, weight, integrating),
        unroll=SCAN_UNROLL,
    )
    return out


@jax.custom_jvp
def _strapdown(q0, gyr, acc, weight, dt, kp_stance, kp_motion, pivot_r):
    return _strapdown_scan(q0, gyr, acc, weight, dt, kp_stance, kp_motion, pivot_r)


def _strapdown_jvp(primals, tangents):
    # One scan carries the state and its tangent. The sensor data, the gains and the
    # pivot vector are constants of the fit; a tangent on them is refused, not dropped.
    q0, gyr, acc, weight, dt, kp_stance, kp_motion, pivot_r = primals
    dq0, *rest = tangents
    for name, t in zip(
        ("gyr", "acc", "kp_stance", "kp_motion", "pivot_r"), rest[:2] + rest[4:], strict=True
    ):
        if not (t is None or isinstance(t, SymbolicZero)):
            raise NotImplementedError(f"strapdown: no derivative with respect to {name}")
    dw, ddt = rest[2], rest[3]
    dq0 = jnp.zeros_like(q0) if isinstance(dq0, SymbolicZero) else dq0
    dw = jnp.zeros_like(weight) if isinstance(dw, SymbolicZero) else dw
    ddt = jnp.zeros_like(dt) if isinstance(ddt, SymbolicZero) else ddt
    integrating = jnp.ones_like(weight).at[0].set(0.0)

    def step(carry, inp):
        state, dstate = carry
        g, a, w, dwt, on = inp
        (state, out), (dstate, dout) = jax.jvp(
            lambda s_, w_, dt_: _strapdown_step(
                s_, (g, a, w_, on), dt_, kp_stance, kp_motion, pivot_r
            ),
            (state, w, dt),
            (dstate, dwt, ddt),
        )
        return (state, dstate), (out, dout)

    zero = (jnp.zeros(3), jnp.zeros((), weight.dtype))
    carry = ((q0,) + zero, (dq0,) + zero)
    _, (out, dout) = jax.lax.scan(
        step, carry, (gyr, acc, weight, dw, integrating), unroll=SCAN_UNROLL
    )
    return out, dout


_strapdown.defjvp(_strapdown_jvp, symbolic_zeros=True)


def strapdown(
    acc_m_s2,
    gyr_rad_s,
    fs_hz,
    stance,
    *,
    q_init,
    kp_stance,
    kp_motion,
    valid,
    scale,
    pivot_r_m=None,
):
    """Orientation and ZUPT integration in one scan: the twin's stage from the sensor
    frame to positions.

    Equal to :func:`calib.orientation.mahony`, :func:`earth_acceleration`,
    :func:`pivot_velocity` and :func:`integrate` run one after another (tested, with
    their derivatives), without storing the orientation and its tangents.

    Parameters
    ----------
    acc_m_s2, gyr_rad_s:
        ``(N, 3)`` sensor-frame specific force and bias-corrected angular rate.
    fs_hz:
        The rate used for every dt.
    stance:
        ``(N,)`` soft stance weight.
    q_init:
        ``(4,)`` the AHRS's start (:func:`calib.orientation.initial_orientation`).
    kp_stance, kp_motion:
        The AHRS's gains, blended by the weight.
    valid, scale:
        As :func:`integrate`.
    pivot_r_m:
        ``(3,)`` ankle-to-sensor vector (sensor frame) of the pivot-aware update, or
        ``None`` for the plain update.

    Returns
    -------
    IntegrationResult, IntegrationInfo
    """
    out = _strapdown(
        q_init, gyr_rad_s, acc_m_s2, stance, 1.0 / fs_hz, kp_stance, kp_motion, pivot_r_m
    )
    u, c, vref = out if pivot_r_m is not None else (*out, jnp.zeros_like(out[0]))
    v = remove_drift(u, c, stance, vref, valid)
    return (
        IntegrationResult(v, position(v, 1.0 / fs_hz, scale)),
        IntegrationInfo(c, vref),
    )


def position_per_radius(info: IntegrationInfo, stance, fs_hz, *, valid, scale, radius_m):
    """Derivative of :func:`strapdown`'s positions with respect to the pivot radius,
    ``(N, 3)`` m per m.

    The orientation and the stance weights do not depend on the radius, and the stance
    velocity is linear in it: the velocity, its drift removal and the position are affine
    in the radius, so their derivative is the same integration run on the stance
    velocity per metre of radius alone (no acceleration).
    """
    vref1 = info.stance_velocity_m_s / radius_m
    u1 = linear_recurrence(1.0 - stance, stance[:, None] * vref1)
    v1 = remove_drift(u1, info.samples_since_stance, stance, vref1, valid)
    return position(v1, 1.0 / fs_hz, scale)
