"""The differentiable twin of a batch of legs.

:func:`batch_forward` ``vmap``-s :func:`calib.process.process_leg` over legs stacked by
:func:`calib.layout.stack_legs`; the fitted values are a :class:`calib.process.LegValues`
whose fields are ``(L,)`` arrays (``pivot_radius_m`` ``None`` where the radius is not
fitted), so a new value never recompiles. :func:`batch_differentiable` gives the float
outputs that objectives use, with a JVP rule that computes each leg's Jacobian once.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax

from . import strides
from ._jax import jnp
from .layout import LegData
from .process import LegValues, TwinSettings, leg_and_radius_tangent, process_leg

__all__ = [
    "LegValues",
    "TwinSettings",
    "batch_forward",
    "Differentiable",
    "leg_value_and_jacobian",
    "batch_differentiable",
]


def batch_forward(batch: LegData, values: LegValues, temperature_m_s2, settings: TwinSettings):
    """``vmap`` of :func:`calib.process.process_leg` over stacked legs; each field of
    ``values`` is ``(L,)``."""
    return jax.vmap(process_leg, in_axes=(0, 0, None, None))(
        batch, values, temperature_m_s2, settings
    )


class Differentiable(NamedTuple):
    """The float outputs of a batch that objectives use, ``(L, ...)`` each."""

    length_m: jnp.ndarray
    length_horizontal_m: jnp.ndarray
    duration_s: jnp.ndarray
    final_position_m: jnp.ndarray
    start_to_end_horizontal_m: jnp.ndarray


def _differentiable(s: strides.Strides) -> Differentiable:
    return Differentiable(
        s.length_m,
        s.length_horizontal_m,
        s.duration_s,
        s.final_position_m,
        s.start_to_end_horizontal_m,
    )


def _columns(values: LegValues) -> jnp.ndarray:
    """The entries of ``values`` in the Jacobian's column order, ``(..., k)``: threshold,
    rate, scale, and the pivot radius where it is fitted."""
    return jnp.stack([v for v in values if v is not None], axis=-1)


def leg_value_and_jacobian(
    data: LegData, values: LegValues, temperature_m_s2, settings: TwinSettings
):
    """Outputs of one leg and their derivatives with respect to ``values``, ``(..., k)``
    with one column per fitted value in :func:`_columns`' order (``k`` = 3, or 4 with the
    pivot radius).

    Positions are linear in the scale, so only the threshold and the rate need tangents
    (forward mode, two directions); the scale column is the unscaled output itself, and
    the pivot radius's column one more linear integration (see
    :func:`calib.process.leg_and_radius_tangent`).
    """
    with_radius = values.pivot_radius_m is not None

    def unscaled(tf):
        v = values._replace(threshold_m_s2=tf[0], fs_hz=tf[1], scale=jnp.ones_like(tf[0]))
        legs, d_radius = leg_and_radius_tangent(
            data, v, temperature_m_s2, settings, radius_tangent=with_radius
        )
        out = _differentiable(legs.strides)
        return out, (out, None if d_radius is None else _differentiable(d_radius))

    tf = jnp.stack([values.threshold_m_s2, values.fs_hz])
    jac2, (base, d_radius) = jax.jacfwd(unscaled, has_aux=True)(tf)
    scale = values.scale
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
def batch_differentiable(data: LegData, values: LegValues, temperature_m_s2, settings):
    """:func:`batch_forward`'s float outputs, with a JVP rule that computes each leg's
    Jacobian (a column per fitted value) once, however many directions the caller pushes
    through."""
    out = batch_forward(data, values, temperature_m_s2, settings).strides
    return _differentiable(out)


@batch_differentiable.defjvp
def _batch_differentiable_jvp(settings, primals, tangents):
    data, values, temperature = primals
    dvalues = _columns(tangents[1])
    value, jac = jax.vmap(leg_value_and_jacobian, in_axes=(0, 0, None, None))(
        data, values, temperature, settings
    )
    tangent = Differentiable(*(jnp.einsum("l...k,lk->l...", j, dvalues) for j in jac))
    return value, tangent
