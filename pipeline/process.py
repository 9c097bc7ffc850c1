"""The runtime pipeline, stage by stage, for one leg, a trial and a study.

``process_leg`` runs stance -> orientation -> integration -> events -> strides on one
recording. Long recordings are cut into walking bouts at rests of at least
``bout_rest_s``; each bout is processed on its own (its own initial rest, its own drift
removal), so that no more than one bout's intermediate arrays exist at once, and its
positions continue from where the previous bout ended.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from .clipping import (
    FULL_SCALES_DEG_S,
    FULL_SCALES_G,
    SATURATION_ACC_M_S2,
    SATURATION_GYR_RAD_S,
    clipped,
    restore_clipped,
)
from .constants import DEG2RAD, STANDARD_GRAVITY_M_S2
from .errors import InputError
from .events import acc_magnitude_feature, initial_contacts, jerkage
from .integration import earth_acceleration, integrate, pivot_velocity, yaw_rate
from .orientation import estimate_orientation, gyro_bias, run_attitudes
from .params import DEFAULTS, LegParams
from .pivot import filtered_at, pivot_design, pivot_solve, quantile_linear
from .stance import detect_stance, detect_still, runs
from .strides import TURN_DEG, Strides, extract_strides, stride_points, swing_interior
from .threshold import raised_threshold

__all__ = [
    "LegResult",
    "process_leg",
    "walking_bouts",
    "pivot_vector",
    "estimate_pivot_vector",
    "PIVOT_RADIUS_RANGE_M",
    "SATURATION_ACC_M_S2",
    "SATURATION_GYR_RAD_S",
    "clipped",
    "quantile_linear",
    "stance_threshold",
]


class LegResult(NamedTuple):
    """Outputs of the pipeline for one leg (arrays over the leg's samples)."""

    strides: Strides
    contacts: np.ndarray
    position_m: np.ndarray
    stance: np.ndarray
    feature: np.ndarray
    fs_hz: float
    bouts: np.ndarray
    """``(k, 2)`` sample ranges ``[start, end)`` processed as separate bouts."""
    warnings: tuple[str, ...]
    pivot_r_m: tuple = ()
    """Per bout, the ``(3,)`` ankle-to-sensor vector the pivot-aware update used (sensor
    frame; empty for the plain update)."""
    swing: np.ndarray | None = None
    """``(n,)`` bool: the inside of each stride's swing, where the stance detector's
    runs are not zero-velocity periods (:func:`pipeline.strides.swing_interior`);
    ``stance`` is without them."""
    stationary_threshold_m_s2: float | None = None
    """The stance threshold used: the settings' own, or raised for this recording
    (:mod:`pipeline.threshold`; the largest where the pieces of a split recording
    differ)."""


def still_samples(
    acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, fs_hz: float, p: LegParams
) -> np.ndarray:
    """:func:`pipeline.stance.detect_still` with the settings of ``p``: the samples the
    gyroscope bias and the initial attitude are taken from."""
    return detect_still(
        acc_m_s2,
        gyr_rad_s,
        fs_hz,
        window_s=p.still_window_s,
        gyr_rad_s_max=p.still_gyr_rad_s,
        acc_m_s2_max=p.still_acc_m_s2,
    )


def stance_signals(
    acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, fs_hz: float, p: LegParams, inserted=None
):
    """What stance is decided on, as :func:`process_leg` computes it over the whole
    recording: ``(stance, filtered magnitude, filtered rate or None)``
    (:func:`pipeline.stance.detect_stance` about the gyroscope bias of the still samples).
    For :func:`pipeline.stance.swing_edges`."""
    _, _, stance, info = _stance_of(acc_m_s2, gyr_rad_s, fs_hz, p, inserted)
    return stance, info.magnitude_m_s2, info.rate_rad_s


def stance_threshold(
    acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, fs_hz: float, p: LegParams, inserted=None
) -> float:
    """The threshold (m/s^2) :func:`process_leg` decides stance at on this recording (one
    piece: no gap that splits it): ``p``'s own, or raised where ``p.threshold_raise``
    and the recording's stances need it (:mod:`pipeline.threshold`)."""
    if not p.threshold_raise:
        return float(p.stationary_threshold_m_s2)
    if clipped(gyr_rad_s, fs_hz, FULL_SCALES_DEG_S, DEG2RAD, SATURATION_GYR_RAD_S).any():
        gyr_rad_s = restore_clipped(gyr_rad_s, fs_hz)
    _, _, _, info = _stance_of(acc_m_s2, gyr_rad_s, fs_hz, p, inserted)
    return float(
        p.stationary_threshold_m_s2 if info.threshold_m_s2 is None else info.threshold_m_s2
    )


def _stance_of(acc_m_s2, gyr_rad_s, fs_hz, params: LegParams, inserted):
    """``(still, gyroscope bias, stance, StanceInfo)``: the still samples (none in a filled
    gap), the bias from them, and stance gated on the rate about that bias."""
    still = still_samples(acc_m_s2, gyr_rad_s, fs_hz, params)
    if inserted is not None and inserted.any():
        still = still & ~inserted  # a filled gap is not a rest: no bias from it
    bias = gyro_bias(gyr_rad_s, still)
    thr = params.stationary_threshold_m_s2
    stance, info = detect_stance(
        acc_m_s2,
        fs_hz,
        thr,
        hp_cutoff_hz=params.hp_cutoff_hz,
        lp_cutoff_hz=params.lp_cutoff_hz,
        edge=params.filter_edge,
        gyr_rad_s=gyr_rad_s,
        gyr_threshold_rad_s=params.stationary_gyr_rad_s,
        gyr_bias_rad_s=bias,
    )
    if params.threshold_raise:
        up = raised_threshold(info.magnitude_m_s2, gyr_rad_s - bias, fs_hz, thr)
        if up.raised:
            stance = info.magnitude_m_s2 < up.threshold_m_s2
            if info.rate_rad_s is not None:
                stance &= info.rate_rad_s < params.stationary_gyr_rad_s
            info = info._replace(threshold_m_s2=up.threshold_m_s2, raised=up)
    return still, bias, stance, info


def walking_bouts(stance: np.ndarray, fs_hz: float, bout_rest_s: float) -> np.ndarray:
    """Cut at the middle of every interior rest of at least ``bout_rest_s``."""
    n = stance.shape[0]
    r = runs(stance)
    long_rest = r[(r[:, 1] - r[:, 0]) >= bout_rest_s * fs_hz]
    cuts = [int((s + e) // 2) for s, e in long_rest if s > 0 and e < n]
    edges = [0, *cuts, n]
    return np.array([[a, b] for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a])


#: A filled gap longer than this (s) ends its walking bout: linear interpolation over a
#: swing loses the turning of the leg, and the orientation error it leaves spoilt the
#: next strides (a 0.4 s gap left four unflagged strides of 0.05-0.16 m). The walk goes
#: on as a new bout from the first stance after the gap.
GAP_BOUT_S = 0.05
#: A gap longer than this (s) splits the recording: reported as such (its samples, filled
#: by the reader to keep the time line, are never processed).
GAP_SPLIT_S = 3.0


def split_at_gaps(
    bouts: np.ndarray, stance: np.ndarray, inserted: np.ndarray, fs_hz: float
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """End a bout at every filled gap longer than :data:`GAP_BOUT_S`.

    Returns the bouts, the stance with the gap's samples made moving (nothing is known
    to be still there, so no stride across a gap is measured through it), and one
    console note per gap. The samples from the gap to the first stance after it form a
    bout without stance, which is skipped (its position held).
    """
    n = stance.shape[0]
    stance = stance.copy()
    edges = set(int(v) for v in bouts.ravel())
    notes = []
    for a, b in runs(inserted):
        if (b - a) / fs_hz <= GAP_BOUT_S:
            continue
        stance[a:b] = False
        after = np.flatnonzero(stance[b:])
        c = n if after.size == 0 else b + int(after[0])
        edges.update((a, c))
        notes.append(
            f"samples {a}-{b}: a gap of {(b - a) / fs_hz:.3g} s ({b - a} samples lost) ends"
            f" the walking bout; the walk goes on as a new bout from the first stance after"
            f" it (sample {c}); nothing filled in the gap is used"
        )
    edges = sorted(e for e in edges if 0 <= e <= n)
    out = np.array([[s, e] for s, e in zip(edges[:-1], edges[1:], strict=True) if e > s])
    return out.reshape(-1, 2), stance, notes


#: An estimated pivot radius outside this range (m) is not believed: the fixed default
#: is used instead, with a warning.
PIVOT_RADIUS_RANGE_M = (0.03, 0.5)
#: Stance samples turning faster than this (rad/s) enter the radius estimate.
PIVOT_MIN_RATE_RAD_S = 0.3
#: At least this many such samples are needed.
PIVOT_MIN_SAMPLES = 20
#: The radius fit is refitted this many times on the fraction ``PIVOT_TRIM_KEEP`` of the
#: samples it explains best.
PIVOT_TRIM_PASSES = 3
PIVOT_TRIM_KEEP = 0.8
#: Directions of ``r`` the turning hardly excites (singular values under this fraction of
#: the largest: in near-planar walking, the axis the shank turns about) are left at 0,
#: the minimum-norm solution; the velocity ``omega x r`` barely depends on them.
PIVOT_RCOND = 0.1


def _rest_up(acc_m_s2: np.ndarray, init_rest: tuple[int, int]) -> np.ndarray:
    s, e = init_rest
    a = acc_m_s2[s:e].mean(axis=0)
    return a / np.linalg.norm(a)


def _spans(r: np.ndarray, k: int = 3) -> str:
    """``"a-b, c-d and 4 more"``: sample ranges (inclusive) of the runs ``r``."""
    txt = ", ".join(f"{int(a)}-{int(b) - 1}" for a, b in r[:k])
    return txt + (f" and {r.shape[0] - k} more" if r.shape[0] > k else "")


def _rate_sd_deg_s(gyr_rad_s: np.ndarray) -> float:
    return float(np.rad2deg(np.linalg.norm(gyr_rad_s.std(axis=0))))


def still_warnings(
    gyr_rad_s: np.ndarray, still: np.ndarray, stance: np.ndarray, fs_hz: float, p: LegParams
) -> list[str]:
    """What the console and :attr:`LegResult.warnings` say about the bias and the
    initial rest: an opening that is not still (the samples, its rate SD, where the bias
    came from instead), or a recording with nothing still at all."""
    r = runs(still)
    crit = (
        f"no {p.still_window_s:g} s window with the angular rate within"
        f" {np.rad2deg(p.still_gyr_rad_s):.3g} deg/s RMS of rest"
    )
    if r.shape[0] == 0:
        st = runs(stance)
        first = (
            f"the first stance, samples {st[0, 0]}-{st[0, 1] - 1} (gyro SD"
            f" {_rate_sd_deg_s(gyr_rad_s[st[0, 0] : st[0, 1]]):.1f} deg/s)"
            if st.shape[0]
            else "no stance"
        )
        return [
            f"nothing in the recording is still ({crit}): the gyroscope bias is not"
            f" estimated (taken as 0) and the initial attitude comes from {first};"
            " record a few seconds of standing still before (or after) the walk"
        ]
    s0 = int(r[0, 0])
    if s0 == 0:
        return []
    return [
        f"samples 0-{s0 - 1}: the opening is not still (gyro SD"
        f" {_rate_sd_deg_s(gyr_rad_s[:s0]):.1f} deg/s); the gyroscope bias was taken from"
        f" the rests at samples {_spans(r)}, the initial attitude from the one at"
        f" {s0}-{int(r[0, 1]) - 1} (carried back to sample 0 by the gyroscope)"
    ]


def pivot_vector(p: LegParams, acc_m_s2: np.ndarray, init_rest: tuple[int, int]) -> np.ndarray:
    """Ankle-to-sensor vector in the sensor frame (m) for the pivot-aware update, at the
    fixed ``p.pivot_radius_m`` (LegParams' default where it is ``None``, "estimate")."""
    radius = LegParams.pivot_radius_m if p.pivot_radius_m is None else p.pivot_radius_m
    if p.pivot_axis is None:
        axis = -_rest_up(acc_m_s2, init_rest)
    else:
        axis = np.asarray(p.pivot_axis, dtype=np.float64)
    return -radius * axis / np.linalg.norm(axis)


@functools.cache
def _savgol_kernels(window: int) -> tuple[np.ndarray, np.ndarray]:
    """The quadratic Savitzky-Golay kernels of ``window`` samples: the smoothed value and
    its first derivative (per sample). ``scipy.signal.savgol_filter(x, window, 2,
    deriv=d, mode="nearest")`` is ``convolve1d`` of ``x`` with these; they are computed
    once, not per bout (the coefficients' least-squares fit cost more than the filter)."""
    from scipy.signal import savgol_coeffs

    smooth, slope = (savgol_coeffs(window, 2, deriv=d) for d in (0, 1))
    smooth.flags.writeable = False
    slope.flags.writeable = False
    return smooth, slope


def estimate_pivot_vector(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
) -> tuple[np.ndarray | None, int]:
    """The ankle-to-sensor vector (sensor frame, m) from the bout's own stance samples.

    In stance the shank turns about the ankle, so the sensor's specific force is
    ``alpha x r + omega x (omega x r) + g_s``, ``omega`` the bias-corrected rate and
    ``alpha`` its derivative (both Savitzky-Golay, ~70 ms, quadratic), ``g_s`` gravity in
    the sensor frame. Gravity is not taken from the AHRS: within each stance run the
    rate alone carries every sample into the frame of the run's first sample
    (:func:`pipeline.orientation.run_attitudes`), where gravity is one unknown constant
    per run, removed with the run's mean. On the simulated shank (paper preset, noise
    and device errors off) the AHRS's gravity left a tilt error that follows the
    turning (its stance gain pulls towards the specific force, ``alpha x r`` and all),
    and the estimate came out 1-2 cm short (0.293-0.303 m for 0.31 m, 0.221-0.223 m for
    0.24 m); the simulator's true gravity gave 0.317 and 0.240 m.

    ``r`` is the least-squares solution over the stance samples turning faster than
    :data:`PIVOT_MIN_RATE_RAD_S` (minimum norm along the directions the turning does not
    excite, :data:`PIVOT_RCOND`), trimmed (refitted on the best-explained 80 %, three
    times). Where a solution is longer than :data:`PIVOT_RADIUS_RANGE_M` allows, its
    least-excited direction is left at 0 too (the next-smaller minimum-norm solution):
    on the simulated paretic shank (paper preset, seed 107, S01 right) that direction's
    singular value is 0.09-0.11 of the largest from trial to trial, and where it passed
    the 0.1 cut it carried the vector to 0.6-0.7 m. Returns ``(r, samples used)``; ``r``
    is ``None`` where fewer than :data:`PIVOT_MIN_SAMPLES` samples qualify.
    """
    win = max(5, int(round(0.07 * fs_hz)) | 1)
    if gyr_rad_s.shape[0] < win:
        return None, 0
    smooth, slope = _savgol_kernels(win)
    gyr = np.ascontiguousarray(gyr_rad_s, dtype=np.float64)
    # the filters at the samples that need them only (compiled: :mod:`pipeline.pivot`)
    in_stance = np.flatnonzero(stance)
    w = filtered_at(gyr, smooth, in_stance)
    turning = np.einsum("ni,ni->n", w, w) > PIVOT_MIN_RATE_RAD_S**2
    rows = in_stance[turning]
    if rows.size < PIVOT_MIN_SAMPLES:
        return None, int(rows.size)
    # each stance run in the frame of its first sample
    starts = np.zeros(gyr.shape[0], dtype=bool)
    starts[runs(stance)[:, 0]] = True
    run_of = (np.cumsum(starts) - 1)[rows]
    q_run = np.ascontiguousarray(run_attitudes(gyr, starts, fs_hz)[rows])
    w = np.ascontiguousarray(w[turning])
    alpha = filtered_at(gyr, slope, rows) * fs_hz
    acc = np.ascontiguousarray(np.asarray(acc_m_s2, dtype=np.float64)[rows])
    a, f = pivot_design(w, alpha, q_run, acc)
    # trimmed least squares: the runtime's stance includes samples near heel strike and
    # push-off that do not turn about the ankle (impacts, heel and toe rockers); each
    # pass refits on the samples explained best by the previous one, each run's mean
    # (its gravity) taken over the samples kept. Eigen-directions under PIVOT_RCOND (in
    # singular values) of the largest are left at 0 (the minimum-norm solution).
    _, seg = np.unique(run_of, return_inverse=True)
    seg = np.ascontiguousarray(seg, dtype=np.int64)
    r = pivot_solve(
        a,
        f,
        seg,
        int(seg.max()) + 1,
        PIVOT_TRIM_PASSES,
        PIVOT_TRIM_KEEP,
        PIVOT_RCOND,
        PIVOT_RADIUS_RANGE_M[1],
    )
    return r, int(rows.size)


#: ``"vector"``: the estimated vector itself; ``"axis"``: its length along the rest's up
#: direction (the sensor assumed straight above the ankle, as with a fixed radius).
PIVOT_ESTIMATE_USE = "vector"


def _bout_pivot(p: LegParams, acc, gyr_c, stance, fs, init_rest):
    """The bout's pivot vector and a warning (or ``""``)."""
    fixed = pivot_vector(p, acc, init_rest)
    if p.pivot_radius_m is not None:
        return fixed, ""
    r, used = estimate_pivot_vector(acc, gyr_c, stance, fs)
    lo, hi = PIVOT_RADIUS_RANGE_M
    default = f"the fixed {LegParams.pivot_radius_m:g} m is used"
    if r is None:
        return fixed, (
            f"pivot radius not estimated: {used} turning stance samples (under"
            f" {PIVOT_MIN_SAMPLES}); {default}"
        )
    if PIVOT_ESTIMATE_USE == "axis":
        up = fixed / np.linalg.norm(fixed)
        r = float(r @ up) * up
    radius = float(np.linalg.norm(r))
    if not lo <= radius <= hi:
        return fixed, (
            f"pivot radius estimated at {radius:.3g} m, outside {lo:g}-{hi:g} m; {default}"
        )
    return r, ""


def contacts_of(acc_m_s2, stance, fs_hz: float, p: LegParams, ic_feature: str = "jerkage"):
    """``(feature, contacts)`` of one bout: the contact feature and the initial contacts
    found on it (:func:`pipeline.events.initial_contacts`) from the stance detector's
    runs, with the settings of ``p``."""
    if ic_feature == "jerkage":
        feat = jerkage(acc_m_s2, fs_hz)
    else:
        feat = acc_magnitude_feature(acc_m_s2, fs_hz)
    ic = initial_contacts(
        feat,
        stance,
        fs_hz,
        min_interval_s=p.ic_min_interval_s,
        rel_height=p.ic_rel_height,
        search_s=p.ic_search_s,
    )
    return feat, ic


def _process_bout(acc, gyr, stance, still, bias, fs, p: LegParams, ic_feature: str):
    feat, ic = contacts_of(acc, stance, fs, p, ic_feature)
    swing = swing_interior(ic, stance, fs, search_s=p.ic_search_s)
    stance = stance & ~swing
    q, info = estimate_orientation(
        acc,
        gyr,
        fs,
        stance,
        still=still,
        gyr_bias_rad_s=bias,
        method=p.ahrs,
        kp_init=p.kp_init,
        kp_stance=p.kp_stance,
        kp_motion=p.kp_motion,
        init_iterations=p.init_iterations,
        init_rest_max_s=p.init_rest_max_s,
    )
    a_e = earth_acceleration(q, acc)
    vref = None
    r_sensor = None
    warning = ""
    gyr_c = gyr - info.gyr_bias_rad_s
    if p.zupt == "pivot":
        r_sensor, warning = _bout_pivot(p, acc, gyr_c, stance, fs, info.init_rest)
        vref = pivot_velocity(q, gyr_c, r_sensor)
    res = integrate(a_e, stance, fs, scale=p.scale, stance_velocity_m_s=vref)
    yaw = np.cumsum(yaw_rate(q, gyr_c)) / fs
    return res, feat, ic, yaw, r_sensor, warning, swing


def process_leg(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    params: LegParams = DEFAULTS,
    *,
    inserted: np.ndarray | None = None,
    ic_feature: str = "jerkage",
    bout_rest_s: float = 5.0,
    turn_deg: float = TURN_DEG,
) -> LegResult:
    """Run the pipeline on one leg.

    Parameters
    ----------
    acc_m_s2, gyr_rad_s:
        ``(n, 3)`` sensor-frame specific force and angular rate.
    fs_hz:
        The rate used for every dt and filter cutoff (already resolved: calibration,
        option, time stamps or nominal).
    params:
        The leg's settings; ``params.fs_effective_hz`` is ignored here (see ``fs_hz``).
    inserted:
        ``(n,)`` bool, samples a reader inserted to fill gaps (flagged ``gap``).
    ic_feature:
        ``"jerkage"`` (the seed's) or ``"acc"`` (raw acceleration magnitude).

    Notes
    -----
    A filled gap longer than :data:`GAP_SPLIT_S` splits the recording: each piece is
    processed on its own (stance, bias, orientation, bouts), the gap's filled samples
    never, and the pieces' results are joined on the leg's sample axis (position held
    across the gap). A shorter gap over :data:`GAP_BOUT_S` ends its bout
    (:func:`split_at_gaps`). Both are reported in ``warnings``.
    """
    gyr_clipped = clipped(gyr_rad_s, fs_hz, FULL_SCALES_DEG_S, DEG2RAD, SATURATION_GYR_RAD_S)
    if gyr_clipped.any():
        gyr_rad_s = restore_clipped(gyr_rad_s, fs_hz)
    else:
        gyr_clipped = None
    args = (fs_hz, params, inserted, ic_feature, bout_rest_s, turn_deg, gyr_clipped)
    pieces = _pieces(inserted, fs_hz, acc_m_s2.shape[0])
    if pieces is None:
        res = _process_piece(acc_m_s2, gyr_rad_s, *args)
    else:
        res = _join_pieces(pieces, acc_m_s2, gyr_rad_s, *args)
    if gyr_clipped is not None:
        k = int(runs(gyr_clipped).shape[0])
        note = (
            f"the gyroscope clipped at its range in {k} run(s) of samples"
            f" ({int(gyr_clipped.sum())} samples, first at sample"
            f" {int(np.argmax(gyr_clipped))}): their peaks were restored from the samples"
            " either side (pipeline.clipping.restore_clipped), which gives back about two"
            " thirds of the lost angle; strides across them are flagged gyro_saturated"
            " and left out of means; a sensor set to a wider range avoids it"
        )
        res = res._replace(warnings=(note, *res.warnings))
    return res


def _pieces(inserted, fs_hz: float, n: int) -> list[tuple[int, int]] | None:
    """The ``[start, end)`` ranges between filled gaps longer than :data:`GAP_SPLIT_S`,
    or None where there is no such gap."""
    if inserted is None or not inserted.any():
        return None
    long = [(a, b) for a, b in runs(inserted) if (b - a) / fs_hz > GAP_SPLIT_S]
    if not long:
        return None
    edges = [0, *(v for g in long for v in g), n]
    return [(edges[k], edges[k + 1]) for k in range(0, len(edges), 2)]


def _join_pieces(
    pieces,
    acc_m_s2,
    gyr_rad_s,
    fs_hz,
    params,
    inserted,
    ic_feature,
    bout_rest_s,
    turn_deg,
    gyr_clipped,
) -> LegResult:
    """Each piece processed on its own, the results joined on the leg's sample axis."""
    n = acc_m_s2.shape[0]
    warnings: list[str] = []
    position = np.zeros((n, 3))
    stance = np.zeros(n, dtype=bool)
    swing = np.zeros(n, dtype=bool)
    feature = np.zeros(n)
    contacts, bouts, pivots, strides, thresholds = [], [], [], [], []
    offset = np.zeros(3)
    prev_end = 0
    for a, b in pieces:
        if a > prev_end:
            warnings.append(
                f"samples {prev_end}-{a}: a gap of {(a - prev_end) / fs_hz:.4g} s"
                f" ({a - prev_end} samples lost) splits the recording; the pieces before and"
                " after it are processed on their own, nothing filled in the gap is used"
            )
        position[prev_end:a] = offset
        prev_end = b
        try:
            r = _process_piece(
                acc_m_s2[a:b],
                gyr_rad_s[a:b],
                fs_hz,
                params,
                inserted[a:b],
                ic_feature,
                bout_rest_s,
                turn_deg,
                None if gyr_clipped is None else gyr_clipped[a:b],
            )
        except InputError as exc:
            warnings.append(f"samples {a}-{b}: this piece was skipped: {exc}")
            position[a:b] = offset
            continue
        np.add(r.position_m, offset, out=position[a:b])
        offset = position[b - 1].copy()
        stance[a:b] = r.stance
        swing[a:b] = r.swing
        feature[a:b] = r.feature
        contacts.append(r.contacts + a)
        bouts.append(r.bouts + a)
        pivots.extend(r.pivot_r_m)
        strides.append((a, r.strides))
        thresholds.append(r.stationary_threshold_m_s2)
        warnings.extend(f"in the piece at samples {a}-{b}: {w}" for w in r.warnings)
    if not strides:
        raise InputError(
            "no piece of the recording between its long gaps could be processed: "
            + "; ".join(warnings)
        )
    index_fields = {"i_start", "i_end", "i_length_start", "i_length_end"}
    joined = {}
    for name in Strides._fields:
        if name == "flags":
            joined[name] = tuple(f for _, s in strides for f in s.flags)
        else:
            joined[name] = np.concatenate(
                [getattr(s, name) + (a if name in index_fields else 0) for a, s in strides]
            )
    return LegResult(
        Strides(**joined),
        np.concatenate(contacts),
        position,
        stance,
        feature,
        float(fs_hz),
        np.concatenate(bouts),
        tuple(warnings),
        tuple(pivots),
        swing,
        max(thresholds),
    )


def _process_piece(
    acc_m_s2, gyr_rad_s, fs_hz, params, inserted, ic_feature, bout_rest_s, turn_deg, gyr_clipped
) -> LegResult:
    n = acc_m_s2.shape[0]
    if n < 2 * max(1, int(fs_hz)):
        raise InputError(
            f"recording too short: {n} samples at {fs_hz:g} Hz is under 2 s;"
            " at least two strides are needed"
        )
    still, bias_all, stance, sinfo = _stance_of(acc_m_s2, gyr_rad_s, fs_hz, params, inserted)
    thr = params.stationary_threshold_m_s2
    warnings = []
    if sinfo.raised is not None:
        up = sinfo.raised
        thr = up.threshold_m_s2
        warnings.append(
            f"stance threshold raised from {params.stationary_threshold_m_s2:.3g} to"
            f" {thr:.3g} m/s^2 for this recording: in {up.n_above} of {up.n_cycles} gait"
            f" cycles ({up.period_s:.2f} s) the stance signal never fell below"
            f" {params.stationary_threshold_m_s2:.3g} (a busy stance: fast walking, a loose"
            " strap); --threshold sets one to use as it is"
        )
    if not stance.any():
        raise InputError(
            f"no stance detected (filtered |a| deviation never below "
            f"{thr:.3g} m/s^2); raise stationary_threshold_m_s2 "
            "or check the units of the acceleration"
        )
    if max(sinfo.edge_deviation_m_s2) > 1.0:
        warnings.append(
            "recording starts or ends in motion: the stance high-pass baseline"
            " is set by moving samples"
        )
    warnings.extend(still_warnings(gyr_rad_s, still, stance, fs_hz, params))
    bouts = walking_bouts(stance, fs_hz, bout_rest_s)
    gap_bouts: set[int] = set()
    if inserted is not None and inserted.any():
        bouts, stance, gap_notes = split_at_gaps(bouts, stance, inserted, fs_hz)
        warnings.extend(gap_notes)
        gap_bouts = {int(s) for s, e in bouts if inserted[s] and not stance[s:e].any()}
    position = np.empty((n, 3))
    swing = np.zeros(n, dtype=bool)
    feature = np.zeros(n)
    contacts = []
    open_end = n
    yaw = np.zeros(n)
    offset = np.zeros(3)
    bout_edges = []
    pivots = []
    for s, e in bouts:
        if not stance[s:e].any():
            position[s:e] = offset
            if s not in gap_bouts:  # a gap's own bout is reported with the gap
                warnings.append(f"samples {s}-{e}: a bout with no stance was skipped")
            bout_edges.append(e)
            continue
        # a bout's bias from its own still samples, else from the recording's
        bias = None if still[s:e].any() else bias_all
        res, feat, ic, yaw_b, r_b, w_b, swing_b = _process_bout(
            acc_m_s2[s:e],
            gyr_rad_s[s:e],
            stance[s:e],
            still[s:e],
            bias,
            fs_hz,
            params,
            ic_feature,
        )
        stance[s:e] &= ~swing_b
        swing[s:e] = swing_b
        if r_b is not None:
            pivots.append(r_b)
        if w_b:
            warnings.append(f"samples {s}-{e}: {w_b}")
        np.add(res.position_m, offset, out=position[s:e])
        offset = position[e - 1].copy()
        feature[s:e] = feat
        yaw[s:e] = yaw_b
        contacts.append(ic + s)
        if res.open_end < e - s:
            if e < n and inserted is not None and inserted[e]:
                bout_edges.append(s + res.open_end)  # cut short by a gap: an edge there
            else:
                open_end = min(open_end, s + res.open_end)
        bout_edges.append(e)
    ic_all = np.concatenate(contacts) if contacts else np.zeros(0, dtype=np.int64)
    sat_acc = clipped(acc_m_s2, fs_hz, FULL_SCALES_G, STANDARD_GRAVITY_M_S2, SATURATION_ACC_M_S2)
    strides = extract_strides(
        position,
        ic_all,
        stance,
        fs_hz,
        points=stride_points(
            ic_all, stance, fs_hz, params.stride_point, search_s=params.ic_search_s
        ),
        open_end=open_end,
        inserted=inserted,
        saturated=sat_acc if sat_acc.any() else None,
        gyro_saturated=gyr_clipped,
        yaw_rad=yaw,
        turn_deg=turn_deg,
        bout_edges=np.asarray(bout_edges[:-1], dtype=np.int64),
    )
    return LegResult(
        strides,
        ic_all,
        position,
        stance,
        feature,
        float(fs_hz),
        bouts,
        tuple(warnings),
        tuple(pivots),
        swing,
        float(thr),
    )
