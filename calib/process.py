"""The twin of :mod:`pipeline.process`: one leg, stage by stage, with the fitted values named.

:func:`process_leg` chains the stages of :mod:`calib` exactly as
:func:`pipeline.process.process_leg` chains those of :mod:`pipeline`, with the stance
decision made soft at ``temperature_m_s2``. The fitted values of a leg are a
:class:`LegValues` (a pytree of arrays, so a new value never recompiles); everything else
is a :class:`TwinSettings`, static, built from the runtime's :class:`pipeline.params.LegParams`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from pipeline.params import LegParams

from . import integration, orientation, stance, strides
from ._jax import jnp, linear_recurrence
from .layout import LegData, pad_length

__all__ = ["LegValues", "TwinSettings", "settings_from", "LegResult", "process_leg"]


class LegValues(NamedTuple):
    """The fitted values of one leg: scalars, or ``(L,)`` arrays for a batch of legs.

    ``pivot_radius_m`` is ``None`` where the radius is not fitted: the leg keeps the
    ankle-to-sensor vector its structure was built with (:func:`calib.layout.build_leg`,
    at :attr:`pipeline.params.LegParams.pivot_radius_m`). ``None`` is an empty pytree
    node, so a fitted and a not-fitted radius are two compiled functions (as two array
    shapes would be); the one without it does no radius work.
    """

    threshold_m_s2: jnp.ndarray
    """Stance threshold on the filtered magnitude deviation, m/s^2."""
    fs_hz: jnp.ndarray
    """Effective sampling rate, Hz."""
    scale: jnp.ndarray
    """Multiplies the positions (dimensionless)."""
    pivot_radius_m: jnp.ndarray | None = None
    """Ankle-to-sensor distance of the pivot-aware stance update, m (or ``None``)."""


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


class LegResult(NamedTuple):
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


def leg_and_radius_tangent(
    data: LegData, values: LegValues, temperature_m_s2, settings, radius_tangent=False
):
    """One leg at ``values``; with ``radius_tangent``, also the stride outputs' derivative
    with respect to the pivot radius (zeros where it does not enter)."""
    threshold, fs, scale, radius = values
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
        return LegResult(out, w, p), None
    if pivot_r is None or radius is None:
        return LegResult(out, w, p), jax.tree_util.tree_map(jnp.zeros_like, out)
    # The orientation and the stance weights do not depend on the radius, and the
    # stance velocity is linear in it: the velocity, its drift removal and the position
    # are affine in the radius, so their derivative is the same integration run on the
    # stance velocity per metre of radius alone (no acceleration).
    vref1 = vref / radius
    u1 = linear_recurrence(1.0 - w, w[:, None] * vref1)
    v1 = integration.remove_drift(u1, c, w, vref1, data.valid)
    p1 = integration.position(v1, 1.0 / fs, scale)
    _, d_out = jax.jvp(cut, (p,), (p1,))
    return LegResult(out, w, p), d_out


def process_leg(
    data: LegData, values: LegValues, temperature_m_s2, settings: TwinSettings
) -> LegResult:
    """One leg at its fitted ``values``, stance soft at ``temperature_m_s2`` (m/s^2)."""
    return leg_and_radius_tangent(data, values, temperature_m_s2, settings)[0]
