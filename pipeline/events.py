"""Gait events: jerkage (the seed's equation 1) and initial contacts.

Jerkage is the squared norm of the time derivative of the sensor-frame acceleration,
``J[t] = sum_k ((a_k[t] - a_k[t-1]) fs)^2`` in (m/s^3)^2 (``J[0] = J[1]``). An initial
contact is the highest peak of the detection feature (jerkage, or the raw acceleration
magnitude, the alternative the seed compared against) within ``search_s`` before the
onset of a stance period and ``0.05 s`` after it: a heel strike ends the swing and starts
the stance. The peak must reach ``rel_height`` times the recording's robust peak level
(the 99th percentile of the feature in motion), and two contacts of one leg are at least
``min_interval_s`` apart. Every parameter is in seconds or relative, the same for every
subject. The stance onset that opens a recording (a standing start) has no contact.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import signal

from .params import DEFAULTS
from .stance import row_norms, row_sumsq, runs

__all__ = ["jerkage", "acc_magnitude_feature", "initial_contacts"]

_AFTER_ONSET_S = 0.05


def jerkage(acc_m_s2: np.ndarray, fs_hz: float) -> np.ndarray:
    """Seed equation 1: ``(da_x/dt)^2 + (da_y/dt)^2 + (da_z/dt)^2``, shape ``(n,)``."""
    d = np.diff(acc_m_s2, axis=0) * fs_hz
    j = row_sumsq(d)
    return np.concatenate([j[:1], j]) if j.size else np.zeros(acc_m_s2.shape[0])


def acc_magnitude_feature(acc_m_s2: np.ndarray, fs_hz: float) -> np.ndarray:
    """Raw acceleration magnitude ``|a|`` (m/s^2): the alternative feature of the seed."""
    return row_norms(acc_m_s2)


def initial_contacts(
    feature: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
    *,
    min_interval_s: float = DEFAULTS.ic_min_interval_s,
    rel_height: float = DEFAULTS.ic_rel_height,
    search_s: float = DEFAULTS.ic_search_s,
) -> np.ndarray:
    """Sample indices of initial contacts, increasing, int64.

    Parameters
    ----------
    feature:
        ``(n,)`` detection feature (jerkage or ``|a|``).
    stance:
        ``(n,)`` stance mask from :func:`pipeline.stance.detect_stance`.
    """
    n = feature.shape[0]
    moving = ~stance
    level = np.percentile(feature[moving], 99) if moving.any() else np.max(feature, initial=0.0)
    # No distance constraint here: a larger peak elsewhere (push-off, a stumble) must not
    # hide the contact of the next stance; the interval applies to the chosen contacts.
    peaks, _ = signal.find_peaks(feature, height=rel_height * level)
    onsets = runs(stance)[:, 0]
    onsets = onsets[onsets > 0]
    if peaks.size == 0 or onsets.size == 0:
        return np.zeros(0, dtype=np.int64)
    before = int(round(search_s * fs_hz))
    after = int(round(_AFTER_ONSET_S * fs_hz))
    lo = np.searchsorted(peaks, onsets - before)
    hi = np.searchsorted(peaks, np.minimum(n, onsets + after), side="right")
    ic = np.unique(_highest_in_windows(np.asarray(feature, dtype=np.float64), peaks, lo, hi))
    # the gate can pick one peak twice or two close ones: keep the higher
    return _merge_close(
        np.asarray(feature, dtype=np.float64), ic, int(round(min_interval_s * fs_hz))
    )


@numba.njit(cache=True)
def _highest_in_windows(feature, peaks, lo, hi):
    """For each window ``peaks[lo[k]:hi[k]]`` that holds a peak, the (first) highest
    peak of ``feature`` in it."""
    out = np.empty(lo.shape[0], dtype=np.int64)
    m = 0
    for k in range(lo.shape[0]):
        if hi[k] > lo[k]:
            best = peaks[lo[k]]
            for j in range(lo[k] + 1, hi[k]):
                if feature[peaks[j]] > feature[best]:
                    best = peaks[j]
            out[m] = best
            m += 1
    return out[:m]


@numba.njit(cache=True)
def _merge_close(feature, ic, gap):
    """``ic`` (sorted, unique) with contacts closer than ``gap`` samples to the last kept
    one merged into it, the higher of the two kept."""
    if ic.shape[0] < 2:
        return ic.copy()
    keep = np.empty(ic.shape[0], dtype=np.int64)
    keep[0] = ic[0]
    m = 1
    for i in ic[1:]:
        if i - keep[m - 1] < gap:
            if feature[i] > feature[keep[m - 1]]:
                keep[m - 1] = i
        else:
            keep[m] = i
            m += 1
    return keep[:m]
