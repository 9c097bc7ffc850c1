"""Fixed-shape data of legs for the twin: padding, masks and what the runtime decides once.

Structure is fixed when a study is built (array shapes, the still samples and the
initial rest, the initial contacts that the runtime detector finds, the samples its stride
lengths are read at and which strides have one, the edge extension of the stance filters,
the rate that gates stance);
everything that is fitted (threshold, effective rate, scale) stays a traced number, so a
new value never recompiles. Legs of different lengths share one buffer length ``N``
through padding and masks, so that trials can be ``vmap``-ed.

The IMU arrays are ``N`` samples: sample ``t`` of the recording is index ``t``, and
padding is a sensor at rest (no NaN can arise there). The stance filters run on a buffer
of ``P + N + P`` with the runtime's edge extension (:mod:`calib.stance`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pipeline.clipping import restore_clipped
from pipeline.constants import GRAVITY_M_S2
from pipeline.errors import FitError
from pipeline.orientation import gyro_bias, initial_rest, start_quaternion
from pipeline.params import LegParams
from pipeline.process import pivot_vector, process_leg, still_samples
from pipeline.strides import stride_points

from ._jax import jnp
from .events import contact_slots
from .orientation import InitialRest
from .stance import Extension, StanceEdges, magnitude_buffer, rate_buffer

__all__ = ["LegData", "build_leg", "stack_legs"]


class LegData(NamedTuple):
    """One leg, padded to buffer length ``N``; stackable along a leading axis."""

    acc_m_s2: np.ndarray
    """``(N, 3)`` sensor-frame specific force, padded with rest."""
    gyr_rad_s: np.ndarray
    """``(N, 3)`` sensor-frame angular rate, bias not removed, padded with zeros."""
    mag_ext_m_s2: np.ndarray
    """``(P + N + P,)`` the stance filter's input (:func:`calib.stance.magnitude_buffer`)."""
    edges: StanceEdges
    """The stance filters' edge extension (:mod:`calib.stance`)."""
    rate_ext_rad_s: np.ndarray
    """``(P + N + P,)`` the rate that gates stance, ``|omega - bias|``
    (:func:`calib.stance.rate_buffer`)."""
    rate_ext: Extension
    """Its edge extension."""
    n: np.ndarray
    """Scalar int: valid samples."""
    valid: np.ndarray
    """``(N,)`` bool: the recording's samples (not padding)."""
    init: InitialRest
    """The initial rest and the AHRS's start (:mod:`calib.orientation`)."""
    contacts: np.ndarray
    """``(K,)`` int: the runtime's initial contacts, padded with 0 (:mod:`calib.events`)."""
    points: np.ndarray
    """``(K,)`` int: the runtime's stride points, where lengths are read (:mod:`calib.events`)."""
    stride_mask: np.ndarray
    """``(K-1,)`` bool: stride ``k`` from contact ``k`` to ``k + 1`` exists."""
    length_mask: np.ndarray
    """``(K-1,)`` bool: that stride has a length (not ``no_stance``/``no_contact``)."""
    pivot_r_m: np.ndarray
    """``(3,)`` ankle-to-sensor vector of the pivot-aware update (sensor frame), at
    :attr:`pipeline.params.LegParams.pivot_radius_m`, or the runtime's estimate where
    that is ``None``."""
    swing: np.ndarray
    """``(N,)`` bool: the runtime's swing insides, where stance is no zero-velocity
    period (:func:`pipeline.strides.swing_interior`); the twin's stance weight is 0
    there."""


def build_leg(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    params: LegParams,
    *,
    n_buffer: int | None = None,
    n_contacts: int | None = None,
    ic_feature: str = "jerkage",
    result=None,
) -> LegData:
    """Run the runtime once at ``params`` to fix the structure; pad to ``n_buffer``.

    ``result``: the runtime's result at ``fs_hz`` and ``params`` (and ``ic_feature``),
    where the caller has it already; it is not run again.

    Raises
    ------
    FitError
        When the recording is longer than ``n_buffer``, the runtime splits it into
        several walking bouts, or finds more contacts than ``n_contacts``.
    """
    n = acc_m_s2.shape[0]
    N = n if n_buffer is None else n_buffer
    if N < n:
        raise FitError(f"buffer {N} shorter than the recording ({n})")
    res = result
    if res is None:
        res = process_leg(acc_m_s2, gyr_rad_s, fs_hz, params, ic_feature=ic_feature)
    if res.bouts.shape[0] != 1:
        raise FitError(
            f"at threshold {params.stationary_threshold_m_s2:.3g} m/s^2 and {fs_hz:.6g} Hz the"
            f" runtime splits this recording into {res.bouts.shape[0]} walking bouts (a rest"
            " of 5 s or more inside it); the fit handles one bout per recording: cut the"
            " recording at the rest, or check the stationary threshold"
        )
    # as pipeline.process.process_leg: the gyroscope's clipped peaks restored
    gyr_rad_s = restore_clipped(gyr_rad_s, fs_hz)
    mag_ext, edges = magnitude_buffer(acc_m_s2, fs_hz, N, params.filter_edge)
    acc = np.tile([0.0, 0.0, GRAVITY_M_S2], (N, 1))
    acc[:n] = acc_m_s2
    gyr = np.zeros((N, 3))
    gyr[:n] = gyr_rad_s
    # as pipeline.process.process_leg: the still samples of the recording (one bout)
    still = still_samples(acc_m_s2, gyr_rad_s, fs_hz, params)
    bias = gyro_bias(gyr_rad_s, still)
    rate_ext, rate_ext_rule = rate_buffer(gyr_rad_s, bias, fs_hz, N)
    s, e = initial_rest(res.stance, fs_hz, params.init_rest_max_s, still)
    q_init, dq_init = _initial_quaternion(acc_m_s2, gyr_rad_s - bias, fs_hz, (s, e), params)
    init = np.zeros(N)
    init[s:e] = 1.0
    still_n = np.zeros(N)
    still_n[:n] = still
    swing = np.zeros(N, dtype=bool)
    if res.swing is not None:
        swing[:n] = res.swing
    slots = contact_slots(
        res.contacts,
        n_contacts,
        points=stride_points(
            res.contacts, res.stance, fs_hz, params.stride_point, search_s=params.ic_search_s
        ),
        has_length=np.isfinite(res.strides.length_m),
    )
    return LegData(
        acc,
        gyr,
        mag_ext,
        edges,
        rate_ext,
        rate_ext_rule,
        np.asarray(n),
        np.arange(N) < n,
        InitialRest(init, still_n, q_init, dq_init, np.asarray(float(fs_hz))),
        slots.contacts,
        slots.points,
        slots.stride_mask,
        slots.length_mask,
        _pivot_r(params, res, acc_m_s2, (s, e)),
        swing,
    )


def _pivot_r(params: LegParams, res, acc_m_s2, init_rest) -> np.ndarray:
    """The runtime's own pivot vector (estimated per bout where ``pivot_radius_m`` is
    ``None``), else the fixed one."""
    if params.zupt == "pivot" and params.pivot_radius_m is None:
        return np.asarray(res.pivot_r_m[0], dtype=np.float64)
    return pivot_vector(params, acc_m_s2, init_rest)


def _initial_quaternion(
    acc_m_s2: np.ndarray,
    gyr_c_rad_s: np.ndarray,
    fs_hz: float,
    rest: tuple[int, int],
    params: LegParams,
):
    """The AHRS's start at ``fs_hz`` and its derivative with respect to the rate.

    The start (:func:`pipeline.orientation.start_quaternion`) is the fixed point of
    ``init_iterations`` updates on the initial rest's mean acceleration, carried back to
    the first sample by the bias-corrected rate ``gyr_c_rad_s`` where the rest is not at
    the start; it depends on the rate through the residual of that convergence and the
    time step of the carrying back. Measured with the runtime's loop: a 1 % change of
    rate moves the converged attitude by 1.6e-6 rad at a 0.05 rad tilt and 3.5e-5 rad at
    1 rad. A first-order expansion about the build rate (derivative by central
    differences of the runtime's functions) stays within 2e-6 rad of the loop for a 1 %
    change at tilts up to 90 degrees (5e-5 rad for 5 %), and replaces the loop that
    every evaluation would run; the carrying back is linear in the time step to first
    order, so its expansion error grows with the square of the rate change times the
    angle turned through before the rest.
    """
    kw = dict(kp_init=params.kp_init, init_iterations=params.init_iterations)

    def start(fs):
        return start_quaternion(acc_m_s2, gyr_c_rad_s, fs, rest, **kw)

    q = start(fs_hz)
    h = 1e-3 * fs_hz
    dq = (start(fs_hz + h) - start(fs_hz - h)) / (2.0 * h)
    return q, dq


def stack_legs(legs: list[LegData]) -> LegData:
    """Stack legs built with the same buffer and contact slots along a new leading axis."""
    import jax

    return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.stack(xs)), *legs)
