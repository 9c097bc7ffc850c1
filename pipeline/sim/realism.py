"""Statistics that tell a simulated IMU recording from a real one.

Each statistic is computed the same way on a simulated leg and on a real recording, from
the samples alone (no truth events), so the simulator can be held to the range the real
recordings of the same mount span (``experiments/realism.py`` prints the table,
``tests/test_sim_realism.py`` checks it).

Every recording is first resampled to :data:`COMMON_FS_HZ` (anti-aliased), so that
devices of different rates are compared at one bandwidth. Strides are found from the
angular rate: the swing peaks of ``|omega|`` (low-passed at
6 Hz, above 40 % of its 99th percentile, at least 0.5 s apart); a stride runs from one
swing peak to the next when they are 0.6-2.5 s apart. Every statistic except the stream
defects is read over those strides only (the walking), so standing before and after a
walk does not count.

Statistics (:data:`STATISTICS` names them, with their units):

``acc_p99_g``
    99th percentile of ``|a|`` over the walking (g).
``heel_strike_g``
    Median over strides of the heel-strike peak: max ``|a|`` from the swing peak to 40 %
    of the median stride time after it (g).
``gyr_max_dps``
    Maximum ``|omega|`` over the walking (deg/s).
``gyr_f95_hz``
    The frequency below which 95 % of the power of ``|omega|`` (mean removed, Welch, 2 s
    segments) lies, over the walking (Hz).
``stance_min_dps``
    Median over strides of the minimum ``|omega|`` in the stride's detected stance (the
    seed's rule below; the quietest moment of stance, deg/s); exactly 0 for a sensor held
    still. (Over the whole stride it would find the shank's sagittal rate crossing zero
    in terminal swing.)
``stance_fraction``
    Share of the walking samples that the seed's stance rule (filtered acceleration
    magnitude deviation below 0.05 g; no rate gate) calls stance.
``stance_rate_dps``
    Median ``|omega|`` over those detected-stance samples (deg/s): how far the sensor
    turns while a zero-velocity update takes it to be still; times the sensor's height
    above the ankle it is the speed the update wrongly zeroes on a shank.
``stance_turn_cv``
    Over strides, the coefficient of variation (SD over mean, ddof 1) of the angle the
    sensor turns in the stride's detected stance (the integral of ``|omega|`` there): how
    much what a zero-velocity update wrongly zeroes varies from stride to stride, the
    source of a plain update's stride-to-stride spread on a shank.
``defects_per_10k``
    Duplicated rows plus missing samples per 10 000 rows, from the reader's report
    (``LegRecording.report``).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from scipy.signal import butter, find_peaks, resample_poly, sosfiltfilt, welch

from pipeline.constants import STANDARD_GRAVITY_M_S2
from pipeline.stance import detect_stance
from pipeline.types import LegRecording

__all__ = ["STATISTICS", "RealRange", "leg_statistics", "real_ranges", "stride_peaks"]

#: Statistic name -> (unit, what it is). The order is the report's.
STATISTICS: dict[str, tuple[str, str]] = {
    "acc_p99_g": ("g", "|acc| 99th percentile"),
    "heel_strike_g": ("g", "heel-strike peak, median"),
    "gyr_max_dps": ("deg/s", "|gyr| maximum"),
    "gyr_f95_hz": ("Hz", "95 % of |gyr| power below"),
    "stance_min_dps": ("deg/s", "per-stride minimum |gyr| in detected stance, median"),
    "stance_fraction": ("", "detected stance at 0.05 g"),
    "stance_rate_dps": ("deg/s", "|gyr| in detected stance, median"),
    "stance_turn_cv": ("", "angle turned in detected stance, CV over strides"),
    "defects_per_10k": ("/10k rows", "duplicated rows + missing samples"),
}

SEED_THRESHOLD_M_S2 = 0.05 * STANDARD_GRAVITY_M_S2
#: Every recording is compared at this rate: the lowest among the real ones (the Xsens
#: Awinda's 100 Hz, whose output is low-passed on the device).
COMMON_FS_HZ = 100.0


def stride_peaks(gyr_rad_s: np.ndarray, fs_hz: float) -> np.ndarray:
    """Sample indices of the swing peaks of ``|omega|`` that bound walking strides.

    Returns the peaks, in order, of the low-passed rate magnitude (6 Hz) above 40 % of
    its 99th percentile and at least 0.5 s apart.
    """
    r = np.linalg.norm(gyr_rad_s, axis=1)
    sos = butter(2, min(6.0, 0.4 * fs_hz) / (0.5 * fs_hz), output="sos")
    smooth = sosfiltfilt(sos, r)
    height = 0.4 * np.percentile(smooth, 99)
    peaks, _ = find_peaks(smooth, height=height, distance=max(1, int(0.5 * fs_hz)))
    return peaks


def _strides(peaks: np.ndarray, fs_hz: float) -> list[tuple[int, int]]:
    out = []
    for a, b in zip(peaks[:-1], peaks[1:], strict=True):
        if 0.6 <= (b - a) / fs_hz <= 2.5:
            out.append((int(a), int(b)))
    return out


def _resampled(x: np.ndarray, fs_hz: float, to_hz: float) -> np.ndarray:
    """``x`` at ``to_hz`` (polyphase, anti-aliased; unchanged when already there)."""
    frac = Fraction(to_hz / fs_hz).limit_denominator(1000)
    if frac == 1:
        return x
    return resample_poly(x, frac.numerator, frac.denominator, axis=0)


def leg_statistics(
    rec: LegRecording,
    fs_hz: float | None = None,
    common_fs_hz: float | None = COMMON_FS_HZ,
    exclude: np.ndarray | None = None,
) -> dict[str, float]:
    """The statistics of :data:`STATISTICS` for one leg recording.

    Parameters
    ----------
    rec:
        The recording (after the reader's repair; its ``report`` gives the defects).
    fs_hz:
        The rate (default the recording's nominal rate).
    common_fs_hz:
        Resample to this rate first (anti-aliased), so that recordings of different
        rates are compared at one bandwidth: a 100 Hz device low-passes its impacts,
        a 400 Hz one does not (default :data:`COMMON_FS_HZ`; None keeps the rate).
    exclude:
        ``(n,)`` bool over the recording's samples: a stride that holds any of them is not
        counted (turning strides, when the recording is compared with straight walking).

    Returns
    -------
    dict
        Statistic name -> value; NaN where the recording has fewer than 3 strides.
    """
    fs = float(fs_hz if fs_hz is not None else rec.fs_nominal_hz)
    acc, gyr = rec.acc_m_s2, rec.gyr_rad_s
    if common_fs_hz is not None:
        acc, gyr = _resampled(acc, fs, common_fs_hz), _resampled(gyr, fs, common_fs_hz)
        fs = float(common_fs_hz)
    acc_g = np.linalg.norm(acc, axis=1) / STANDARD_GRAVITY_M_S2
    gyr_dps = np.degrees(np.linalg.norm(gyr, axis=1))
    strides = _strides(stride_peaks(gyr, fs), fs)
    if exclude is not None:
        ex = np.asarray(exclude, dtype=bool)
        # each sample at the common rate takes the flag of the recording's sample it falls in
        idx = np.minimum(
            (np.arange(acc.shape[0]) * (ex.size / acc.shape[0])).astype(int), ex.size - 1
        )
        ex = ex[idx]
        strides = [(a, b) for a, b in strides if not ex[a:b].any()]
    out = dict.fromkeys(STATISTICS, float("nan"))
    rep = rec.report
    if rep is not None and rep.n_rows > 0:
        out["defects_per_10k"] = 1e4 * (rep.n_duplicates_removed + rep.n_missing) / rep.n_rows
    if len(strides) < 3:
        return out
    walk = np.zeros(acc_g.size, bool)
    for a, b in strides:
        walk[a:b] = True
    out["acc_p99_g"] = float(np.percentile(acc_g[walk], 99))
    out["gyr_max_dps"] = float(gyr_dps[walk].max())
    t_med = np.median([b - a for a, b in strides])
    hs = [acc_g[a : a + max(2, int(0.4 * t_med))].max() for a, _ in strides]
    out["heel_strike_g"] = float(np.median(hs))
    stance, _ = detect_stance(acc, fs, SEED_THRESHOLD_M_S2, gyr_threshold_rad_s=None)
    # each stride's angular rate in its detected stance
    in_st = [gyr_dps[a:b][stance[a:b]] for a, b in strides if stance[a:b].any()]
    if in_st:
        out["stance_min_dps"] = float(np.median([r.min() for r in in_st]))
    # spectrum over the walking strides, joined (each stride's mean removed)
    x = np.concatenate([gyr_dps[a:b] - gyr_dps[a:b].mean() for a, b in strides])
    f, p = welch(x, fs=fs, nperseg=min(x.size, int(2 * fs)))
    c = np.cumsum(p)
    out["gyr_f95_hz"] = float(f[np.searchsorted(c, 0.95 * c[-1])])
    out["stance_fraction"] = float(np.mean(stance[walk]))
    in_stance = stance & walk
    if in_stance.any():
        out["stance_rate_dps"] = float(np.median(gyr_dps[in_stance]))
    turned = np.array([r.sum() / fs for r in in_st])
    if turned.size >= 3 and turned.mean() > 0:
        out["stance_turn_cv"] = float(turned.std(ddof=1) / turned.mean())
    return out


@dataclass(frozen=True)
class RealRange:
    """The range one statistic spans over the real recordings of one mount."""

    low: float
    high: float
    n: int

    def contains(self, value: float) -> bool:
        """True when ``value`` lies inside ``[low, high]`` (NaN never does)."""
        return bool(np.isfinite(value) and self.low <= value <= self.high)


def real_ranges(stats: list[dict[str, float]]) -> dict[str, RealRange]:
    """Per statistic, the range over the recordings that have a finite value of it."""
    out = {}
    for key in STATISTICS:
        v = np.array([s[key] for s in stats], float)
        v = v[np.isfinite(v)]
        if v.size:
            out[key] = RealRange(float(v.min()), float(v.max()), int(v.size))
    return out
