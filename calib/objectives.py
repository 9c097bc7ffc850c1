"""Residuals of the calibration objectives, each dimensionless (divided by a stated scale)
so that objectives can be weighted against each other.

Every residual function takes the twin's stride outputs of a batch (``calib.strides.Strides``
with a leading leg axis) and its targets, and returns a fixed-length vector whose masked
entries are 0, so that the residual's shape never depends on the data.

========== ======================================================= =====================
objective  residual                                                 scale
========== ======================================================= =====================
mocap      IMU minus reference stride length (horizontal or 3D)     10 mm
           IMU stride duration minus the mocap-event duration       5 ms
           rate minus the rate that puts the IMU's angular rate     its standard error
           on the mocap clock (plate rotation, cross-correlation)   (at least 1e-5)
endpoint   (D_left - D_right) / mean(D), D = start-to-end distance  1 %
loop       final position / horizontal path length (x, y and z)     1 %
distance   (D - walkway length) / walkway length                    1 %
timestamps (fs - fs from time stamps) / fs from time stamps         1e-4 (or its SE)
========== ======================================================= =====================
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jax import jnp

__all__ = [
    "OBJECTIVES",
    "Targets",
    "empty_targets",
    "weight_vector",
    "residuals",
    "SCALES",
]

OBJECTIVES = ("mocap", "endpoint", "loop", "distance", "timestamps")

SCALES = {
    "length_m": 0.010,
    "duration_s": 0.005,
    "endpoint_rel": 0.01,
    "loop_rel": 0.01,
    "distance_rel": 0.01,
    "fs_rel": 1e-4,
}


class Targets(NamedTuple):
    """Everything the objectives compare with; arrays, so a pytree.

    Shapes: ``L`` legs, ``S`` stride slots, ``P`` left/right pairs, ``D`` fitted rates.
    """

    ref_length_m: np.ndarray  # (L, S) reference stride length, 0 where masked
    ref_mask: np.ndarray  # (L, S) bool
    ref_duration_s: np.ndarray  # (L, S) mocap-event stride duration
    duration_mask: np.ndarray  # (L, S) bool
    horizontal: np.ndarray  # () bool: compare horizontal lengths (else 3D)
    pair_left: np.ndarray  # (P,) leg index
    pair_right: np.ndarray  # (P,)
    pair_mask: np.ndarray  # (P,) bool: straight trial with both legs
    loop_mask: np.ndarray  # (L,) bool
    distance_m: np.ndarray  # (L,) walkway length, 0 where masked
    distance_mask: np.ndarray  # (L,) bool
    fs_ts_hz: np.ndarray  # (D,) rate from time stamps per fitted rate parameter
    fs_ts_scale: np.ndarray  # (D,) relative scale of that prior
    fs_ts_mask: np.ndarray  # (D,) bool
    fs_mocap_hz: np.ndarray  # (D,) rate from the mocap clock per fitted rate parameter
    fs_mocap_scale: np.ndarray  # (D,) relative scale
    fs_mocap_mask: np.ndarray  # (D,) bool


def empty_targets(n_legs: int, n_slots: int, n_pairs: int = 1, n_rates: int = 1) -> Targets:
    z = np.zeros
    return Targets(
        z((n_legs, n_slots)),
        z((n_legs, n_slots), bool),
        z((n_legs, n_slots)),
        z((n_legs, n_slots), bool),
        np.asarray(True),
        z(n_pairs, int),
        z(n_pairs, int),
        z(n_pairs, bool),
        z(n_legs, bool),
        z(n_legs),
        z(n_legs, bool),
        np.ones(n_rates),
        np.full(n_rates, SCALES["fs_rel"]),
        z(n_rates, bool),
        np.ones(n_rates),
        np.full(n_rates, SCALES["fs_rel"]),
        z(n_rates, bool),
    )


def _masked(x, mask):
    return jnp.where(mask, x, 0.0)


def mocap_residuals(out, mask, fs_fitted, t: Targets):
    length = jnp.where(t.horizontal, out.length_horizontal_m, out.length_m)
    r_len = _masked((length - t.ref_length_m) / SCALES["length_m"], t.ref_mask & mask)
    r_dur = _masked(
        (out.duration_s - t.ref_duration_s) / SCALES["duration_s"], t.duration_mask & mask
    )
    r_clock = _masked(
        (fs_fitted - t.fs_mocap_hz) / t.fs_mocap_hz / t.fs_mocap_scale, t.fs_mocap_mask
    )
    return jnp.concatenate([r_len.ravel(), r_dur.ravel(), r_clock])


def endpoint_residuals(out, mask, t: Targets):
    d = out.start_to_end_horizontal_m
    dl, dr = d[t.pair_left], d[t.pair_right]
    mean = jnp.where(t.pair_mask, 0.5 * (dl + dr), 1.0)
    return _masked((dl - dr) / mean / SCALES["endpoint_rel"], t.pair_mask)


def loop_residuals(out, mask, t: Targets):
    path = jnp.sum(jnp.where(mask, out.length_horizontal_m, 0.0), axis=1)
    path = jnp.where(t.loop_mask & (path > 0), path, 1.0)
    end = out.final_position_m / path[:, None] / SCALES["loop_rel"]
    return _masked(end, t.loop_mask[:, None]).ravel()


def distance_residuals(out, mask, t: Targets):
    w = jnp.where(t.distance_mask, t.distance_m, 1.0)
    return _masked(
        (out.start_to_end_horizontal_m - w) / w / SCALES["distance_rel"], t.distance_mask
    )


def timestamp_residuals(fs_fitted, t: Targets):
    return _masked((fs_fitted - t.fs_ts_hz) / t.fs_ts_hz / t.fs_ts_scale, t.fs_ts_mask)


def weight_vector(weights: dict[str, float]) -> np.ndarray:
    """Weights in the order of :data:`OBJECTIVES` (0 for objectives not chosen)."""
    return np.array([float(weights.get(name, 0.0)) for name in OBJECTIVES])


def residuals(out, mask, fs_fitted, t: Targets, weights):
    """All weighted residuals, concatenated in the order of :data:`OBJECTIVES`.

    ``out`` holds the twin's float outputs (:class:`calib.twin.Differentiable`), ``mask``
    the ``(L, S)`` strides that exist, ``weights`` a :func:`weight_vector`. Every family is
    computed, an unchosen one with weight 0 (its entries are exactly 0), so that one
    compiled residual serves every choice of objectives.
    """
    w = jnp.sqrt(jnp.asarray(weights))
    parts = [
        w[0] * mocap_residuals(out, mask, fs_fitted, t),
        w[1] * endpoint_residuals(out, mask, t),
        w[2] * loop_residuals(out, mask, t),
        w[3] * distance_residuals(out, mask, t),
        w[4] * timestamp_residuals(fs_fitted, t),
    ]
    return jnp.concatenate(parts)
