"""The stance threshold raised where a recording's stances need it.

Every gait cycle has a stance, and a zero-velocity update needs it found: a cycle whose
quietest sample of the stance signal (:func:`pipeline.stance.filtered_magnitude`) lies
above the threshold gets no stance, its stride no length (``no_stance``), and the
velocity runs on unreset through two swings. A fixed threshold (the seed's 0.05 g) does
that where stance is busy: a fast walker's shank, a loose strap, a foot that rolls
through stance. Measured (the defaults, 0.49 m/s^2): the quietest sample per gait cycle,
its 90th percentile over a recording, is 0.04-0.18 m/s^2 on the real shanks and feet of
``neura-sparse-sample``, 0.04-0.47 on the ``pyshoe-vicon`` walks (the fast ones
highest), 0.67-0.88 on the ``gaitmap-ms`` feet (16 of 39 strides without a stance on the
left at 0.49), and 0.53-0.70 on the left shank of the simulated cohort's fastest walker
(C015).

:func:`raised_threshold` finds the gait cycles from the rate itself, independently of
stance: the period ``P`` is where the autocorrelation of ``|omega|`` peaks between
:data:`CYCLE_MIN_S` and :data:`CYCLE_MAX_S`; the recording is cut into windows of ``P``
samples, each of which holds every phase of a cycle once, so its minimum of the stance
signal is that cycle's quietest stance sample; windows where the leg moves (the rate over
:data:`MOVING_RAD_S` in at least :data:`MOVING_FRACTION` of them) count. The threshold is
raised where the leg's threshold misses a whole stance (a cycle whose minimum is at or
above it): to :data:`MARGIN` times the :data:`QUANTILE` quantile of the minima (never
lowered, at most :data:`MAX_FACTOR` times the threshold), so that nearly every cycle's
stance is found with some width. Elsewhere nothing changes.

The runtime applies it to the defaults only (``LegParams.threshold_raise``, on for each
mount's defaults): a threshold given explicitly (``--threshold``, a calibration) or the
seed's settings are used as they are. The calibrator starts each leg's threshold where
the runtime would raise it (:func:`calib.calibrate.params.make_params`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .stance import row_norms, row_sumsq

__all__ = [
    "CYCLE_MIN_S",
    "CYCLE_MAX_S",
    "MOVING_RAD_S",
    "MOVING_FRACTION",
    "QUANTILE",
    "MARGIN",
    "MAX_FACTOR",
    "MIN_CYCLES",
    "Raise",
    "gait_period",
    "cycle_minima",
    "raised_threshold",
]

#: The gait cycle (one stride of the leg) is looked for between these periods (s).
CYCLE_MIN_S = 0.6
CYCLE_MAX_S = 2.5
#: A window counts as walking where the angular rate exceeds this (rad/s, 60 deg/s) ...
MOVING_RAD_S = float(np.deg2rad(60.0))
#: ... in at least this fraction of its samples.
MOVING_FRACTION = 0.15
#: The quantile of the cycles' minima the threshold must clear, and by what factor.
QUANTILE = 0.9
MARGIN = 1.5
#: Never raised to more than this times the leg's threshold.
MAX_FACTOR = 3.0
#: Fewer walking cycles than this: not raised (too little to judge).
MIN_CYCLES = 3
#: The autocorrelation is taken at about this rate (Hz), by block means.
_PERIOD_FS_HZ = 50.0


class Raise(NamedTuple):
    """What :func:`raised_threshold` found."""

    threshold_m_s2: float
    """The threshold to use (the given one where not raised)."""
    raised: bool
    n_cycles: int
    """Walking cycles judged."""
    n_above: int
    """Of them, those whose quietest sample is at or above the given threshold."""
    period_s: float
    """The gait period found (nan where none)."""


def gait_period(gyr_rad_s: np.ndarray, fs_hz: float) -> float | None:
    """The leg's gait cycle (s): where the autocorrelation of ``|omega|`` peaks between
    :data:`CYCLE_MIN_S` and :data:`CYCLE_MAX_S`; None where the recording is too short
    for two cycles or the rate does not vary."""
    r = row_norms(gyr_rad_s)
    k = max(1, int(fs_hz // _PERIOD_FS_HZ))
    m = r.size // k
    if m < 4:
        return None
    x = r[: m * k].reshape(m, k).mean(axis=1)
    x = x - x.mean()
    if not np.any(x):
        return None
    f = fs_hz / k
    lo, hi = int(np.ceil(CYCLE_MIN_S * f)), int(np.floor(CYCLE_MAX_S * f))
    hi = min(hi, m // 2)
    if hi <= lo:
        return None
    n_fft = 1 << int(np.ceil(np.log2(2 * m)))
    spec = np.fft.rfft(x, n_fft)
    ac = np.fft.irfft(spec.real**2 + spec.imag**2, n_fft)[: hi + 1]
    lag = lo + int(np.argmax(ac[lo : hi + 1]))
    return lag / f


def cycle_minima(
    magnitude: np.ndarray, gyr_rad_s: np.ndarray, fs_hz: float, period_s: float
) -> np.ndarray:
    """The stance signal's minimum in each walking window of one gait period (see the
    module), ``(k,)``."""
    p = int(round(period_s * fs_hz))
    k = magnitude.size // p
    if k == 0:
        return np.zeros(0)
    m = magnitude[: k * p].reshape(k, p)
    r2 = row_sumsq(gyr_rad_s[: k * p]).reshape(k, p)
    walking = (r2 > MOVING_RAD_S**2).mean(axis=1) >= MOVING_FRACTION
    return m.min(axis=1)[walking]


def raised_threshold(
    magnitude: np.ndarray, gyr_rad_s: np.ndarray, fs_hz: float, threshold_m_s2: float
) -> Raise:
    """The stance threshold for this recording: ``threshold_m_s2`` raised where the gait
    cycles' quietest samples need it (see the module).

    Parameters
    ----------
    magnitude:
        ``(n,)`` the stance signal (:func:`pipeline.stance.filtered_magnitude`), m/s^2.
    gyr_rad_s:
        ``(n, 3)`` the angular rate about the gyroscope bias.
    fs_hz:
        The rate.
    threshold_m_s2:
        The leg's threshold.
    """
    period = gait_period(gyr_rad_s, fs_hz)
    if period is None:
        return Raise(float(threshold_m_s2), False, 0, 0, float("nan"))
    mins = cycle_minima(magnitude, gyr_rad_s, fs_hz, period)
    n_above = int(np.count_nonzero(mins >= threshold_m_s2))
    if mins.size < MIN_CYCLES:
        return Raise(float(threshold_m_s2), False, int(mins.size), n_above, period)
    need = MARGIN * float(np.quantile(mins, QUANTILE))
    if n_above == 0 or need <= threshold_m_s2:
        return Raise(float(threshold_m_s2), False, int(mins.size), n_above, period)
    new = min(need, MAX_FACTOR * threshold_m_s2)
    return Raise(float(new), True, int(mins.size), n_above, period)
