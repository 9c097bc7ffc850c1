"""Samples at a sensor's range (clipping), found in the data, and the gyroscope's
clipped peaks restored.

A recording does not say its sensor's range, and real ones clip well below the seed's
bracelets' +-16 g and +-2000 deg/s: the pyshoe walks' gyroscope (+-500 deg/s) clips at
about 523 deg/s in the swing of most fast strides. :func:`clipped` finds such samples
(strides across them are flagged ``saturated`` / ``gyro_saturated``).

A clipped gyroscope peak loses angle: the rate above the ceiling is never integrated,
so the attitude leaves the swing tilted (the stance correction takes it back only
slowly) and gravity leaks into the forward acceleration: on the pyshoe walks strides
flagged ``gyro_saturated`` read 0.7 to 3.0 % longer than the others of the same walk.
:func:`restore_clipped` puts back the part of each clipped peak that its neighbours
predict (a quadratic through the samples either side of the run, the shape of a rate
peak over a few samples); the runtime and the twin integrate the restored rate and
flag the strides as before (:func:`pipeline.process.process_leg`). Measured on the
pyshoe walks whose gyroscope does not clip, cut at 400 deg/s (their swing peaks reach
430-600 deg/s), the restored samples give back 66-72 % of the angle the cut removed
(``tests/test_clipping.py`` checks a real walk cut this way).
"""

from __future__ import annotations

import numba
import numpy as np

from .constants import DEG2RAD, STANDARD_GRAVITY_M_S2
from .stance import runs

__all__ = [
    "SATURATION_ACC_M_S2",
    "SATURATION_GYR_RAD_S",
    "CLIP_TOLERANCE",
    "FULL_SCALES_G",
    "FULL_SCALES_DEG_S",
    "FULL_SCALE_BAND",
    "RESTORE_NEIGHBOURS",
    "RESTORE_MAX_S",
    "RESTORE_MAX_GAIN",
    "clipped",
    "ceilings",
    "restore_clipped",
]

#: Sensor ranges of the seed's bracelets (x-OSC: +-16 g, +-2000 deg/s); samples within
#: 0.5 % of them count as saturated, as do samples at a ceiling found in the data
#: (:func:`clipped`).
SATURATION_ACC_M_S2 = 16.0 * STANDARD_GRAVITY_M_S2
SATURATION_GYR_RAD_S = 2000.0 * DEG2RAD

#: Within this share of an axis's largest magnitude a sample is at its ceiling.
CLIP_TOLERANCE = 0.005

#: Full-scale ranges that IMUs are sold with: accelerometers in g, gyroscopes in deg/s.
FULL_SCALES_G = (2.0, 4.0, 8.0, 16.0, 24.0, 32.0, 64.0)
FULL_SCALES_DEG_S = (125.0, 250.0, 300.0, 500.0, 1000.0, 2000.0, 4000.0)
#: A ceiling this close to a full scale (as shares of it) is that range: calibrated
#: output clips a little off the nominal range (the pyshoe gyroscope, +-500 deg/s, at
#: about 523 deg/s; the x-IMU accelerometer, +-8 g, at 7.99 g and 7.84 g).
FULL_SCALE_BAND = (-0.03, 0.06)

#: Samples taken either side of a clipped run to fit its restoring quadratic. On the
#: pyshoe walks cut at 400 deg/s, 2, 3 and 5 neighbours gave back 72, 66 and 44 % of
#: the lost angle on one walk and 67, 56 and 37 % on another; 3 is kept for noise (a
#: quadratic through 4 samples follows their noise).
RESTORE_NEIGHBOURS = 3
#: A run at the ceiling longer than this (s) is left as it is (a sensor stuck at its range:
#: a swing's rate peak spends well under 0.25 s above half its height), and no restored
#: sample exceeds :data:`RESTORE_MAX_GAIN` times the ceiling. The pyshoe walks' clipped
#: runs last 5 samples (median) and 11 at most (55 ms), their restored peaks 1.05 (median)
#: to 1.40 times the ceiling.
RESTORE_MAX_S = 0.25
RESTORE_MAX_GAIN = 2.0


@numba.njit(cache=True)
def _extremes(x):
    hi = np.full(x.shape[1], -np.inf)
    lo = np.full(x.shape[1], np.inf)
    for t in range(x.shape[0]):
        for k in range(x.shape[1]):
            v = x[t, k]
            if v > hi[k] or v != v:  # nan (v != v) sticks, as in numpy's max and min
                hi[k] = v
            if v < lo[k] or v != v:
                lo[k] = v
            if hi[k] != hi[k]:
                hi[k] = lo[k] = np.nan
    return hi, lo


def column_extremes(x: np.ndarray) -> tuple[list[float], list[float]]:
    """The largest and the smallest value of each column of ``x`` ``(n, k)``, in one
    compiled pass (numpy's reductions over an ``(n, 3)`` array's strided columns cost
    about six times as much on an hour's recording). A column holding nan gives nan,
    as numpy's ``max`` and ``min`` do."""
    hi, lo = _extremes(np.ascontiguousarray(x, dtype=np.float64))
    return hi.tolist(), lo.tolist()


def ceilings(
    x: np.ndarray,
    fs_hz: float,
    full_scales: tuple[float, ...],
    unit: float = 1.0,
    extremes: tuple[list[float], list[float]] | None = None,
) -> list[tuple[int, float, float]]:
    """``(axis, sign, top)`` for every axis and sign of ``x`` ``(n, 3)`` that clips.

    An axis (each sign apart) clips at its largest magnitude ``top`` when that is
    reached (within :data:`CLIP_TOLERANCE`) at least three times at least 0.1 s apart (a
    natural peak does not repeat to 0.5 % across strides, a ceiling does) and ``top``
    lies within :data:`FULL_SCALE_BAND` of one of ``full_scales`` (in units of ``unit``,
    e.g. g in m/s^2).
    """
    out = []
    gap = max(1, int(round(0.1 * fs_hz)))
    scales = np.asarray(full_scales, dtype=np.float64) * unit
    hi, lo = column_extremes(x) if extremes is None else extremes
    for ax in range(x.shape[1]):
        for sgn, top in ((1.0, hi[ax]), (-1.0, -lo[ax])):
            rel = top / scales - 1.0
            if top <= 0 or not ((rel >= FULL_SCALE_BAND[0]) & (rel <= FULL_SCALE_BAND[1])).any():
                continue
            starts = runs(sgn * x[:, ax] >= (1 - CLIP_TOLERANCE) * top)[:, 0]
            if starts.size and 1 + int((np.diff(starts) > gap).sum()) >= 3:
                out.append((ax, sgn, top))
    return out


def clipped(
    x: np.ndarray,
    fs_hz: float,
    full_scales: tuple[float, ...],
    unit: float = 1.0,
    stated: float | None = None,
) -> np.ndarray:
    """``(n,)`` bool: samples at a sensor's ceiling on some axis of ``x`` ``(n, 3)``.

    The samples within :data:`CLIP_TOLERANCE` of each ceiling of :func:`ceilings`, and
    any within 0.5 % of a ``stated`` range (the seed's bracelets', in the units of
    ``x``).
    """
    out = np.zeros(x.shape[0], dtype=bool)
    ext = column_extremes(x) if x.size else None
    for ax, sgn, top in ceilings(x, fs_hz, full_scales, unit, ext):
        out |= sgn * x[:, ax] >= (1 - CLIP_TOLERANCE) * top
    if stated is not None and _largest_magnitude(ext) >= (1 - CLIP_TOLERANCE) * stated:
        out |= (np.abs(x) >= (1 - CLIP_TOLERANCE) * stated).any(axis=1)
    return out


def _largest_magnitude(extremes: tuple[list[float], list[float]] | None) -> float:
    """``np.abs(x).max(initial=0.0)`` from ``x``'s :func:`column_extremes` (None: ``x``
    is empty; nan propagates)."""
    if extremes is None:
        return 0.0
    hi, lo = extremes
    return float(np.nan if np.isnan(hi + lo).any() else max(0.0, np.max(hi), -np.min(lo)))


def restore_clipped(
    x: np.ndarray,
    fs_hz: float,
    full_scales: tuple[float, ...] = FULL_SCALES_DEG_S,
    unit: float = DEG2RAD,
    neighbours: int = RESTORE_NEIGHBOURS,
) -> np.ndarray:
    """``x`` ``(n, 3)`` with each clipped peak (:func:`ceilings`) restored.

    Every run of samples at a ceiling gets the least-squares quadratic through the
    ``neighbours`` samples before it and after it; a sample takes the quadratic where
    that lies beyond the ceiling (a peak is never lowered), at most
    :data:`RESTORE_MAX_GAIN` times the ceiling. A run at either end of the recording,
    without neighbours on both sides, or longer than :data:`RESTORE_MAX_S`, is left as it
    is. Returns ``x`` itself
    (not a copy) when nothing clips. The defaults are the gyroscope's (rad/s); the
    accelerometer's clipping at a heel strike is an impact, not a smooth peak, and is
    not restored.
    """
    found = ceilings(x, fs_hz, full_scales, unit)
    if not found:
        return x
    out = np.array(x, dtype=np.float64, copy=True)
    n = x.shape[0]
    k = int(neighbours)
    longest = max(1, int(round(RESTORE_MAX_S * fs_hz)))
    for ax, sgn, top in found:
        v = sgn * x[:, ax]
        for s, e in runs(v >= (1 - CLIP_TOLERANCE) * top):
            if s < k or e + k > n or e - s > longest:
                continue
            t = np.r_[np.arange(s - k, s), np.arange(e, e + k)] - s
            c = np.polyfit(t, v[t + s], 2)
            fit = np.minimum(np.polyval(c, np.arange(e - s)), RESTORE_MAX_GAIN * top)
            out[s:e, ax] = sgn * np.maximum(fit, v[s:e])
    return out
