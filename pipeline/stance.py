"""Stance detection: a threshold on the filtered acceleration magnitude.

As in Madgwick's gait-tracking script (adopted by the seed): ``|a|`` -> first-order
Butterworth high-pass at 0.001 Hz, zero phase -> absolute value -> first-order low-pass
at 5 Hz, zero phase -> stance where the result is below the leg's threshold.

Edge handling
-------------
A zero-phase filter needs values beyond the ends. MATLAB's ``filtfilt`` (the seed's
environment) extends the signal by an odd reflection of ``3 * (order)`` = 3 samples for a
first-order filter and starts each pass from the filter's steady state for the first
value; scipy's ``filtfilt`` does the same with 6 samples by default. With a 0.001 Hz
high-pass (time constant 160 s, much longer than a walk) the forward-backward pass
subtracts, in effect, a constant baseline ``2 x[n-1] - x[n-1-pad]`` set by single samples
at the end of the recording. On the real x-IMU files (rest noise of ``|a|`` about
0.12 m/s^2 SD) that baseline is off by up to 0.4 m/s^2, 80 % of the seed's threshold:
whether a recording starts in stance, and how many stances are found, depends on one
noisy sample and on the padding (MATLAB 3, scipy 6; measured in ``tests/test_stages.py``).

gaitcal's default, ``"rest"``, takes that baseline for what it is meant to be, the
sensor's own reading at rest: ``|a|`` minus its rest level (the median of ``|a|`` over the
quietest 0.25 s windows of the recording, the lowest tenth by standard deviation), then
rectified and low-passed with the same 5 Hz filter, whose ends are extended by the rest
level of its input. On recordings that start and end at rest this is the seed's filter
in effect (x-IMU straight walk, NGIMU loop: the same stance periods, 0.1 to 0.2 % of
samples decided differently); on long or continuous walks it is not: there the 0.001 Hz
high-pass has time to settle on the mean of ``|a|`` while walking, which exceeds the rest
reading (``E|a| >= |E a|``), and stance is lost (gaitmap MS file, 68 s of walking: 5
stance periods with the high-pass, 40 without; a 10-minute walk: under 1 % of samples in
stance). ``"matlab"`` (3 samples of odd reflection, as MATLAB's ``filtfilt`` for a first-
order filter: the seed's environment) and ``"scipy"`` (6 samples, scipy's default) run
the seed's high-pass and are kept for reproducing the seed.

The angular rate
----------------
The acceleration magnitude stays near 1 g while a sensor turns about a vertical axis or
rolls over the heel or the toes, so the magnitude alone takes such motion for stance
(on the real recordings: 100-300 deg/s of rotation inside "stance"). gaitcal's default
also gates stance on the rate (``gyr_threshold_rad_s``; the setting
``stationary_gyr_rad_s``, 80 deg/s): ``|omega - bias|`` low-passed by the same 5 Hz
filter (:func:`filtered_rate`) must be below it. A shank pivots over the ankle in stance at
10-50 deg/s, under the gate. ``None`` is the seed's rule (no gate).

Still samples
-------------
Stance is where the velocity update applies; it is not still enough for the gyroscope
bias or the initial attitude (a foot shifting weight is in stance). :func:`detect_still`
finds the samples where both sensors are really at rest, independently of the stance
threshold; :mod:`pipeline.orientation` takes the bias and the initial rest from them.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from scipy import signal

from .constants import STANDARD_GRAVITY_M_S2
from .params import DEFAULTS

__all__ = [
    "row_sumsq",
    "row_norms",
    "PADLEN",
    "butter1",
    "filtfilt",
    "rest_level",
    "filtered_magnitude",
    "filtered_rate",
    "detect_stance",
    "StanceInfo",
    "detect_still",
    "runs",
    "swing_edges",
]


def butter1(cutoff_hz: float, fs_hz: float, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """First-order Butterworth ``(b, a)`` by the bilinear transform with pre-warping.

    Equal to ``scipy.signal.butter(1, 2 * cutoff_hz / fs_hz, kind)``; written out so that
    the JAX twin uses the very same closed form with a traced ``fs_hz``.
    """
    k = np.tan(np.pi * cutoff_hz / fs_hz)
    a = np.array([1.0, (k - 1.0) / (k + 1.0)])
    if kind == "low":
        b = np.array([k, k]) / (1.0 + k)
    elif kind == "high":
        b = np.array([1.0, -1.0]) / (1.0 + k)
    else:
        raise ValueError(f"kind must be 'low' or 'high', got {kind!r}")
    return b, a


#: Samples of extension at each end of the zero-phase filters, per edge mode: constant
#: extension in ``"rest"`` mode (any number gives the same result for a first-order filter
#: started in steady state; 3 keeps it equal in size to MATLAB's), odd reflection of 3
#: (MATLAB's ``filtfilt``) or 6 (scipy's default) samples in the seed's modes.
PADLEN = {"rest": 3, "matlab": 3, "scipy": 6}
REST_WINDOW_S = 0.25


def rest_level(x: np.ndarray, fs_hz: float, window_s: float = REST_WINDOW_S) -> float:
    """Median of ``x`` over its quietest windows (lowest tenth by standard deviation)."""
    w = max(2, int(round(window_s * fs_hz)))
    k = x.shape[0] // w
    if k < 1:
        return float(np.median(x))
    win = x[: k * w].reshape(k, w)
    sd = win.std(axis=1)
    quiet = win[sd <= np.quantile(sd, 0.1)]
    return float(np.median(quiet))


def filtfilt(
    b: np.ndarray, a: np.ndarray, x: np.ndarray, edge: str = "rest", level: float | None = None
) -> np.ndarray:
    """Zero-phase filtering with the edge handling named by ``edge`` (see module doc).

    For ``"rest"``, ``level`` is the constant the signal is extended with.
    """
    n = x.shape[0]
    if edge == "rest":
        if level is None:
            raise ValueError("edge='rest' needs the extension level")
        pad = np.full(PADLEN["rest"], level)
        ext = np.concatenate([pad, x, pad])
        zi = signal.lfilter_zi(b, a)
        if b.shape == a.shape == (2,) and a[0] == 1.0:  # every filter of the pipeline
            y = _filtfilt1(float(b[0]), float(b[1]), float(a[1]), ext, float(zi[0]))
        else:
            y = signal.lfilter(b, a, ext, zi=zi * ext[0])[0]
            y = signal.lfilter(b, a, y[::-1], zi=zi * y[-1])[0][::-1]
        return y[PADLEN["rest"] : -PADLEN["rest"]]
    padlen = min(PADLEN[edge], n - 1)
    return signal.filtfilt(b, a, x, padtype="odd", padlen=padlen)


@numba.njit(cache=True)
def _filtfilt1(b0, b1, a1, x, zi):
    """A first-order filter (``a[0]`` = 1) run forwards from the state ``zi * x[0]``, then
    backwards from ``zi`` times the forward pass's last output: the two
    ``scipy.signal.lfilter`` calls of :func:`filtfilt`'s rest mode in one compiled loop
    (the same transposed direct form, step for step, so the same floats)."""
    n = x.shape[0]
    y = np.empty(n)
    z = zi * x[0]
    for i in range(n):
        y[i] = b0 * x[i] + z
        z = b1 * x[i] - a1 * y[i]
    z = zi * y[n - 1]
    for i in range(n - 1, -1, -1):
        v = y[i]
        y[i] = b0 * v + z
        z = b1 * v - a1 * y[i]
    return y


class StanceInfo(NamedTuple):
    """Diagnostics of stance detection (outputs apart from the stance mask)."""

    magnitude_m_s2: np.ndarray
    """The filtered magnitude deviation that was thresholded, ``(n,)``."""
    edge_deviation_m_s2: tuple[float, float]
    """``| |a| - g |`` averaged over the first and last 0.1 s: large when a recording
    starts or ends in motion (the high-pass baseline is then unreliable)."""
    rate_rad_s: np.ndarray | None = None
    """The filtered angular rate that was thresholded, ``(n,)``, where the rate gates
    stance (:func:`filtered_rate`), else None."""
    threshold_m_s2: float | None = None
    """Where not None, the threshold the stance was decided at instead of the one asked
    for (:mod:`pipeline.threshold`)."""
    raised: object | None = None
    """Where the threshold was raised, :class:`pipeline.threshold.Raise`."""


def filtered_magnitude(
    acc_m_s2: np.ndarray,
    fs_hz: float,
    *,
    hp_cutoff_hz: float = DEFAULTS.hp_cutoff_hz,
    lp_cutoff_hz: float = DEFAULTS.lp_cutoff_hz,
    edge: str = DEFAULTS.filter_edge,
) -> np.ndarray:
    """Filtered acceleration-magnitude deviation ``m_t`` in m/s^2, shape ``(n,)``.

    With ``edge="rest"`` the deviation is ``| |a| - rest level |`` (see the module) and
    the low-pass input is extended by its own rest level; otherwise the seed's high-pass.
    """
    mag = row_norms(acc_m_s2)
    if edge == "rest":
        hp = np.abs(mag - rest_level(mag, fs_hz))
    else:
        b, a = butter1(hp_cutoff_hz, fs_hz, "high")
        hp = np.abs(filtfilt(b, a, mag, edge))
    b, a = butter1(lp_cutoff_hz, fs_hz, "low")
    level = rest_level(hp, fs_hz) if edge == "rest" else None
    return filtfilt(b, a, hp, edge, level)


def filtered_rate(
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    *,
    bias_rad_s: np.ndarray,
    lp_cutoff_hz: float = DEFAULTS.lp_cutoff_hz,
) -> np.ndarray:
    """Filtered angular rate ``|omega - bias|`` in rad/s, shape ``(n,)``: the low-pass of
    the stance magnitude (first order, ``lp_cutoff_hz``, zero phase), its ends extended
    by the rate's own rest level (:func:`rest_level`) whatever the edge mode."""
    r = _magnitude(np.ascontiguousarray(gyr_rad_s - bias_rad_s, dtype=np.float64))
    b, a = butter1(lp_cutoff_hz, fs_hz, "low")
    return filtfilt(b, a, r, "rest", rest_level(r, fs_hz))


def detect_stance(
    acc_m_s2: np.ndarray,
    fs_hz: float,
    threshold_m_s2: float,
    *,
    hp_cutoff_hz: float = DEFAULTS.hp_cutoff_hz,
    lp_cutoff_hz: float = DEFAULTS.lp_cutoff_hz,
    edge: str = DEFAULTS.filter_edge,
    gyr_rad_s: np.ndarray | None = None,
    gyr_threshold_rad_s: float | None = DEFAULTS.stationary_gyr_rad_s,
    gyr_bias_rad_s: np.ndarray | None = None,
) -> tuple[np.ndarray, StanceInfo]:
    """Stance mask ``(n,)`` bool and diagnostics.

    Parameters
    ----------
    acc_m_s2:
        ``(n, 3)`` specific force in the sensor frame.
    fs_hz:
        Rate used for the filter cutoffs (the effective rate).
    threshold_m_s2:
        Stance where the filtered magnitude deviation is below it (seed: 0.05 g).
    gyr_rad_s, gyr_threshold_rad_s, gyr_bias_rad_s:
        Where the rate ``(n, 3)`` and a threshold are given, stance also needs the
        filtered rate (:func:`filtered_rate`, about ``gyr_bias_rad_s``, default 0) below
        the threshold.
    """
    m = filtered_magnitude(
        acc_m_s2, fs_hz, hp_cutoff_hz=hp_cutoff_hz, lp_cutoff_hz=lp_cutoff_hz, edge=edge
    )
    k = max(1, int(round(0.1 * fs_hz)))
    dev = tuple(
        float(np.mean(np.abs(np.linalg.norm(end, axis=1) - STANDARD_GRAVITY_M_S2)))
        for end in (acc_m_s2[:k], acc_m_s2[-k:])
    )
    stance = m < threshold_m_s2
    rate = None
    if gyr_rad_s is not None and gyr_threshold_rad_s is not None:
        bias = np.zeros(3) if gyr_bias_rad_s is None else gyr_bias_rad_s
        rate = filtered_rate(gyr_rad_s, fs_hz, bias_rad_s=bias, lp_cutoff_hz=lp_cutoff_hz)
        stance &= rate < gyr_threshold_rad_s
    return stance, StanceInfo(m, dev, rate)


@numba.njit(cache=True)
def _sumsq(x):
    n = x.shape[0]
    out = np.empty(n)
    for t in range(n):
        out[t] = x[t, 0] * x[t, 0] + x[t, 1] * x[t, 1] + x[t, 2] * x[t, 2]
    return out


def row_sumsq(x: np.ndarray) -> np.ndarray:
    """``(n,)``: the squared norm of each row of ``x`` ``(n, 3)`` (compiled: on the
    hour-long recordings of the benchmark several times faster than
    ``np.einsum("ij,ij->i", x, x)``, which it equals to the last bit or so)."""
    return _sumsq(np.ascontiguousarray(x, dtype=np.float64))


def row_norms(x: np.ndarray) -> np.ndarray:
    """``(n,)``: the norm of each row of ``x`` ``(n, 3)`` (see :func:`row_sumsq`)."""
    return _magnitude(np.ascontiguousarray(x, dtype=np.float64))


@numba.njit(cache=True)
def _magnitude(x):
    """``|x|`` of each row of ``x`` ``(n, 3)``."""
    n = x.shape[0]
    out = np.empty(n)
    for t in range(n):
        out[t] = np.sqrt(x[t, 0] * x[t, 0] + x[t, 1] * x[t, 1] + x[t, 2] * x[t, 2])
    return out


@numba.njit(cache=True)
def _window_stats(gyr, mag, level, w):
    """Over the windows ``[i, i + w)``, ``i = 0 .. n - w``: the mean rate ``(k, 3)`` (about
    the first sample's, so that the running sums of squares stay small), the sum of the
    three axes' variances ``(k,)``, and the mean of ``| mag - level |`` ``(k,)``."""
    n = gyr.shape[0]
    k = n - w + 1
    mean = np.empty((k, 3))
    var = np.empty(k)
    dmean = np.empty(k)
    g0 = gyr[0]
    s = np.zeros(3)
    s2 = np.zeros(3)
    sd = 0.0
    for t in range(w):
        for a in range(3):
            d = gyr[t, a] - g0[a]
            s[a] += d
            s2[a] += d * d
        sd += abs(mag[t] - level)
    for i in range(k):
        if i > 0:
            j, o = i + w - 1, i - 1
            for a in range(3):
                dj, do = gyr[j, a] - g0[a], gyr[o, a] - g0[a]
                s[a] += dj - do
                s2[a] += dj * dj - do * do
            sd += abs(mag[j] - level) - abs(mag[o] - level)
        v = 0.0
        for a in range(3):
            m = s[a] / w
            mean[i, a] = m
            v += max(s2[a] / w - m * m, 0.0)
        var[i] = v
        dmean[i] = sd / w
    return mean, var, dmean


@numba.njit(cache=True)
def _still_windows(mean, var, dmean, resting, gyr_max, acc_max):
    """Windows whose rate is within ``gyr_max`` (RMS) of ``resting`` and ``|a|`` within
    ``acc_max`` of its rest level."""
    k = var.shape[0]
    ok = np.empty(k, dtype=np.bool_)
    g2 = gyr_max * gyr_max
    for i in range(k):
        d = 0.0
        for a in range(3):
            e = mean[i, a] - resting[a]
            d += e * e
        ok[i] = dmean[i] <= acc_max and var[i] + d <= g2
    return ok


@numba.njit(cache=True)
def _covered(ok, n, w):
    """``(n,)``: sample ``j`` is covered by the middle half of a window ``[i, i + w)`` with
    ``ok[i]`` (``i`` in ``[j - w + 1 + q, j - q]``, ``q = w // 4``: a run's first and last
    quarter window, where the motion around it fades in and out, is left out), or by the
    first or last window's outer quarter at the recording's own ends."""
    q = w // 4
    k = ok.shape[0]
    edges = np.zeros(n + 1, dtype=np.int64)  # +1 where a covered span starts, -1 after it
    for i in range(k):
        if ok[i]:
            edges[0 if i == 0 else i + q] += 1
            edges[n if i == k - 1 else i + w - q] -= 1
    out = np.empty(n, dtype=np.bool_)
    c = 0
    for j in range(n):
        c += edges[j]
        out[j] = c > 0
    return out


def detect_still(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    *,
    window_s: float = DEFAULTS.still_window_s,
    gyr_rad_s_max: float = DEFAULTS.still_gyr_rad_s,
    acc_m_s2_max: float = DEFAULTS.still_acc_m_s2,
) -> np.ndarray:
    """Samples where the sensor is really still, ``(n,)`` bool: those covered by the
    middle half of a window of ``window_s`` in which both sensors are at rest.

    Stance (:func:`detect_stance`) looks at the acceleration magnitude alone, which stays
    near 1 g while a foot shifts weight or rolls slowly in mid-stance, and while a shank
    pivots over the ankle; the gyroscope bias and the initial attitude need more: a window
    is still when

    - the angular rate stays within ``gyr_rad_s_max`` of the recording's resting rate
      (RMS over the window, the three axes together: ``sqrt(sum of the axes' variances +
      |window mean - resting rate|^2)``), so that a slow steady rotation, whose rate
      varies little, is not taken for rest; the resting rate is the median window mean
      of the windows whose rate varies by less than ``gyr_rad_s_max`` (the long rests
      dominate it: a recording that turns smoothly for longer than it rests in total
      would have its turn taken for the rest), and
    - ``|a|`` stays within ``acc_m_s2_max`` of its rest level (the mean absolute
      deviation over the window; rest level as in :func:`rest_level`).

    The thresholds do not depend on the stance threshold, so what is still is a property
    of the recording (and of the rate, through the window length) alone. No sample is
    still where no window qualifies, as on a recording that never rests.
    """
    n = acc_m_s2.shape[0]
    w = max(2, int(round(window_s * fs_hz)))
    if n < w:
        return np.zeros(n, dtype=bool)
    mag = _magnitude(np.ascontiguousarray(acc_m_s2, dtype=np.float64))
    gyr = np.ascontiguousarray(gyr_rad_s, dtype=np.float64)
    m, var, dmean = _window_stats(gyr, mag, rest_level(mag, fs_hz), w)
    cand = np.flatnonzero((dmean <= acc_m_s2_max) & (var <= gyr_rad_s_max**2))
    if cand.size == 0:
        return np.zeros(n, dtype=bool)
    # neighbouring windows overlap by all but a sample: every quarter window is enough
    resting = np.median(m[cand[:: max(1, w // 4)]], axis=0)
    ok = _still_windows(m, var, dmean, resting, gyr_rad_s_max, acc_m_s2_max)
    return _covered(ok, n, w)


def runs(mask: np.ndarray) -> np.ndarray:
    """``(k, 2)`` start (inclusive) and end (exclusive) indices of the True runs of ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.flatnonzero(m[1:] != m[:-1])
    return d.reshape(-1, 2)


#: A stance sample this far (s) or farther from the stance around a swing is in the
#: swing (:func:`swing_edges`).
SWING_EDGE_SEP_S = 0.05


def swing_edges(
    magnitude: np.ndarray,
    rate: np.ndarray | None,
    gyr_threshold_rad_s: float | None,
    stance: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    fs_hz: float,
) -> np.ndarray:
    """Per stride, the stance threshold (m/s^2) at which an extra stance segment would
    appear inside its swing: the lowest filtered magnitude (:func:`filtered_magnitude`)
    over the swing (the longest run of ``~stance`` in ``[start, end)``) at a sample at
    least :data:`SWING_EDGE_SEP_S` from its ends that a higher one separates from both
    (so that stance there would be a segment of its own, not the stance around the swing
    growing), where the rate gate lets stance be (``rate`` below
    ``gyr_threshold_rad_s``: a gated sample separates too); ``inf`` where no threshold
    would.

    Above its edge a stride gets a zero-velocity update while the leg swings, and its
    length drops off a cliff (paper preset seed 102, S01 right: at a threshold of 1.10
    m/s^2 one stride of T03 got a 30 ms stance 0.12 s into its swing and read -12 %). A
    threshold fitted close under the lowest edge of the fitting strides holds for them
    and not for a recording that moves a little differently
    (:func:`calib.calibrate.rounds.threshold_margin` keeps a margin from it).
    """
    m = np.asarray(magnitude, dtype=np.float64)
    allowed = np.ones(m.shape[0], bool)
    if rate is not None and gyr_threshold_rad_s is not None:
        allowed = np.asarray(rate) < gyr_threshold_rad_s
    v = np.where(allowed, m, np.inf)
    sep = max(1, int(round(SWING_EDGE_SEP_S * fs_hz)))
    out = np.full(len(starts), np.inf)
    for k, (s, e) in enumerate(zip(np.asarray(starts), np.asarray(ends), strict=True)):
        gaps = runs(~np.asarray(stance[s:e], dtype=bool))
        if not gaps.size:
            continue
        g0, g1 = gaps[np.argmax(gaps[:, 1] - gaps[:, 0])]
        w = v[s + g0 : s + g1]
        if w.size <= 2 * sep:
            continue
        before = np.concatenate([[-np.inf], np.maximum.accumulate(w)[:-1]])
        after = np.concatenate([np.maximum.accumulate(w[::-1])[::-1][1:], [-np.inf]])
        alone = (w < before) & (w < after)
        alone[:sep] = alone[-sep:] = False
        if alone.any():
            out[k] = float(w[alone].min())
    return out
