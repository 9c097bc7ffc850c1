"""Effective sampling rate from a recording's own time stamps, and the samples it lost.

A cheap board's clock can be off its nominal rate by up to 0.5 %, and stride length from
double integration scales with the square of the sample period, so the rate is measured,
not assumed. Device and host time stamps carry it, but they also carry the logger's
defects: repeated stamps (a row written twice), lost samples, and jitter. Jitter is not
always small: a host that stamps samples on arrival stamps one late and the next early
(``pyshoe-vicon``: one stamp 2.75 ms late on a 5 ms period, the next step 2.15 ms), and a
host that reads a buffer now and then stamps samples in bunches (steps between 0 and
12 ms around a 5 ms period). A step of two periods is therefore no proof of a lost sample.

What tells a lost sample from jitter is what happens after it. Write every stamp as
``t_i = a + (i + c_i) T + e_i``: ``i`` the row, ``c_i`` the samples lost before row ``i``
(a non-decreasing integer), ``e_i`` the stamp's error. In periods, the row's implied
offset ``d_i = (t_i - t_0) / T - i = c_i + e_i``: a lost sample moves ``d`` up by one
for good, jitter moves it and it returns. :func:`find_lost_samples`:

1. reads the *level* of ``d`` over a window of ``w`` rows: its median, or a low
   percentile where that scatters clearly less (stamps taken on arrival are never early
   and often late: their lower edge is sharp). ``w`` (9 to 257 rows) grows with the
   scatter until two windows' levels differ by at most 0.08 period (SD), measured on the
   stamps themselves;
2. takes a first period (the median step for clean stamps, else the median over blocks
   of 16 rows) and corrects it by the tilt it leaves in ``d``: the mode of the contrasts
   below, which lost samples (a minority, all raising the contrast) do not move;
3. compares, at every step, the level of the ``w`` rows after it with the level of the
   ``w`` rows before it; where they differ by half a period (up or down; more near the
   ends, where fewer rows are compared and the comparison is noisier: see
   ``_EVIDENCE``), it measures the lasting change between windows of ``4 w`` rows on
   either side of the whole disturbed stretch. A rise of more than half a period (by
   the same rule), rounded, is the number of samples lost there; they are placed on the stretch's rows by a monotone fit of ``d`` (dynamic
   programming on the pinball loss of the same percentile). A late stamp, a
   late-then-early pair, a bunch, a stall that the host catches up with: all return,
   and nothing is inserted;
4. refits the period on the sample indices so found (Huber line) and repeats until
   nothing changes.

Comparing the stamps with their neighbours over a few dozen rows, never with one line
over the whole recording, keeps a clock that wanders from drifting the indices. Limits:
with stamps taken on arrival, a loss within about ``w`` rows of either end may not be
told from the jitter (it is then not filled), and where the stamps scatter by more than
a period the lost samples are placed within about ``w / 2`` rows of where they were
lost, not exactly. A stamp clock that steps (back, or by a fraction of a period) is not
a loss and is not corrected: the line's rate is then biased.

:func:`estimate_rate` then fits time against the sample index ``i + c_i`` with a Huber
line (jitter and odd stamps do not bias it) and gives the rate's standard error from the
fit's residuals, allowing for jitter that is correlated from stamp to stamp (sandwich
form, Newey-West weights): a calibrator can use it as the prior's width. It is
statistical only: the stamps' own clock is the time reference (a device's stamps share
its oscillator, a host's clock is off by its own tolerance, some ppm).

A sample counter, where a file has one, is authoritative: the readers take lost samples
from it, and :func:`estimate_rate` takes it as ``sample``, inferring nothing from the
stamps' steps.

The real x-io NGIMU recording (``xio-gait-tracking/short_walk.csv``, nominal 400 Hz) has a
median step of 2.5105 ms and its effective rate is 398.31273 +- 0.00002 Hz, 0.42 % below
nominal.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import InputError

__all__ = [
    "RateEstimate",
    "estimate_rate",
    "find_lost_samples",
    "index_steps",
    "GAP_FACTOR",
    "JUMP_PERIODS",
]

#: The step-only rule of :func:`index_steps`: a step longer than this many median steps
#: holds lost samples. Kept for callers of that function; the readers and
#: :func:`estimate_rate` use :func:`find_lost_samples`, which also looks at what follows.
GAP_FACTOR = 1.5

#: A change of the implied offset by this many periods (plus its noise), from the rows
#: before a step to the rows after it, is looked at as a possible loss; a lasting rise
#: of this much plus three SDs, rounded, is the number of lost samples.
JUMP_PERIODS = 0.5

#: Rows compared on each side of a step, fewest and most (odd); and the width from which
#: windows are widened for stamps that scatter.
_W_MIN, _W_MAX, _W_WIDE = 9, 257, 21
#: The window is chosen so that the noise of the comparison (SD) is at most this (periods).
_J_NOISE = 0.08
#: The lasting change is measured on windows this many times the comparison window.
_LEVEL_FACTOR = 4
#: Placing ``m`` lost samples on ``L`` rows by dynamic programming costs ``m L``; beyond
#: this they go, together, at the longest step.
_PLACE_MAX = 200_000
#: A change ``x`` (periods) with noise SD ``s`` counts as a loss where it exceeds
#: ``0.5 + _EVIDENCE s^2``: the choice between a level of 0 and of 1 with Gaussian noise
#: when a loss at a given step is 1000 times less likely than none (``ln 1000``). Half a
#: period in the middle of a recording; more near its ends, where fewer rows are compared.
_EVIDENCE = math.log(1000.0)


class RateEstimate(NamedTuple):
    """Result of :func:`estimate_rate`.

    Attributes
    ----------
    fs_hz:
        Effective sampling rate, the inverse slope of time against sample index (Hz).
    offset_s:
        Fitted time of the first kept sample (s), on the clock of the stamps.
    n_used:
        Stamps used in the fit (repeated stamps dropped).
    n_gaps:
        Places where samples were lost (between two kept stamps).
    n_duplicates:
        Stamps equal to the one before (dropped).
    residual_sd_s:
        Robust (1.4826 x median absolute deviation) spread of the fit residuals (s): the
        stamps' jitter.
    median_dt_s:
        Median of the positive steps between stamps (s).
    fs_se_hz:
        Standard error of ``fs_hz`` (Hz), from the residuals, allowing for jitter that is
        correlated between neighbouring stamps. ``nan`` with fewer than three stamps.
    n_missing:
        Samples lost in all (the sum over the gaps).
    window:
        Rows compared on each side of a step to tell a loss from jitter (grows with the
        jitter).
    """

    fs_hz: float
    offset_s: float
    n_used: int
    n_gaps: int
    n_duplicates: int
    residual_sd_s: float
    median_dt_s: float
    fs_se_hz: float = math.nan
    n_missing: int = 0
    window: int = _W_MIN


def index_steps(dt_s: np.ndarray, median_dt_s: float) -> np.ndarray:
    """Sample-index increment of each positive time step, by the step alone.

    A step counts as ``round(dt / median_dt)`` sample periods when it is longer than
    :data:`GAP_FACTOR` median steps, else one. This rule cannot tell a late stamp from a
    lost sample, nor read stamps that bunch; :func:`find_lost_samples` can. Kept for
    callers that want the plain rule.

    Parameters
    ----------
    dt_s:
        ``(m,)`` positive steps between successive stamps (s).
    median_dt_s:
        The median step (s).

    Returns
    -------
    ``(m,)`` int64 increments, each >= 1.
    """
    ratio = np.asarray(dt_s, dtype=np.float64) / median_dt_s
    steps = np.where(ratio > GAP_FACTOR, np.rint(ratio), 1.0)
    return np.maximum(steps, 1.0).astype(np.int64)


# --------------------------------------------------------------------------- the period


def _initial_period(t: np.ndarray) -> float:
    """A first sample period from strictly increasing stamps.

    Clean stamps (at least half of the steps within 25 % of the median step): the median
    step, which lost samples do not move. Stamps that bunch or jitter by a large part of a
    period: the median over blocks of 16 rows of the block's mean step, which averages
    the jitter and which a lost sample moves in its own block only.
    """
    dt = np.diff(t)
    med = float(np.median(dt))
    if np.mean(np.abs(dt / med - 1.0) < 0.25) >= 0.5:
        return med
    b = 16 if t.size >= 64 else max(1, t.size // 4)
    return float(np.median((t[b::b] - t[:-b:b][: t[b::b].size]) / b))


def _huber_line(
    x: np.ndarray, y: np.ndarray, max_iter: int = 100
) -> tuple[float, float, np.ndarray, float]:
    """Fit ``y = a + b x`` by iteratively reweighted least squares with Huber weights.

    The tuning constant is 1.345 robust standard deviations (95 % efficiency under
    Gaussian jitter); the robust SD (1.4826 x the median absolute deviation of the
    residuals) is taken afresh in the first three rounds and then held, so that a long
    recording costs few medians. Returns ``(a, b, residuals, c)``, ``c`` the Huber
    constant of the last weights (0 where the residuals' spread is 0: plain least
    squares).
    """
    w = np.ones_like(y)
    a = b = 0.0
    c = 0.0
    scale = 0.0
    for it in range(max_iter):
        sw = w.sum()
        xm = (w * x).sum() / sw
        ym = (w * y).sum() / sw
        dx = x - xm
        sxx = (w * dx * dx).sum()
        b_new = (w * dx * (y - ym)).sum() / sxx
        a_new = ym - b_new * xm
        r = y - a_new - b_new * x
        if it < 3:
            scale = 1.4826 * float(np.median(np.abs(r - np.median(r))))
        converged = abs(b_new - b) <= 1e-13 * abs(b_new) and abs(a_new - a) <= 1e-13 * max(
            abs(a_new), 1.0
        )
        a, b = a_new, b_new
        if scale == 0.0 or converged:
            break
        c = 1.345 * scale
        ar = np.abs(r)
        w = np.where(ar <= c, 1.0, c / np.maximum(ar, c))
    return a, b, y - a - b * x, c


def _slope_se(x: np.ndarray, r: np.ndarray, c: float) -> float:
    """Standard error of the Huber slope: sandwich form, Newey-West (Bartlett) over lags.

    ``x`` the regressor, ``r`` the residuals, ``c`` the Huber constant (0: least squares).
    The bandwidth is the larger of Newey-West's rule ``4 (n / 100)^(2/9)`` and ``n^(1/3)``,
    so jitter correlated over a few stamps (bunching, a late-then-early pair) is counted.
    """
    n = x.size
    if n < 3:
        return math.nan
    if c > 0.0:
        psi = np.clip(r, -c, c)
        dpsi = (np.abs(r) <= c).astype(np.float64)
        if dpsi.sum() < 2:
            psi, dpsi = r, np.ones_like(r)
    else:
        psi, dpsi = r, np.ones_like(r)
    xm = (dpsi * x).sum() / dpsi.sum()
    xt = x - xm
    denom = (dpsi * xt * xt).sum()
    u = xt * psi
    lags = int(max(4.0 * (n / 100.0) ** (2.0 / 9.0), n ** (1.0 / 3.0)))
    lags = min(lags, n - 1)
    # elementwise products, not BLAS dot: a threaded BLAS stalls on a busy machine
    v = float((u * u).sum())
    for lag in range(1, lags + 1):
        v += 2.0 * (1.0 - lag / (lags + 1.0)) * float((u[lag:] * u[:-lag]).sum())
    # Small-sample correction of a least-squares fit with two parameters.
    v *= n / max(n - 2, 1)
    return math.sqrt(max(v, 0.0)) / denom


# --------------------------------------------------------------------------- lost samples


def _jitter(d: np.ndarray) -> float:
    """Robust SD of the stamps' error (periods), from the steps (which lost samples, being
    few, do not move): 1.4826 x the median absolute deviation of the steps, / sqrt(2)."""
    if d.size < 3:
        return 0.0
    dd = np.diff(d)
    return _robust_sd(dd) / math.sqrt(2.0)


def _robust_sd(x: np.ndarray) -> float:
    return 1.4826 * float(np.median(np.abs(x - np.median(x)))) if x.size else 0.0


def _mode(x: np.ndarray) -> float:
    """Half-sample mode (Bickel): the densest value, which a minority of outliers on one
    side (the contrasts at lost samples, all near +1) does not move."""
    x = np.sort(np.asarray(x, dtype=np.float64))
    while x.size > 3:
        h = (x.size + 1) // 2
        j = int(np.argmin(x[h - 1 :] - x[: x.size - h + 1]))
        x = x[j : j + h]
    return float(np.median(x)) if x.size else 0.0


def _lower_sd(x: np.ndarray) -> tuple[float, float]:
    """``(centre, sd)`` of contrasts: the mode, and 1.4826 x the median distance below it
    (the side that lost samples, which only raise a contrast, leave clean)."""
    if x.size == 0:
        return 0.0, 0.0
    c = _mode(x)
    below = c - x[x <= c]
    return c, 1.4826 * float(np.median(below)) if below.size else 0.0


class _Scheme(NamedTuple):
    """How a window's level is read: ``w`` rows, the ``pct`` percentile of their offsets,
    and ``noise`` the SD (periods) of the difference of two such levels (full windows).
    ``jitter`` is the SD of one stamp's offset, ``shape`` the median less the ``pct``
    percentile of the offsets over a full window: a window of fewer than ``w // 2`` rows
    (near an end) is read by its median less ``shape``, as a low percentile of a few rows
    reads late."""

    w: int
    pct: float
    noise: float
    jitter: float = 0.0
    shape: float = 0.0


def _rank(size: int, pct: float) -> int:
    """The order statistic that is the ``pct`` percentile of ``size`` values (as
    :func:`scipy.ndimage.percentile_filter` takes it)."""
    return min(int(size * pct / 100.0), size - 1)


def _level(x: np.ndarray, pct: float) -> float:
    """The ``pct`` percentile of ``x`` as an order statistic; the median of an even count
    is the mean of the middle two (the upper one alone would read a late stamp of two
    at an end as a level)."""
    if pct == 50.0:
        return float(np.median(x))
    r = _rank(x.size, pct)
    return float(np.partition(x, r)[r])


def _levels_after(x: np.ndarray, w: int, pct: float) -> np.ndarray:
    """``out[j]`` = the ``pct`` percentile of ``x[j : j + w]``, windows cut at the end."""
    from scipy.ndimage import percentile_filter

    n = x.size
    out = np.empty(n)
    h = w // 2
    start = 0
    if n >= w:
        centred = percentile_filter(x, pct, size=w, mode="nearest")
        out[: n - w + 1] = centred[h : n - h]
        start = n - w + 1
    for j in range(start, n):
        out[j] = _level(x[j:], pct)
    return out


def _contrast(d: np.ndarray, w: int, pct: float) -> np.ndarray:
    """``J[i]`` for each step ``i`` (between rows ``i - 1`` and ``i``, ``i`` in 1..n-1):
    the level of ``d`` over the ``w`` rows from ``i`` less the level over the ``w`` rows
    before ``i`` (fewer at the ends). ``J[0]`` is 0."""
    n = d.size
    after = _levels_after(d, w, pct)
    before_rev = _levels_after(d[::-1], w, pct)  # before_rev[j]: the w rows up to row n-1-j
    j = np.zeros(n)
    j[1:] = after[1:] - before_rev[n - np.arange(1, n)]
    return j


def _scheme(d: np.ndarray) -> _Scheme:
    """Choose how to read levels from the stamps themselves.

    Clean stamps: the median over 9 rows, where two windows' levels scatter by at most
    ``_J_NOISE`` periods. Else, over 21 rows, the median or a lower percentile (25, then
    10) where its contrasts scatter less by a fifth (stamps taken on arrival, never early
    and often late, have a sharp lower edge); then the window is widened until the
    contrasts scatter by at most ``_J_NOISE`` (at most 257 rows), or no longer scatter
    less (lost samples, not jitter, then fill the windows).
    """
    n = d.size
    jitter = _jitter(d)
    if n < 4 * _W_MIN:  # too short to measure: the median, and the noise from the steps
        return _Scheme(_W_MIN, 50.0, 1.7725 * jitter / 3.0, jitter)
    # long recordings: measured on three stretches (start, middle, end), enough rows
    chunk = 5000
    parts = (
        [d] if n <= 3 * chunk else [d[:chunk], d[(n - chunk) // 2 : (n + chunk) // 2], d[-chunk:]]
    )

    def noise_of(w: int, pct: float) -> float:
        """SD of the contrasts of two full windows: below their mode, as lost samples
        only raise a contrast."""
        full = [_contrast(x, w, pct)[w : x.size - w + 1] for x in parts]
        return _lower_sd(np.concatenate(full))[1]

    # clean stamps: the median over the fewest rows
    pct, w, noise = 50.0, _W_MIN, noise_of(_W_MIN, 50.0)
    if noise > _J_NOISE and n >= 4 * _W_WIDE:
        # the median, unless a lower percentile scatters clearly less (by a fifth),
        # compared over windows wide enough for a 10 % percentile to be more than a minimum
        w, noise = _W_WIDE, noise_of(_W_WIDE, 50.0)
        for low in (25.0, 10.0):
            n_low = noise_of(_W_WIDE, low)
            if n_low < 0.8 * noise:
                pct, noise = low, n_low
        w_cap = max(min(_W_MAX, n // 4), _W_WIDE) | 1
        for _ in range(4):  # widen until the contrast is quiet enough (as 1/sqrt(w), roughly)
            if noise <= _J_NOISE or w >= w_cap:
                break
            wider = min(w_cap, max(w + 2, math.ceil(w * (noise / _J_NOISE) ** 2)) | 1)
            n_wider = noise_of(wider, pct)
            if n_wider > noise:
                break  # no quieter: lost samples, not jitter, fill the wider windows
            w, noise = wider, n_wider
    shape = 0.0
    if pct < 50.0:
        x = parts[0]
        if x.size >= w:
            shape = float(
                np.median(
                    _levels_after(x, w, 50.0)[: x.size - w + 1]
                    - _levels_after(x, w, pct)[: x.size - w + 1]
                )
            )
    return _Scheme(w, pct, noise, jitter, shape)


def _level_diff_sd(scheme: _Scheme, n_a, n_b) -> np.ndarray:
    """SD of the difference of the levels of ``n_a`` and ``n_b`` rows (periods), scaled
    from two full windows' as for medians (a floor of 0.01 period: stamps that are
    exactly regular)."""
    w = scheme.w
    na = np.maximum(np.asarray(n_a, float), 1.0)
    nb = np.maximum(np.asarray(n_b, float), 1.0)
    return max(scheme.noise, 0.01) * np.sqrt((1.0 / na + 1.0 / nb) * (w / 2.0))


def _window_level(x: np.ndarray, scheme: _Scheme) -> tuple[float, float]:
    """Level of a window of offsets and its SD (periods).

    A window of at least ``w // 2`` rows (or any, where the level is the median): its
    ``pct`` percentile, with the SD of a full window's level scaled as for medians. A
    shorter one (near an end): its median less the scheme's ``shape``, with the SD of a
    median of that many stamps.
    """
    w = scheme.w
    floor = 0.01 / math.sqrt(2.0)
    if scheme.pct >= 50.0 or x.size >= w // 2:
        sd = max(scheme.noise / math.sqrt(2.0), floor) * math.sqrt(w / x.size)
        return _level(x, scheme.pct), sd
    sd = max(1.2533 * scheme.jitter / math.sqrt(x.size), floor * math.sqrt(w / x.size))
    return float(np.median(x)) - scheme.shape, sd


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive ``(start, end)`` of each run of True."""
    m = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return [(int(s), int(e) - 1) for s, e in zip(edges[::2], edges[1::2], strict=True)]


def _place(y: np.ndarray, m: int, lo_level: float, hi_level: float, tau: float) -> np.ndarray:
    """Non-decreasing integers ``q`` in ``0..m`` (one per row of ``y``) that minimise the
    pinball loss at ``tau`` of ``y - level(q)``, ``level(q) = lo_level + q (hi_level -
    lo_level) / m`` (whose minimiser, for one level, is the ``tau`` quantile: the same
    reading of a level as the windows'). Dynamic programming."""
    if y.size == 0:
        return np.zeros(0, np.int64)
    levels = lo_level + np.arange(m + 1) * ((hi_level - lo_level) / m)
    u = y[:, None] - levels[None, :]  # (L, m+1)
    cost = np.where(u >= 0, tau * u, (tau - 1.0) * u)
    acc = cost[0].copy()
    arg = np.zeros(cost.shape, dtype=np.int64)  # best previous state for each state
    for r in range(1, y.size):
        # best over previous states <= q, taking the later state on ties
        best = np.minimum.accumulate(acc)
        idx = np.zeros(m + 1, dtype=np.int64)
        for q in range(1, m + 1):
            idx[q] = q if acc[q] <= best[q - 1] else idx[q - 1]
        arg[r] = idx
        acc = best + cost[r]
    q = np.empty(y.size, dtype=np.int64)
    q[-1] = int(np.argmin(acc))
    for r in range(y.size - 1, 0, -1):
        q[r - 1] = arg[r, q[r]]
    return q


def _lost_from_offsets(
    d: np.ndarray, scheme: _Scheme | None = None
) -> tuple[np.ndarray, np.ndarray, _Scheme]:
    """Lost samples from the implied offsets ``d`` (periods), see :func:`find_lost_samples`.

    Returns ``(positions, n_missing, scheme)``.
    """
    n = d.size
    none = np.zeros(0, np.int64)
    if scheme is None:
        scheme = _scheme(d)
    if n < 2:
        return none, none, scheme
    w, pct = scheme.w, scheme.pct
    jump = _contrast(d, w, pct)
    # half a period, more where the comparison is noisy (near the ends, where fewer
    # rows are compared): see _EVIDENCE
    steps = np.arange(n)
    sd = _level_diff_sd(scheme, np.minimum(steps, w), np.minimum(n - steps, w))
    need = JUMP_PERIODS + _EVIDENCE * sd * sd
    need[0] = np.inf
    runs = _runs(np.abs(jump) >= need)
    if not runs:
        return none, none, scheme
    # merge runs closer than w rows: their level windows would overlap
    regions = [list(runs[0])]
    for s, e in runs[1:]:
        if s - regions[-1][1] < w:
            regions[-1][1] = e
        else:
            regions.append([s, e])
    big = _LEVEL_FACTOR * w
    pos: list[int] = []
    cnt: list[int] = []
    for k, (s, e) in enumerate(regions):
        prev_end = regions[k - 1][1] if k else 0
        next_start = regions[k + 1][0] if k + 1 < len(regions) else n
        before = d[max(prev_end, s - big) : s]
        after = d[e : min(next_start, e + big)]
        (lo, sd_lo), (hi, sd_hi) = _window_level(before, scheme), _window_level(after, scheme)
        clear = JUMP_PERIODS + _EVIDENCE * (sd_lo * sd_lo + sd_hi * sd_hi)
        if hi - lo < clear:
            continue  # jitter that returned, a stamp clock that stepped back, or unclear
        m = max(int(np.rint(hi - lo)), 1)
        if m * (e - s + 1) > _PLACE_MAX:
            # a long break (a recording paused, a link down): all at the longest step
            inc = np.zeros(e - s + 1, np.int64)
            inc[int(np.argmax(np.diff(d[s - 1 : e + 1])))] = m
        else:
            q = _place(d[s:e], m, lo, hi, pct / 100.0)
            inc = np.diff(np.concatenate(([0], q, [m])))
        at = np.flatnonzero(inc)
        pos.extend((s + at).tolist())
        cnt.extend(inc[at].tolist())
    return np.asarray(pos, np.int64), np.asarray(cnt, np.int64), scheme


def _refine_period(t: np.ndarray, period: float) -> tuple[float, _Scheme]:
    """Correct a first period by the drift it leaves in the offsets, and choose the scheme.

    A period off by a fraction ``e`` tilts the offsets by ``-e`` per row, so that most
    contrasts (those with no lost sample between their windows) read ``-e w``: their
    mode. Lost samples raise a minority of contrasts by about one and do not move the
    mode, as they move a period fitted or averaged over the rows (by the fraction lost).
    """
    n = t.size
    rows = np.arange(n, dtype=np.float64)
    d = (t - t[0]) / period - rows
    scheme = _scheme(d)
    if n < 4 * scheme.w:
        return period, scheme
    w = scheme.w
    for _ in range(3):
        j = _contrast(d, w, scheme.pct)[w : n - w + 1]
        tilt = _mode(j) / w  # offsets per row
        period *= 1.0 + tilt
        d = (t - t[0]) / period - rows
        if abs(tilt) * 2 * _LEVEL_FACTOR * w < 0.01:
            break
    return period, scheme


#: Under this many level windows of rows, :func:`_detect` also tries the unrefined period.
_SHORT_WINDOWS = 6


def _detect(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float, int]:
    """Lost samples and the period of strictly increasing stamps.

    Returns ``(positions, n_missing, period_s, offset_s, w)``: the period from the
    Huber line through the stamps against their sample index, iterated until the lost
    samples found on it no longer change (at most four rounds).
    """
    first = _initial_period(t)
    period, scheme = _refine_period(t, first)
    out = _detect_from(t, period, scheme)
    if t.size < _SHORT_WINDOWS * scheme.w and period != first:
        # few rows: a loss can dominate the contrasts the refinement reads its drift from
        # (see _refine_period), and the first period is noisy; keep whichever of the two
        # starts leaves the lost samples that fit the stamps best (the smaller spread of
        # the line's residuals)
        other = _detect_from(t, first, scheme)
        if other[5] < out[5]:
            out = other
    return out[:5]


def _detect_from(t: np.ndarray, period: float, scheme: _Scheme):
    """:func:`_detect` from ``period``; also returns the robust SD of the line's residuals
    (periods) for the lost samples found."""
    n = t.size
    rows = np.arange(n, dtype=np.float64)
    found: tuple[np.ndarray, np.ndarray] | None = None
    offset = float(t[0])
    for _ in range(4):
        prev = period
        d = (t - t[0]) / period - rows
        pos, cnt, scheme = _lost_from_offsets(d, scheme)
        k = rows.copy()
        if pos.size:
            shift = np.zeros(n)
            shift[pos] = cnt
            k += np.cumsum(shift)
        k0, t0 = k.mean(), t.mean()
        # a few reweightings suffice here: the period only has to hold over a few windows
        a, b, r, _ = _huber_line(k - k0, t - t0, max_iter=8)
        period, offset = float(b), float(t0 + a - b * k0)
        same = found is not None and np.array_equal(found[0], pos) and np.array_equal(found[1], cnt)
        found = (pos, cnt)
        # stop when nothing changed, or when the new period moves the offsets by less
        # than 1 % of a period across the widest comparison (two level windows)
        drift = abs(b / prev - 1.0) * 2 * _LEVEL_FACTOR * scheme.w
        if same or drift < 0.01:
            break
    assert found is not None and scheme is not None
    spread = 1.4826 * float(np.median(np.abs(r - np.median(r)))) / period
    return found[0], found[1], period, offset, scheme.w, spread


def find_lost_samples(time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where samples were lost between strictly increasing time stamps, and how many.

    A lost sample is a lasting shift of the stamps by a whole period against their row
    count; a late stamp, a late-then-early pair, a bunch of stamps or a stall that the
    host catches up with is jitter and returns (see the module's description).

    Parameters
    ----------
    time_s:
        ``(n,)`` strictly increasing stamps (s).

    Returns
    -------
    positions:
        ``(m,)`` int64, index of the stamp that follows each gap.
    n_missing:
        ``(m,)`` int64, samples lost before it (each >= 1).
    """
    t = np.asarray(time_s, dtype=np.float64).ravel()
    if t.size < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pos, cnt, _, _, _ = _detect(t)
    return pos, cnt


def estimate_rate(time_s: np.ndarray, *, sample: np.ndarray | None = None) -> RateEstimate:
    """Estimate the effective sampling rate from time stamps.

    Repeated stamps are dropped; every kept stamp gets its sample index (its row, plus
    the samples lost before it by :func:`find_lost_samples`, or the counter ``sample``
    where given); then time is fitted against index by a Huber-weighted line, so jitter
    and a few odd stamps do not bias it, and its standard error is taken from the
    residuals.

    Parameters
    ----------
    time_s:
        ``(n,)`` time stamps in seconds, non-decreasing (equal neighbours allowed).
    sample:
        ``(n,)`` optional sample counter of the same rows (one count per sample period):
        authoritative, nothing is inferred from the stamps' steps.

    Returns
    -------
    RateEstimate

    Raises
    ------
    InputError
        Fewer than two distinct finite stamps, or a stamp earlier than the one before.
    """
    t = np.asarray(time_s, dtype=np.float64).ravel()
    if not np.isfinite(t).all():
        i = int(np.argmax(~np.isfinite(t)))
        raise InputError(
            f"time stamps: sample {i} is {float(t[i])!r}; remove or repair non-finite stamps"
        )
    dt = np.diff(t)
    if (dt < 0).any():
        i = int(np.argmax(dt < 0)) + 1
        raise InputError(
            f"time stamps: sample {i} ({float(t[i])!r} s) is earlier than the one before ({float(t[i - 1])!r} s);"
            " sort the rows or fix the clock"
        )
    keep = np.concatenate(([True], dt > 0))
    n_dup = int((~keep).sum())
    tk = t[keep]
    if tk.size < 2:
        raise InputError("time stamps: need at least two distinct stamps to estimate a rate")
    median_dt = float(np.median(np.diff(tk)))
    if sample is not None:
        s = np.asarray(sample, dtype=np.float64).ravel()
        if s.shape != t.shape:
            raise InputError(
                f"time stamps: the sample counter has {s.size} values for {t.size} stamps"
            )
        k = s[keep] - s[keep][0]
        if not (np.diff(k) > 0).all():
            raise InputError("time stamps: the sample counter must increase where the stamps do")
        inc = np.diff(k)
        n_gaps, n_missing, w = int((inc > 1).sum()), int((inc - 1).sum()), 0
    else:
        pos, cnt, _, _, w = _detect(tk)
        k = np.arange(tk.size, dtype=np.float64)
        if pos.size:
            shift = np.zeros(tk.size)
            shift[pos] = cnt
            k += np.cumsum(shift)
        n_gaps, n_missing = int(pos.size), int(cnt.sum())
    # Centre both axes: seconds-long recordings of 1e5 samples keep full precision.
    k0, t0 = k.mean(), tk.mean()
    a, b, r, c = _huber_line(k - k0, tk - t0)
    resid_sd = float(1.4826 * np.median(np.abs(r - np.median(r))))
    se_b = _slope_se(k - k0, r, c)
    return RateEstimate(
        fs_hz=float(1.0 / b),
        offset_s=float(t0 + a - b * k0),
        n_used=int(tk.size),
        n_gaps=n_gaps,
        n_duplicates=n_dup,
        residual_sd_s=resid_sd,
        median_dt_s=median_dt,
        fs_se_hz=float(se_b / (b * b)),
        n_missing=n_missing,
        window=int(w),
    )
