"""The differentiable twin of one leg and of a batch of legs.

``leg_forward`` chains the stages of :mod:`calib` exactly as :func:`pipeline.process.
process_leg` chains those of :mod:`pipeline`, with the stance decision made soft at
``temperature_m_s2``. ``batch_forward`` ``vmap``-s it over legs stacked by
:func:`calib.layout.stack_legs`; fitted values are per-leg arrays ``(threshold, fs, scale)``, or
``(threshold, fs, scale, pivot_radius)`` where the pivot-aware update's radius is fitted too,
so a new value never recompiles.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax

from pipeline.params import LegParams

from . import integration, orientation, stance, strides
from ._jax import jnp, linear_recurrence
from .layout import LegData, pad_length

__all__ = ["TwinSettings", "settings_from", "leg_forward", "batch_forward", "LegOutputs"]


class TwinSettings(NamedTuple):
    """The runtime settings that are not fitted (static: they shape the computation).

    ``kp_init`` and ``init_iterations`` shape the AHRS's start, which
    :func:`calib.layout.build_leg` computes with the runtime's loop.
    """

    hp_cutoff_hz: float = 0.001
    lp_cutoff_hz: float = 5.0
    edge_pad: int = 3
    kp_init: float = 1.0
    kp_stance: float = 0.5
    kp_motion: float = 0.0
    init_iterations: int = 2000
    pivot: bool = False
    rest: bool = True


def settings_from(p: LegParams) -> TwinSettings:
    if p.ahrs != "mahony":
        raise ValueError("the twin implements the 'mahony' AHRS only")
    return TwinSettings(
        p.hp_cutoff_hz,
        p.lp_cutoff_hz,
        pad_length(p.filter_edge),
        p.kp_init,
        p.kp_stance,
        p.kp_motion,
        p.init_iterations,
        p.zupt == "pivot",
        p.filter_edge == "rest",
    )


class LegOutputs(NamedTuple):
    strides: strides.StrideOutputs
    weight: jnp.ndarray  # (N,) soft stance weight
    position_m: jnp.ndarray  # (N, 3)


def _pivot(data: LegData, radius, settings: TwinSettings):
    """The ankle-to-sensor vector at ``radius`` (None: the one the structure was built
    with), or None for the plain update."""
    if not settings.pivot:
        return None
    if radius is None:
        return data.pivot_r
    built = jnp.sqrt(jnp.sum(data.pivot_r * data.pivot_r))
    return data.pivot_r * (radius / built)


def _leg(data: LegData, theta, radius, temperature_m_s2, settings, radius_tangent=False):
    """One leg at ``theta = (threshold, fs, scale)`` and pivot ``radius`` (None: as
    built); with ``radius_tangent``, also the stride outputs' derivative with respect to
    the radius (zeros where it does not enter)."""
    threshold, fs, scale = theta[0], theta[1], theta[2]
    s = settings
    m = stance.filtered_magnitude(
        data.mag_ext, fs, s.hp_cutoff_hz, s.lp_cutoff_hz, data.ext_hp, data.ext_lp, s.rest
    )
    n_buf = data.acc.shape[0]
    m = jax.lax.dynamic_slice(m, (s.edge_pad,), (n_buf,))
    w = stance.stance_weight(m, threshold, temperature_m_s2)
    w = jnp.where(data.valid, w, 1.0)
    q_init = orientation.initial_quaternion(data.q_init, data.dq_init_dfs, data.fs_build, fs)
    gyr_c = data.gyr - orientation.gyro_bias(data.gyr, data.init_mask)
    pivot_r = _pivot(data, radius, s)
    u, c, vref = integration.strapdown(
        q_init,
        gyr_c,
        data.acc,
        w,
        fs,
        kp_stance=s.kp_stance,
        kp_motion=s.kp_motion,
        pivot_r=pivot_r,
    )
    v = integration.remove_drift(u, c, w, vref, data.valid)
    p = integration.position(v, 1.0 / fs, scale)

    def cut(pos):
        return strides.extract_strides(pos, data.contacts, data.stride_mask, fs, data.n)

    out = cut(p)
    if not radius_tangent:
        return LegOutputs(out, w, p), None
    if pivot_r is None or radius is None:
        return LegOutputs(out, w, p), jax.tree_util.tree_map(jnp.zeros_like, out)
    # The orientation and the stance weights do not depend on the radius, and the
    # stance velocity is linear in it: the velocity, its drift removal and the position
    # are affine in the radius, so their derivative is the same integration run on the
    # stance velocity per metre of radius alone (no acceleration).
    vref1 = vref / radius
    u1 = linear_recurrence(1.0 - w, w[:, None] * vref1)
    v1 = integration.remove_drift(u1, c, w, vref1, data.valid)
    p1 = integration.position(v1, 1.0 / fs, scale)
    _, d_out = jax.jvp(cut, (p,), (p1,))
    return LegOutputs(out, w, p), d_out


def leg_forward(data: LegData, theta, temperature_m_s2, settings: TwinSettings) -> LegOutputs:
    """One leg. ``theta = (threshold_m_s2, fs_hz, scale[, pivot_radius_m])``."""
    radius = theta[3] if theta.shape[0] > 3 else None
    return _leg(data, theta[:3], radius, temperature_m_s2, settings)[0]


def batch_forward(batch: LegData, thetas, temperature_m_s2, settings: TwinSettings):
    """``vmap`` of :func:`leg_forward` over stacked legs; ``thetas`` is ``(L, 3)`` or
    ``(L, 4)``."""
    return jax.vmap(leg_forward, in_axes=(0, 0, None, None))(
        batch, thetas, temperature_m_s2, settings
    )


class Differentiable(NamedTuple):
    """The float outputs of a batch that objectives use, ``(L, ...)`` each."""

    length_m: jnp.ndarray
    length_horizontal_m: jnp.ndarray
    duration_s: jnp.ndarray
    final_position_m: jnp.ndarray
    start_to_end_horizontal_m: jnp.ndarray


def _differentiable(s: strides.StrideOutputs) -> Differentiable:
    return Differentiable(
        s.length_m,
        s.length_horizontal_m,
        s.duration_s,
        s.final_position_m,
        s.start_to_end_horizontal_m,
    )


def leg_value_and_jacobian(data: LegData, theta, temperature_m_s2, settings: TwinSettings):
    """Outputs of one leg and their derivatives with respect to ``theta``, ``(..., k)``
    for ``k = len(theta)``.

    Positions are linear in the scale, so only the threshold and the rate need tangents
    (forward mode, two directions); the scale column is the unscaled output itself, and
    the pivot radius's column (``theta[3]``) one more linear integration (see
    :func:`_leg`).
    """
    with_radius = theta.shape[0] > 3
    radius = theta[3] if with_radius else None

    def unscaled(tf):
        th = jnp.concatenate([tf, jnp.ones_like(tf[:1])])
        legs, d_radius = _leg(
            data, th, radius, temperature_m_s2, settings, radius_tangent=with_radius
        )
        out = _differentiable(legs.strides)
        return out, (out, None if d_radius is None else _differentiable(d_radius))

    jac2, (base, d_radius) = jax.jacfwd(unscaled, has_aux=True)(theta[:2])
    scale = theta[2]
    scaled = Differentiable(True, True, False, True, True)
    value = Differentiable(*(b * scale if s else b for b, s in zip(base, scaled, strict=True)))
    if d_radius is None:
        d_radius = Differentiable(*(None for _ in base))

    def columns(j, b, dr, s):
        cols = [j * scale, b[..., None]] if s else [j, jnp.zeros_like(b)[..., None]]
        if with_radius:
            cols.append((dr * scale if s else jnp.zeros_like(b))[..., None])
        return jnp.concatenate(cols, axis=-1)

    jac = Differentiable(*(columns(*z) for z in zip(jac2, base, d_radius, scaled, strict=True)))
    return value, jac


@partial(jax.custom_jvp, nondiff_argnums=(3,))
def batch_differentiable(data: LegData, thetas, temperature_m_s2, settings: TwinSettings):
    """:func:`batch_forward`'s float outputs, with a JVP rule that computes each leg's
    Jacobian (a column per entry of theta) once, however many directions the caller pushes through."""
    out = batch_forward(data, thetas, temperature_m_s2, settings).strides
    return _differentiable(out)


@batch_differentiable.defjvp
def _batch_differentiable_jvp(settings, primals, tangents):
    data, thetas, temperature = primals
    dthetas = tangents[1]
    value, jac = jax.vmap(leg_value_and_jacobian, in_axes=(0, 0, None, None))(
        data, thetas, temperature, settings
    )
    tangent = Differentiable(*(jnp.einsum("l...k,lk->l...", j, dthetas) for j in jac))
    return value, tangent
