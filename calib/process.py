"""The twin of :mod:`pipeline.process`: one leg, stage by stage, with the fitted values named.

:func:`process_leg` chains the stages of :mod:`calib` as :func:`pipeline.process.process_leg`
chains those of :mod:`pipeline` (for one bout: the structure refuses more), with the
stance decision made soft at ``temperature_m_s2``:

=============  ====================================  ==========================================
stage          runtime (:mod:`pipeline`)              twin (:mod:`calib`)
=============  ====================================  ==========================================
stance         ``stance.detect_stance``: the mask     ``stance.detect_stance``: the soft weight
orientation    ``orientation.estimate_orientation``   ``orientation.initial_orientation`` and,
integration    ``integration.integrate``              fused with the integration in one scan,
                                                      ``integration.strapdown`` (equal to
                                                      ``estimate_orientation`` + ``integrate``)
events         ``events.initial_contacts``            the runtime's contacts and stride
                                                      points, fixed at build time
                                                      (:mod:`calib.events`)
strides        ``strides.extract_strides``            ``strides.extract_strides``
=============  ====================================  ==========================================

The fitted values of a leg are a :class:`LegValues` (a pytree of arrays, so a new value
never recompiles); everything else is a :class:`TwinSettings`, static, built from the
runtime's :class:`pipeline.params.LegParams` by :func:`settings_from`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from pipeline.errors import InputError
from pipeline.params import LegParams

from . import integration, orientation, stance, strides
from ._jax import jnp
from .layout import LegData

__all__ = [
    "LegValues",
    "TwinSettings",
    "settings_from",
    "gyr_temperature",
    "rate_gate",
    "LegResult",
    "process_leg",
]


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
    """The runtime settings that are not fitted (static: they shape the computation),
    named and valued as in :class:`pipeline.params.LegParams`; no defaults of their own.

    ``kp_init`` and ``init_iterations`` shape the AHRS's start, which
    :func:`calib.layout.build_leg` computes with the runtime's loop.
    ``stationary_gyr_rad_s`` (None: no rate gate) is the runtime's fixed gate on the
    angular rate in stance (soft width :func:`gyr_temperature`).
    """

    stationary_gyr_rad_s: float | None
    hp_cutoff_hz: float
    lp_cutoff_hz: float
    filter_edge: str
    kp_init: float
    kp_stance: float
    kp_motion: float
    init_iterations: int
    zupt: str


def settings_from(p: LegParams) -> TwinSettings:
    """The twin's settings of a leg run with ``p``.

    Raises
    ------
    InputError
        For an AHRS that the twin does not implement (it has the ``"mahony"`` one).
    """
    if p.ahrs != "mahony":
        raise InputError(
            f"the twin implements the 'mahony' AHRS only, got ahrs={p.ahrs!r}: calibrate"
            " with ahrs='mahony'"
        )
    return TwinSettings(*(getattr(p, name) for name in TwinSettings._fields))


#: Width of the soft rate gate per unit of stance temperature, (rad/s) per (m/s^2). The
#: rate gate is a fixed setting, not fitted: its soft width only keeps the twin continuous
#: in the rate (through the filter), and is kept far below the rate's change per sample
#: where it crosses the gate (median 0.16 rad/s per sample, measured on gaitmap-healthy
#: at 102.4 Hz): 5e-3 to 5e-4 rad/s at the fit's temperatures (0.05 to 0.005 m/s^2), so
#: that the soft gate weighs a sample as the hard one does unless the rate lies within a
#: few thousandths of a rad/s of the gate.
GYR_TEMPERATURE_PER_M_S2 = 0.1


def gyr_temperature(temperature_m_s2, settings: TwinSettings):
    """The soft rate gate's width, rad/s (:data:`GYR_TEMPERATURE_PER_M_S2`); hard as the
    stance temperature goes to 0. ``settings`` names the gate (unused in the width)."""
    del settings
    return temperature_m_s2 * GYR_TEMPERATURE_PER_M_S2


class LegResult(NamedTuple):
    """Outputs of the twin for one leg, named as :class:`pipeline.process.LegResult`."""

    strides: strides.Strides
    contacts: jnp.ndarray
    """``(K,)`` the contacts fixed with the structure."""
    position_m: jnp.ndarray
    """``(N, 3)`` earth-frame position."""
    stance: jnp.ndarray
    """``(N,)`` soft stance weight (1 on padding)."""


def rate_gate(data: LegData, temperature_m_s2, settings: TwinSettings) -> dict:
    """The rate gate's arguments of :func:`calib.stance.detect_stance` (none without)."""
    if settings.stationary_gyr_rad_s is None:
        return {}
    return dict(
        rate_ext_rad_s=data.rate_ext_rad_s,
        rate_ext=data.rate_ext,
        gyr_threshold_rad_s=settings.stationary_gyr_rad_s,
        gyr_temperature_rad_s=gyr_temperature(temperature_m_s2, settings),
    )


def _pivot(data: LegData, radius_m, settings: TwinSettings):
    """The ankle-to-sensor vector at ``radius_m`` (None: the one the structure was built
    with), or None for the plain update."""
    if settings.zupt != "pivot":
        return None
    if radius_m is None:
        return data.pivot_r_m
    built = jnp.sqrt(jnp.sum(data.pivot_r_m * data.pivot_r_m))
    return data.pivot_r_m * (radius_m / built)


def leg_and_radius_tangent(
    data: LegData,
    values: LegValues,
    temperature_m_s2,
    settings: TwinSettings,
    radius_tangent: bool = False,
):
    """:func:`process_leg`; with ``radius_tangent``, also the stride outputs' derivative
    with respect to the pivot radius (zeros where it does not enter), else ``None``."""
    threshold, fs, scale, radius = values
    s = settings
    w, _ = stance.detect_stance(
        data.mag_ext_m_s2,
        fs,
        threshold,
        edges=data.edges,
        hp_cutoff_hz=s.hp_cutoff_hz,
        lp_cutoff_hz=s.lp_cutoff_hz,
        edge=s.filter_edge,
        temperature_m_s2=temperature_m_s2,
        **rate_gate(data, temperature_m_s2, s),
    )
    w = jnp.where(data.valid, w, 1.0)  # padding is a sensor at rest
    w = jnp.where(data.swing, 0.0, w)  # inside a swing: no zero-velocity period
    start = orientation.initial_orientation(data.gyr_rad_s, fs, init=data.init)
    pivot_r = _pivot(data, radius, s)
    res, info = integration.strapdown(
        data.acc_m_s2,
        data.gyr_rad_s - start.gyr_bias_rad_s,
        fs,
        w,
        q_init=start.q_init,
        kp_stance=s.kp_stance,
        kp_motion=s.kp_motion,
        valid=data.valid,
        scale=scale,
        pivot_r_m=pivot_r,
    )

    def cut(position_m):
        return strides.extract_strides(
            position_m,
            data.contacts,
            w,
            fs,
            points=data.points,
            stride_mask=data.stride_mask,
            length_mask=data.length_mask,
            n_valid=data.n,
        )

    out = LegResult(cut(res.position_m), data.contacts, res.position_m, w)
    if not radius_tangent:
        return out, None
    if pivot_r is None or radius is None:
        return out, jax.tree_util.tree_map(jnp.zeros_like, out.strides)
    p1 = integration.position_per_radius(
        info, w, fs, valid=data.valid, scale=scale, radius_m=radius
    )
    _, d_strides = jax.jvp(cut, (res.position_m,), (p1,))
    return out, d_strides


def process_leg(
    data: LegData, values: LegValues, temperature_m_s2, settings: TwinSettings
) -> LegResult:
    """Run the twin on one leg.

    Parameters
    ----------
    data:
        The leg's structure and padded recording (:func:`calib.layout.build_leg`).
    values:
        Its fitted values, scalars (traced).
    temperature_m_s2:
        Width of the soft stance threshold; the runtime's hard decision as it goes to 0.
    settings:
        The settings that are not fitted (static).
    """
    return leg_and_radius_tangent(data, values, temperature_m_s2, settings)[0]
