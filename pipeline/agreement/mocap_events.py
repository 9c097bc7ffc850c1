"""Initial contacts from the plate's kinematics alone, independent of the IMU.

Rule: end of swing
------------------
In swing a shank swings its lower end forward (the ankle overtakes the knee), and a foot
turns toe-up; both are a rotation about the medio-lateral axis in the same sense (about
``d x up`` for a walk along ``d``). That sagittal angular rate has one large positive
peak per stride, in mid-swing. It falls to zero when the segment reaches its most forward
(toe-up) attitude at the end of terminal swing, and stays negative through stance while
the shank rolls over the ankle (the foot turns down onto the floor). The event is that
zero crossing after the mid-swing peak. It is the landmark of the shank-gyroscope rules
of Aminian et al. (2002, J Biomech 35:689), Salarian et al. (2004, IEEE TBME 51:1434) and
Trojaniello et al. (2014, the seed's reference [12]). They put the contact at the
negative dip just after it, a dip that needs the impact to be resolved, which 100 Hz
marker data of a strapped plate does not. The crossing comes a few tens of milliseconds
before the heel strike, at a lag that is consistent from stride to stride. The
durations between crossings are therefore stride durations on the mocap clock, which is
what a rate calibration needs. The lag to the IMU's contacts is measured and reported
(:func:`pipeline.agreement.match.match_leg`), not assumed.

The plate's orientation comes from the rigid fits of :mod:`pipeline.agreement.reference`;
the angular rate in the lab frame from the relative rotation of the frames either side
of each frame. It is low-passed (second-order Butterworth, zero phase, ``lowpass_hz``)
within each run of valid frames. A mid-swing peak counts when it reaches
``rel_height`` times the recording's robust peak level (the 99th percentile of the rate)
and at least ``min_peak_rad_s``, and when it lies in a swing: outside every stance of
the plate's speed (:func:`mocap_stances`; the plate is fast in swing, slow in stance,
wherever on the shank it sits). The gate rejects rotations in stance, such as the
backward rotation of the shank in a hyperextending paretic knee, that can reach the
height of a swing peak. (A gate on the plate's forward speed against the walking speed
failed for a plate high on the shank, which moves little faster than the body in
mid-swing: 1.0-1.1 times at 0.38 m above the ankle.) The crossing must come within ``max_search_s`` of its peak. Every parameter is in seconds, Hz or relative and is the same for every subject.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

from ..stance import runs
from .reference import PlateTrack, horizontal

__all__ = ["MocapEvents", "mocap_contacts", "sagittal_rate", "plate_angular_rate", "walk_direction"]

RULE = "end of swing: zero crossing of the sagittal angular rate after its mid-swing peak"


@dataclass(frozen=True)
class MocapEvents:
    """Initial contacts of one leg found in its plate's kinematics.

    Attributes
    ----------
    times_s:
        ``(n,)`` event times on the mocap clock, increasing.
    run:
        ``(n,)`` index of the run of valid frames each event lies in; successive events
        of one run delimit a stride.
    stride_start_s, stride_end_s, stride_duration_s:
        ``(m,)`` strides between successive events of the same run.
    direction:
        ``(3,)`` unit walking direction (horizontal), lab frame; NaN when the plate did
        not travel.
    rule:
        The rule, in words.
    notes:
        Why no events were found, if so.
    """

    times_s: np.ndarray
    run: np.ndarray
    stride_start_s: np.ndarray
    stride_end_s: np.ndarray
    stride_duration_s: np.ndarray
    direction: np.ndarray
    rule: str = RULE
    notes: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return int(self.times_s.size)


def walk_direction(track: PlateTrack, min_travel_m: float = 0.3) -> np.ndarray:
    """Unit horizontal direction from the first to the last valid reference point."""
    idx = np.flatnonzero(track.valid)
    if idx.size < 2:
        return np.full(3, np.nan)
    d = horizontal(track.position_m[idx[-1]] - track.position_m[idx[0]], track.up_axis)
    norm = np.linalg.norm(d)
    if norm < min_travel_m:
        return np.full(3, np.nan)
    return d / norm


def plate_angular_rate(track: PlateTrack) -> np.ndarray:
    """``(frames, 3)`` angular rate of the plate in the lab frame (rad/s).

    Central: ``rotvec(R[j+1] R[j-1]^T) / (t[j+1] - t[j-1])``; NaN where a neighbour has
    no orientation and at the ends.
    """
    n = track.n_frames
    out = np.full((n, 3), np.nan)
    r = track.rotation
    ok = np.isfinite(r).all(axis=(1, 2))
    both = np.zeros(n, dtype=bool)
    both[1:-1] = ok[2:] & ok[:-2]
    j = np.flatnonzero(both)
    if j.size == 0:
        return out
    rel = Rotation.from_matrix(r[j + 1]) * Rotation.from_matrix(r[j - 1]).inv()
    dt = track.time_s[j + 1] - track.time_s[j - 1]
    out[j] = rel.as_rotvec() / dt[:, None]
    return out


def _lowpass(x: np.ndarray, fs_hz: float, cutoff_hz: float) -> np.ndarray:
    sos = signal.butter(2, cutoff_hz, fs=fs_hz, output="sos")
    pad = min(3 * (2 * len(sos) + 1), x.size - 1)
    return signal.sosfiltfilt(sos, x, padlen=pad)


def sagittal_rate(track: PlateTrack, direction: np.ndarray, lowpass_hz: float = 8.0) -> np.ndarray:
    """``(frames,)`` low-passed angular rate about ``direction x up`` (rad/s), NaN gaps.

    Positive in swing (the segment's distal end moving forward).
    """
    up = np.zeros(3)
    up[track.up_axis] = 1.0
    axis = np.cross(direction, up)
    w = plate_angular_rate(track) @ axis
    out = np.full(w.shape, np.nan)
    min_len = max(8, int(0.3 * track.fs_hz))
    for s, e in runs(np.isfinite(w)):
        if e - s >= min_len:
            out[s:e] = _lowpass(w[s:e], track.fs_hz, min(lowpass_hz, 0.45 * track.fs_hz))
    return out


def _forward_speed(
    track: PlateTrack, direction: np.ndarray, s: int, e: int, lowpass_hz: float
) -> np.ndarray:
    """``(e - s,)`` low-passed velocity of the reference point along ``direction``."""
    x = track.position_m[s:e] @ direction
    v = np.gradient(x, track.time_s[s:e])
    return _lowpass(v, track.fs_hz, min(lowpass_hz, 0.45 * track.fs_hz)) if v.size > 8 else v


def mocap_contacts(
    track: PlateTrack,
    *,
    lowpass_hz: float = 8.0,
    rel_height: float = 0.3,
    min_peak_rad_s: float = 1.0,
    min_interval_s: float = 0.5,
    max_search_s: float = 0.4,
) -> MocapEvents:
    """Initial contacts of one leg from its plate (see the module for the rule).

    Parameters
    ----------
    track:
        The plate (:func:`pipeline.agreement.reference.plate_track`), with at least three
        markers (its orientation is needed).
    lowpass_hz:
        Cutoff of the zero-phase low-pass on the angular rate.
    rel_height, min_peak_rad_s:
        A mid-swing peak reaches ``rel_height`` times the 99th percentile of the rate and
        at least ``min_peak_rad_s``.
    min_interval_s:
        Mid-swing peaks of one leg are at least this far apart.
    max_search_s:
        The crossing comes at most this long after its peak.
    """
    direction = walk_direction(track)
    empty = np.zeros(0)
    if not np.isfinite(direction).all():
        return MocapEvents(
            empty,
            np.zeros(0, dtype=np.int64),
            empty,
            empty,
            empty,
            direction,
            notes=("the plate travels less than 0.3 m in the mocap: no gait events",),
        )
    w = sagittal_rate(track, direction, lowpass_hz)
    fin = np.isfinite(w)
    if not fin.any():
        return MocapEvents(
            empty,
            np.zeros(0, dtype=np.int64),
            empty,
            empty,
            empty,
            direction,
            notes=("no orientation of the plate (fewer than three markers seen)",),
        )
    level = np.percentile(w[fin], 99)
    height = max(rel_height * level, min_peak_rad_s)
    # a mid-swing peak lies in a swing: outside the stances of the plate's speed
    stances = mocap_stances(track, lowpass_hz=lowpass_hz)
    in_stance = np.zeros(track.n_frames, dtype=bool)
    for a, b in zip(stances.start_s, stances.end_s, strict=True):
        in_stance |= (track.time_s >= a) & (track.time_s <= b)
    dist = max(1, int(round(min_interval_s * track.fs_hz)))
    t = track.time_s
    times, run_ids = [], []
    for r, (s, e) in enumerate(runs(fin)):
        ws = w[s:e]
        if ws.size < 3:
            continue
        peaks, _ = signal.find_peaks(ws, height=height, distance=dist)
        peaks = peaks[~in_stance[s + peaks]]
        for p in peaks:
            after = np.flatnonzero((ws[p:-1] > 0) & (ws[p + 1 :] <= 0))
            if after.size == 0:
                continue
            j = p + int(after[0])  # ws[j] > 0 >= ws[j + 1]
            tj = t[s + j] + (t[s + j + 1] - t[s + j]) * ws[j] / (ws[j] - ws[j + 1])
            if tj - t[s + p] <= max_search_s:
                times.append(tj)
                run_ids.append(r)
    times_a = np.asarray(times, dtype=np.float64)
    run_a = np.asarray(run_ids, dtype=np.int64)
    same = run_a[1:] == run_a[:-1]
    start = times_a[:-1][same]
    end = times_a[1:][same]
    return MocapEvents(times_a, run_a, start, end, end - start, direction)


#: The shank's slow frames: within this of its slowest frame and this much faster (s, m/s).
PIVOT_WINDOW = (0.2, 0.3)

STANCE_RULE = (
    "stance between swings of the plate's speed (over half its 99th percentile, or a slow step:"
    " over 15 % of it between footprints 0.15 m apart); the stance"
    " point at its slowest frames (the foot's plate centre; on the shank the point of the"
    " plate that stays fixed there: the ankle it pivots about)"
)


@dataclass(frozen=True)
class MocapStances:
    """The stances of one leg found in its plate's motion alone, and a footprint in each.

    Attributes
    ----------
    start_s, end_s:
        ``(k,)`` each stance's first and last frame time (mocap clock): the frames
        between two swings of the plate.
    event_s:
        ``(k,)`` the stance's slowest frame (foot flat, mid-stance).
    point_m:
        ``(k, 3)`` its footprint, lab frame (see :data:`STANCE_RULE`).
    run:
        ``(k,)`` the run of valid frames it lies in.
    pivot_plate_m:
        ``(3,)`` the fixed point in the plate frame (zeros on a foot or without
        orientation).
    rule:
        The rule, in words.
    """

    start_s: np.ndarray
    end_s: np.ndarray
    event_s: np.ndarray
    point_m: np.ndarray
    run: np.ndarray
    pivot_plate_m: np.ndarray
    rule: str = STANCE_RULE

    @property
    def n(self) -> int:
        return int(self.event_s.size)

    def index(self, t_s: np.ndarray, tolerance_s: float) -> np.ndarray:
        """``(m,)`` the stance each time lies in (or within ``tolerance_s`` of), else -1."""
        t = np.asarray(t_s, dtype=np.float64)
        out = np.full(t.shape, -1, dtype=np.int64)
        for k in range(self.n):
            inside = (t >= self.start_s[k] - tolerance_s) & (t <= self.end_s[k] + tolerance_s)
            out[inside & (out < 0)] = k
        return out


def mocap_stances(
    track: PlateTrack,
    *,
    pivot: bool = False,
    lowpass_hz: float = 8.0,
    swing_ratio: float = 0.5,
    slow_step_ratio: float = 0.15,
    slow_step_m: float = 0.15,
    min_swing_s: float = 0.08,
    min_stance_s: float = 0.15,
    slow_window_s: float = 0.1,
    slow_speed_m_s: float = 0.03,
) -> MocapStances:
    """Stances and footprints of one leg from its plate alone (no IMU, no walk direction).

    Works on straight walks, loops and turns alike: only the plate's speed is used.

    Parameters
    ----------
    track:
        The plate (:func:`pipeline.agreement.reference.plate_track`).
    pivot:
        Find the point fixed in the plate frame that stays still through the stances
        (the shank's ankle; needs the plate's orientation): one least-squares fit over
        every stance's slow frames; else the reference point itself (a foot's plate).
    lowpass_hz:
        Zero-phase low-pass of the speed.
    swing_ratio:
        A swing is a stretch where the speed exceeds this fraction of its 99th
        percentile ...
    slow_step_ratio, slow_step_m:
        ... or a stretch above ``slow_step_ratio`` of it, holding no swing, between two
        stances whose footprints (the point at its slowest) lie at least ``slow_step_m``
        apart across the floor: the short, slow steps of gait initiation and
        termination (a closing step of half a stride peaks at about a third of a full
        swing's speed). A single level at half the 99th percentile missed them and
        merged two strides into one reference stride; the footprints keep a foot that
        pivots in a turn from splitting its stance. On a shank both are read on the
        point that stays still in stance (found first from the full swings' stances).
    min_swing_s, min_stance_s:
        Shortest swing; shortest stance (a shorter lull between two fast stretches is
        part of a swing: a plate high on the shank slows in mid-swing, where the shank
        turns about the knee).
    slow_window_s, slow_speed_m_s:
        The stance's slow frames: within ``slow_window_s`` of its slowest frame and at
        most ``slow_speed_m_s`` faster than it (the foot flat, not the rockers).
    """
    empty = np.zeros(0)
    none = MocapStances(empty, empty, empty, np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(3))
    lowpass_hz = min(lowpass_hz, 0.45 * track.fs_hz)
    window = PIVOT_WINDOW if pivot else (slow_window_s, slow_speed_m_s)
    rule = dict(
        swing_ratio=swing_ratio,
        slow_step_ratio=slow_step_ratio,
        slow_step_m=slow_step_m,
        min_swing_s=min_swing_s,
        min_stance_s=min_stance_s,
        window=window,
    )
    point = track.position_m
    speed = _point_speed(track, point, lowpass_hz)
    if not np.isfinite(speed).any():
        return none
    r_plate = np.zeros(3)
    if pivot:
        # the plate turns through stance: find the point fixed in it that stays still
        # (the ankle) from the stances of its full swings, then find the stances again
        # in that point's motion, where the stance is still and a slow step stands out
        spans, _, slow = _stance_spans(track, speed, point, slow_steps=False, **rule)
        if spans and all(np.isfinite(track.rotation[idx]).all() for idx in slow):
            r_plate = _pivot_point(track, slow)
            point = track.position_m + track.rotation @ r_plate
            speed = _point_speed(track, point, lowpass_hz)
            rule["window"] = (slow_window_s, slow_speed_m_s)  # that point is still
    spans, run_ids, slow = _stance_spans(track, speed, point, slow_steps=True, **rule)
    if not spans:
        return none
    points = np.array([np.mean(point[idx], axis=0) for idx in slow])
    sp = np.asarray(spans)
    t = track.time_s
    return MocapStances(
        t[sp[:, 0]], t[sp[:, 1]], t[sp[:, 2]], points, np.asarray(run_ids, np.int64), r_plate
    )


def _point_speed(track: PlateTrack, point_m: np.ndarray, lowpass_hz: float) -> np.ndarray:
    """``(frames,)`` the low-passed speed of a point (NaN where it is missing)."""
    t = track.time_s
    speed = np.full(track.n_frames, np.nan)
    for s, e in runs(track.valid & np.isfinite(point_m).all(axis=1)):
        if e - s < 8:
            continue
        v = np.linalg.norm(np.gradient(point_m[s:e], t[s:e], axis=0), axis=1)
        speed[s:e] = _lowpass(v, track.fs_hz, lowpass_hz)
    return speed


def _stance_spans(
    track: PlateTrack,
    speed: np.ndarray,
    point_m: np.ndarray,
    *,
    slow_steps: bool,
    swing_ratio: float,
    slow_step_ratio: float,
    slow_step_m: float,
    min_swing_s: float,
    min_stance_s: float,
    window: tuple[float, float],
) -> tuple[list[tuple[int, int, int]], list[int], list[np.ndarray]]:
    """The stances between swings of ``speed`` (see :func:`mocap_stances`): per stance
    its (first, last, slowest) frame, its run of valid frames and its slow frames."""
    fin = np.isfinite(speed)
    p99 = np.percentile(speed[fin], 99)
    level = swing_ratio * p99
    slow_level = slow_step_ratio * p99
    min_len = max(1, int(round(min_swing_s * track.fs_hz)))
    min_stance = max(2, int(round(min_stance_s * track.fs_hz)))
    half = max(1, int(round(window[0] * track.fs_hz)))
    spans, run_ids, slow = [], [], []
    for r, (s, e) in enumerate(runs(fin)):
        seg = speed[s:e]
        sw = [(a, b) for a, b in runs(seg > level) if b - a >= min_len]
        if slow_steps:
            sw = _with_slow_steps(
                seg,
                point_m[s:e],
                sw,
                slow_level,
                slow_step_m,
                min_len,
                min_stance,
                track.up_axis,
            )
        bounds = [0] + [x for ab in sw for x in ab] + [e - s]
        for a, b in zip(bounds[0::2], bounds[1::2], strict=True):
            if b - a < min_stance:  # a lull in a swing (a plate high on the shank)
                continue
            j = a + int(np.argmin(seg[a:b]))
            spans.append((s + a, s + b - 1, s + j))
            run_ids.append(r)
            lo, hi = max(a, j - half), min(b, j + half + 1)
            near = np.arange(lo, hi)
            slow.append(s + near[seg[near] <= seg[j] + window[1]])
    return spans, run_ids, slow


def _with_slow_steps(
    seg, point_m, sw, slow_level, slow_step_m, min_len, min_stance, up_axis
) -> list[tuple[int, int]]:
    """The swings ``sw`` of one run and its slow steps: stretches above ``slow_level``
    that hold no swing (pieces of one step split by a lull shorter than a stance are one
    step) and lie between two stances whose footprints (the point at
    its slowest) are ``slow_step_m`` or more apart across the floor."""
    fast = np.zeros(seg.size, dtype=bool)
    for a, b in sw:
        fast[a:b] = True
    pieces: list[list[int]] = []
    for a, b in runs(seg > slow_level):
        if fast[a:b].any():
            continue
        if pieces and a - pieces[-1][1] < min_stance and not fast[pieces[-1][1] : a].any():
            pieces[-1][1] = b
        else:
            pieces.append([a, b])
    steps = [(a, b) for a, b in pieces if b - a >= min_len]
    if not steps:
        return sw
    edges = sorted(sw + steps)
    keep = []
    for i, (a, b) in enumerate(edges):
        if (a, b) not in steps:
            continue
        lo = edges[i - 1][1] if i else 0
        hi = edges[i + 1][0] if i + 1 < len(edges) else seg.size
        if a - lo < min_stance or hi - b < min_stance:
            continue  # no stance on one side: part of a swing
        f0 = lo + int(np.argmin(seg[lo:a]))
        f1 = b + int(np.argmin(seg[b:hi]))
        if np.linalg.norm(horizontal(point_m[f1] - point_m[f0], up_axis)) >= slow_step_m:
            keep.append((a, b))
    return sorted(sw + keep)


def _pivot_point(track: PlateTrack, slow: list[np.ndarray]) -> np.ndarray:
    """``(3,)`` the point fixed in the plate frame that stays still through the stances'
    slow frames: ``p_t + R_t r = c_k`` for every slow frame ``t`` of stance ``k``, one
    least-squares fit for ``r`` and the ``c_k``."""
    k = len(slow)
    rows = sum(idx.size for idx in slow)
    a_mat = np.zeros((3 * rows, 3 + 3 * k))
    b_vec = np.zeros(3 * rows)
    i = 0
    for kk, idx in enumerate(slow):
        for f in idx:
            a_mat[3 * i : 3 * i + 3, :3] = track.rotation[f]
            a_mat[3 * i : 3 * i + 3, 3 + 3 * kk : 6 + 3 * kk] = -np.eye(3)
            b_vec[3 * i : 3 * i + 3] = -track.position_m[f]
            i += 1
    return np.linalg.lstsq(a_mat, b_vec, rcond=1e-6)[0][:3]
