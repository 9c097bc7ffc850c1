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

:func:`integrate` is the stage as the runtime has it. :func:`strapdown` runs the AHRS,
the removal of gravity and the forward recurrences of ``u`` and ``c`` in one scan (what
the twin evaluates: it never stores the orientation), and :func:`remove_drift` finishes.
"""

from __future__ import annotations

import jax
from jax.custom_derivatives import SymbolicZero

from pipeline.constants import GRAVITY_M_S2

from ._jax import jnp, linear_recurrence
from .orientation import mahony_update

__all__ = [
    "rotate",
    "earth_acceleration",
    "pivot_velocity",
    "integrate",
    "strapdown",
    "remove_drift",
    "position",
]

_G = (0.0, 0.0, GRAVITY_M_S2)  # an array at each use: made on import it could be float32


def rotate(q, v):
    """Sensor-to-earth rotation of ``v`` (..., 3) by ``q`` (..., 4), as pipeline.quaternion."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * jnp.cross(u, v)
    return v + w * t + jnp.cross(u, t)


def earth_acceleration(q, acc):
    return rotate(q, acc) - jnp.asarray(_G)


def pivot_velocity(q, gyr, r_sensor_m):
    return rotate(q, jnp.cross(gyr, r_sensor_m))


def integrate(acc_earth, weight, fs_hz, valid, *, scale=1.0, stance_velocity=None):
    """Soft ZUPT integration; returns ``(velocity, position)``, each ``(N, 3)``.

    ``valid`` masks padding: past the last valid sample the drift scan starts open.
    """
    dt = 1.0 / fs_hz
    vref = jnp.zeros_like(acc_earth) if stance_velocity is None else stance_velocity
    w = weight[:, None]
    a_in = acc_earth.at[0].set(0.0)  # the runtime starts integrating at t = 1
    # u (3 components) and c share the recurrence coefficient: one scan for both
    uc = linear_recurrence(
        1.0 - weight,
        jnp.concatenate([(1.0 - w) * a_in * dt + w * vref, (1.0 - weight)[:, None]], axis=1),
    )
    v = remove_drift(uc[:, :3], uc[:, 3], weight, vref, valid)
    return v, position(v, dt, scale)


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
    q = mahony_update(q, g, a, w * kp_stance + (1.0 - w) * kp_motion, dt)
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
        unroll=8,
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
    _, (out, dout) = jax.lax.scan(step, carry, (gyr, acc, weight, dw, integrating), unroll=8)
    return out, dout


_strapdown.defjvp(_strapdown_jvp, symbolic_zeros=True)


def strapdown(q0, gyr, acc, weight, fs_hz, *, kp_stance, kp_motion, pivot_r=None):
    """The AHRS from ``q0`` (``gyr`` bias-corrected) and the forward velocity recurrence
    in one scan; returns ``(u, c, vref)`` for :func:`remove_drift`.

    Equal to :func:`calib.orientation.mahony`, :func:`earth_acceleration`,
    :func:`pivot_velocity` and the first recurrence of :func:`integrate` run one after
    another (tested), without storing the orientation and its tangents.
    """
    out = _strapdown(q0, gyr, acc, weight, 1.0 / fs_hz, kp_stance, kp_motion, pivot_r)
    return out if pivot_r is not None else (*out, jnp.zeros_like(out[0]))
