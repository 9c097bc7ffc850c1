"""Strides of one leg: where they are cut, their gait phases, flags and plausibility.

A stride runs from an initial contact to the next initial contact of the same leg (its
time: ``i_start``, ``i_end``, ``duration_s``). Its length is the distance between the
foot's (or shank's) positions in the stances that follow those two contacts
(``stride_point="stance"``, the default), in 3D and in the horizontal plane (earth x-y):
at a heel strike the foot is still moving and rolling onto the ground, in stance it is
placed, so the stance positions are the footprints the stride joins. The sample read in
each stance (``i_length_start``, ``i_length_end``) is the middle of the zero-velocity
run that follows the contact (:func:`stride_points`). ``stride_point="contact"`` reads
the positions at the contacts themselves (the seed's definition).

Measured (``experiments/stride_definition.py``): on the pyshoe Vicon walks the Vicon foot
position read at the runtime's contacts is 2.3 % shorter than between the still stance
positions the reference uses (per walk -3.3 to +0.0 %, the slow walk -11 %), at the
stance points -0.4 % (per walk -0.2 to +0.4 %, SD 0.2 to 1.1 %; the slow walk -6 %);
the runtime itself goes from -2.3 +- 3.2 % to -0.9 +- 2.6 % (without the slow walk). On
the neura ankles the Vicon reads +2.1 +- 4.0 % (feet) and +1.2 +- 3.2 % (shanks) at the
contacts, -0.1 +- 0.3 % and -0.1 +- 0.5 % at the stance points. On the simulator the
two agree within 0.1 %: its feet and shanks move the same way after every contact.

Columns
-------
``duration_s``
    From contact to contact.
``zero_velocity_s``, ``moving_s``
    Time within the stride that the zero-velocity detector calls still and moving (these
    columns used to be named ``stance_s`` and ``swing_s``). They are not gait phases:
    on the shank the sensor is still for only a short part of the stance (0.13-0.18 s of
    a 1.03 s stride), on the foot for the foot-flat part of it. Gait stance and swing
    need the toe-off, which the runtime does not detect: checked against the toe-off
    of the neura Vicon kinematics (Zeni's method), the push-off peak of the sagittal
    angular rate comes 25-80 ms early and its zero crossing 40-115 ms late, too far off
    for a phase of about 0.6 s, and no data set here has a better reference.
``speed_m_s``
    Length over duration.

Flags
-----
A stride the pipeline trusts has no flag; otherwise ``flags`` lists, ``;``-separated,
names from :data:`FLAGS` (whose values say what each means). Strides with a flag are
left out of trial means except for the flags of :data:`KEPT_IN_MEANS`; strides flagged
``no_stance`` or ``no_contact`` have no length (NaN).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .params import DEFAULTS, STRIDE_POINTS
from .stance import SWING_EDGE_SEP_S, runs

__all__ = [
    "Strides",
    "extract_strides",
    "stride_points",
    "swing_interior",
    "in_means",
    "length_trusted",
    "PHASE_FLAGS",
    "implausible_reasons",
    "check_plausibility",
    "Plausibility",
    "FLAGS",
    "FLAG_VOCABULARY",
    "KEPT_IN_MEANS",
    "NO_LENGTH",
    "STRIDE_POINTS",
    "TURN_DEG",
    "PLAUSIBLE_LENGTH_M",
    "PLAUSIBLE_SPEED_M_S",
    "PLAUSIBLE_CLIMB_M",
]

#: The flag vocabulary, with what each flag means.
FLAGS = {
    "edge": "it reaches into a final moving period that no stance closed (its drift was"
    " not removed), or it crosses a boundary between separately processed bouts",
    "gap": "it contains a gap in the file that a reader filled, longer than 25 ms"
    " (pipeline.study.GAP_FLAG_S)",
    "saturated": "an accelerometer sample between its two length samples reached the"
    " sensor's range (clipping, as at a hard heel strike); kept in means (a few clipped"
    " samples move the length by under 1 %, see KEPT_IN_MEANS)",
    "gyro_saturated": "a gyroscope sample between its two length samples reached the"
    " sensor's range; left out of means (a few clipped samples lengthen the stride by up"
    " to 3 %)",
    "turn": "the heading changed by more than turn_deg over the stride",
    "no_stance": "it contains a moving stretch more than 1.6 times the leg's median one:"
    " a stance was missed, the velocity was not reset and the length is metres off;"
    " it has no length",
    "no_contact": "it lasts more than 1.6 times the leg's median stride without a missed"
    " stance or a pause: a contact was missed, it holds more than one stride; it has no"
    " length",
    "pause": "the leg stood still inside it for at least the leg's median stride"
    " duration: the wearer stopped; its duration is not a stride time",
    "start": "the first stride after the wearer stood still (gait initiation)",
    "end": "the last stride before the wearer stood still (gait termination)",
    "implausible": "no walking person produces it (length outside 0.1-2.5 m, faster than"
    " 3 m/s, or a climb of over 0.8 m): see the leg's warnings for the likely cause",
}
FLAG_VOCABULARY = tuple(FLAGS)

#: Flags that describe a stride without making its length untrustworthy: such strides
#: stay in trial means. Measured on every real recording (``experiments/
#: stride_definition.py``, each sensor's peaks cut at 85 % and 70 % of its largest
#: magnitude): an accelerometer clipped for a few samples (1 to 5 between the length
#: samples, at the heel strikes) moves stride lengths by -0.7 to +1.0 % per recording
#: (-1.4 to +0.8 % when cut at 70 %), so ``saturated`` stays in; a gyroscope clipped for
#: a few samples lengthens them by +0.1 to +3.0 % per recording, never shorter (up to
#: +7 % when cut at 70 %), and on the pyshoe walks, whose gyroscope clips at about
#: 523 deg/s, strides flagged ``gyro_saturated`` read 0.4 to 2.4 % longer than the
#: unclipped ones of the same walk even with the clipped peaks restored
#: (:func:`pipeline.clipping.restore_clipped`; 0.6 to 2.9 % without), so
#: ``gyro_saturated`` is left out.
KEPT_IN_MEANS: frozenset[str] = frozenset({"saturated"})

#: Flags that say where in a walk a stride lies, not that its length is wrong: such
#: strides are left out of trial means (a gait summary describes steady walking) but
#: compared with a reference like any other (:func:`length_trusted`).
PHASE_FLAGS = frozenset({"start", "end", "pause"})

#: Flags whose strides get no length (NaN): the length would be metres off.
NO_LENGTH = frozenset({"no_stance", "no_contact"})


#: A stride whose heading changes by more than this (degrees) is flagged ``turn``.
TURN_DEG = 30.0

#: Stride lengths (3D) outside this range are flagged ``implausible``.
PLAUSIBLE_LENGTH_M = (0.1, 2.5)
#: Strides faster than this (length over duration) are flagged ``implausible``.
PLAUSIBLE_SPEED_M_S = 3.0
#: A stride that climbs or descends more than this (two stairs per step) is
#: flagged ``implausible``.
PLAUSIBLE_CLIMB_M = 0.8

#: The point read in a long stance is at most this far (s) into it: a standing rest
#: is still throughout, and the point stays near its contact.
STANCE_POINT_MAX_S = 0.5

#: A stride lasting more than this times the leg's median (or with a moving stretch
#: this much longer than the median one) holds a missed contact (or stance).
LONG_FACTOR = 1.6


class Strides(NamedTuple):
    """One entry per stride of one leg; ``i_*`` index the leg's samples."""

    i_start: np.ndarray
    """``(k,)`` int64: the initial contact that starts the stride."""
    i_end: np.ndarray
    """``(k,)`` int64: the next initial contact of the leg."""
    i_length_start: np.ndarray
    """``(k,)`` int64: the sample whose position starts the length (:func:`stride_points`)."""
    i_length_end: np.ndarray
    """``(k,)`` int64: the sample whose position ends the length."""
    length_m: np.ndarray
    length_horizontal_m: np.ndarray
    climb_m: np.ndarray
    """Vertical displacement (earth z) between the length's two samples."""
    duration_s: np.ndarray
    zero_velocity_s: np.ndarray
    moving_s: np.ndarray
    speed_m_s: np.ndarray
    flags: tuple[str, ...]

    @property
    def n(self) -> int:
        return int(self.i_start.shape[0])

    @property
    def trusted(self) -> np.ndarray:
        """Strides that count in means (:func:`in_means` with its defaults)."""
        return in_means(self.flags)


def in_means(flags, include: frozenset[str] | set[str] = frozenset()) -> np.ndarray:
    """``(k,)`` bool: strides whose flags all belong to :data:`KEPT_IN_MEANS` or to
    ``include`` (e.g. ``{"start", "end"}`` to count gait initiation and termination)."""
    keep = KEPT_IN_MEANS | frozenset(include)
    out = [not (set(f.split(";")) - keep - {""}) for f in flags]
    return np.asarray(out, dtype=bool)


def length_trusted(flags) -> np.ndarray:
    """``(k,)`` bool: strides whose length the pipeline trusts, wherever they lie in the
    walk (flags of :data:`PHASE_FLAGS` and :data:`KEPT_IN_MEANS` only): those that an
    agreement with mocap or a fit compares."""
    return in_means(flags, PHASE_FLAGS)


def _stance_runs(stance: np.ndarray) -> np.ndarray:
    r = runs(stance)
    return r if r.size else np.zeros((0, 2), dtype=np.int64)


def _run_after(r: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Index into ``r`` of the stance run holding or following each sample ``i``
    (``r.shape[0]`` where none does)."""
    return np.searchsorted(r[:, 1], i, side="right")


def _own_runs(r: np.ndarray, ic: np.ndarray, fs_hz: float, search_s: float):
    """Per contact, the index into the stance runs ``r`` (non-empty) of its own stance, the
    run holding it or beginning within ``search_s`` after it, and whether it has one."""
    k = _run_after(r, ic)
    kk = np.minimum(k, r.shape[0] - 1)
    return kk, (k < r.shape[0]) & (r[kk, 0] <= ic + int(round(search_s * fs_hz)))


def stride_points(
    contacts: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
    stride_point: str = "stance",
    *,
    search_s: float = DEFAULTS.ic_search_s,
) -> np.ndarray:
    """The sample at which each contact's position is read for stride lengths, ``(k,)``.

    ``"stance"``: the middle of the zero-velocity run that holds the contact or begins
    within ``search_s`` after it (a contact lies within ``ic_search_s`` before the onset
    of its stance, or just after it: :func:`pipeline.events.initial_contacts`), at most
    :data:`STANCE_POINT_MAX_S` into the run and never before the contact; the contact
    itself where no such run follows it. ``"contact"``: the contacts.
    """
    ic = np.asarray(contacts, dtype=np.int64)
    if stride_point == "contact" or ic.size == 0:
        return ic.copy()
    if stride_point != "stance":
        raise ValueError(f"stride_point must be one of {STRIDE_POINTS}, got {stride_point!r}")
    r = _stance_runs(stance)
    if not r.shape[0]:
        return ic.copy()
    kk, has = _own_runs(r, ic, fs_hz, search_s)
    s, e = r[kk, 0], r[kk, 1]
    cap = max(1, int(round(STANCE_POINT_MAX_S * fs_hz)))
    mid = s + np.minimum((e - 1 - s) // 2, cap)
    return np.where(has, np.maximum(ic, mid), ic).astype(np.int64)


def swing_interior(
    contacts: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
    *,
    search_s: float = DEFAULTS.ic_search_s,
) -> np.ndarray:
    """``(n,)`` bool: the inside of each stride's swing, where stance is not a zero-velocity
    period.

    A stride's own stance is the run that holds its contact or begins within
    ``search_s`` after it (as :func:`stride_points`), with the runs that follow it across
    breaks shorter than :data:`pipeline.stance.SWING_EDGE_SEP_S`; the next stance is the
    next contact's, with the runs before it across such breaks. The samples from that
    separation after the one to that separation before the other are the swing's
    inside: a stance run there lies in the swing, at least that far from both
    stances, with a moving sample between (the segments of
    :func:`pipeline.stance.swing_edges`). A zero-velocity update there stops a leg that
    is moving at walking speed: paper preset seed 110, S01 right at a threshold of 0.87
    m/s^2, two runs of 15 and 19 ms in the last 0.2 s of a swing, before the contact,
    took that stride from 0.87 m to 0.26 m. Strides lasting over :data:`LONG_FACTOR`
    times the median (a contact missed, a stance without one) and contacts without a
    stance of their own have no inside.
    """
    st = np.asarray(stance, dtype=bool)
    out = np.zeros(st.shape[0], dtype=bool)
    ic = np.asarray(contacts, dtype=np.int64)
    r = _stance_runs(st)
    if ic.size < 2 or not r.shape[0]:
        return out
    kk, own = _own_runs(r, ic, fs_hz, search_s)
    dur = np.diff(ic)
    normal = dur <= LONG_FACTOR * np.median(dur)
    sep = max(1, int(round(SWING_EDGE_SEP_S * fs_hz)))
    for i in np.flatnonzero(own[:-1] & own[1:] & normal):
        a, b = int(kk[i]), int(kk[i + 1])
        if b <= a:
            continue
        while a + 1 < b and r[a + 1, 0] - r[a, 1] < sep:
            a += 1
        while b - 1 > a and r[b, 0] - r[b - 1, 1] < sep:
            b -= 1
        lo, hi = r[a, 1] + sep, r[b, 0] - sep
        if hi > lo:
            out[lo:hi] = True
    return out


def _longest_moving(stance: np.ndarray, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
    """Longest run without stance inside each ``[i0, i1)``, in samples."""
    mv = runs(~np.asarray(stance, dtype=bool))
    out = np.zeros(i0.size, dtype=np.int64)
    if not mv.size:
        return out
    for k, (a, b) in enumerate(zip(i0, i1, strict=True)):
        lo = np.searchsorted(mv[:, 1], a, side="right")
        hi = np.searchsorted(mv[:, 0], b, side="left")
        if hi > lo:
            seg = np.minimum(mv[lo:hi, 1], b) - np.maximum(mv[lo:hi, 0], a)
            out[k] = int(seg.max())
    return out


def _phases(stance: np.ndarray, i0: np.ndarray, i1: np.ndarray):
    """``pause``, ``start`` and ``end`` masks: a rest is a stance run lasting at least the
    leg's median stride duration (a foot is placed for under two thirds of a stride in
    continuous walking: longer, the wearer stands)."""
    r = _stance_runs(stance)
    k = i0.size
    none = np.zeros(k, dtype=bool)
    if k == 0 or not r.shape[0]:
        return none, none.copy(), none.copy()
    rest_len = np.median(i1 - i0)
    rest = (r[:, 1] - r[:, 0]) >= rest_len

    def rest_after(i):  # the stance run holding or following sample i is a rest
        j = _run_after(r, i)
        return (j < r.shape[0]) & rest[np.minimum(j, r.shape[0] - 1)]

    j = np.minimum(_run_after(r, i0), r.shape[0] - 1)
    pause = rest_after(i0) & (r[j, 0] < i1)  # the rest begins before the stride ends
    end = rest_after(i1)
    start = np.zeros(k, dtype=bool)
    start[1:] = pause[:-1]
    before = r[r[:, 0] < i0[0]]  # the first stride: a rest before its first contact
    start[0] = bool(np.any(np.minimum(before[:, 1], i0[0]) - before[:, 0] >= rest_len))
    return pause, start, end


def extract_strides(
    position_m: np.ndarray,
    contacts: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
    *,
    points: np.ndarray | None = None,
    open_end: int | None = None,
    inserted: np.ndarray | None = None,
    saturated: np.ndarray | None = None,
    gyro_saturated: np.ndarray | None = None,
    yaw_rad: np.ndarray | None = None,
    turn_deg: float = TURN_DEG,
    bout_edges: np.ndarray | None = None,
) -> Strides:
    """Strides from contacts ``(k,)`` on positions ``(n, 3)``; see the module for flags.

    Parameters
    ----------
    inserted, saturated, gyro_saturated:
        ``(n,)`` bool: samples a reader inserted, accelerometer and gyroscope samples at
        the sensor's range (:func:`pipeline.process.clipped`).
    points:
        ``(k,)`` the sample read for each contact's position (:func:`stride_points`);
        the contacts themselves when ``None``.
    bout_edges:
        Sample indices where separately processed bouts meet: a stride across one is
        flagged ``edge``.
    """
    ic = np.asarray(contacts, dtype=np.int64)
    n = position_m.shape[0]
    if ic.size < 2:
        e = np.zeros(0)
        ei = np.zeros(0, dtype=np.int64)
        return Strides(ei, ei, ei, ei, e, e, e, e, e, e, e, ())
    pts = ic if points is None else np.asarray(points, dtype=np.int64)
    i0, i1 = ic[:-1], ic[1:]
    p0, p1 = pts[:-1], pts[1:]
    d = position_m[p1] - position_m[p0]
    length = np.linalg.norm(d, axis=1)
    horiz = np.linalg.norm(d[:, :2], axis=1)
    climb = d[:, 2].copy()
    duration = (i1 - i0) / fs_hz
    cs = np.concatenate([[0], np.cumsum(stance, dtype=np.int64)])
    zero_v = (cs[i1] - cs[i0]) / fs_hz
    moving = duration - zero_v
    speed = length / duration
    med = np.median(duration)

    def any_in(mask: np.ndarray | None) -> np.ndarray:
        """A sample of ``mask`` in the stride, from the first of its contact and length
        sample to the last."""
        if mask is None:
            return np.zeros(i0.size, dtype=bool)
        c = np.concatenate([[0], np.cumsum(mask, dtype=np.int64)])
        return (c[np.maximum(i1, p1) + 1] - c[np.minimum(i0, p0)]) > 0

    def between_points(mask: np.ndarray | None) -> np.ndarray:
        """A sample of ``mask`` between the two length samples (where it moves the
        length)."""
        if mask is None:
            return np.zeros(i0.size, dtype=bool)
        c = np.concatenate([[0], np.cumsum(mask, dtype=np.int64)])
        return (c[p1 + 1] - c[p0]) > 0

    end = n if open_end is None else open_end
    edge = np.maximum(i1, p1) >= end
    if bout_edges is not None:
        for b in np.asarray(bout_edges, dtype=np.int64):
            edge |= (np.minimum(i0, p0) < b) & (np.maximum(i1, p1) >= b)
    gap = any_in(inserted)
    sat = between_points(saturated)
    gsat = between_points(gyro_saturated)
    turn = (
        (np.abs(yaw_rad[i1] - yaw_rad[i0]) > np.deg2rad(turn_deg))
        if yaw_rad is not None
        else np.zeros(i0.size, dtype=bool)
    )
    pause, start, finish = _phases(stance, i0, i1)
    longest = _longest_moving(stance, i0, i1)
    no_stance = longest > LONG_FACTOR * np.median(longest)
    no_contact = (duration > LONG_FACTOR * med) & ~pause & ~no_stance
    nolen = no_stance | no_contact
    length = np.where(nolen, np.nan, length)
    horiz = np.where(nolen, np.nan, horiz)
    climb = np.where(nolen, np.nan, climb)
    speed = np.where(nolen, np.nan, speed)
    implausible = np.array([bool(r) for r in implausible_reasons(length, speed, climb)])
    marks = (
        ("edge", edge),
        ("gap", gap),
        ("saturated", sat),
        ("gyro_saturated", gsat),
        ("turn", turn),
        ("no_stance", no_stance),
        ("no_contact", no_contact),
        ("pause", pause),
        ("start", start),
        ("end", finish),
        ("implausible", implausible),
    )
    any_flag = np.zeros(i0.size, dtype=bool)
    for _, m in marks:
        any_flag |= m
    flags = [""] * i0.size
    for k in np.flatnonzero(any_flag):
        flags[k] = ";".join(name for name, m in marks if m[k])
    return Strides(
        i0,
        i1,
        p0.copy(),
        p1.copy(),
        length,
        horiz,
        climb,
        duration,
        zero_v,
        moving,
        speed,
        tuple(flags),
    )


def implausible_reasons(
    length_m: np.ndarray, speed_m_s: np.ndarray, climb_m: np.ndarray
) -> tuple[str, ...]:
    """Per stride, why no walking person produces it (empty when plausible or without a
    length): ``"length 3.1 m"``, ``"speed 3.4 m/s"``, ``"climb 1.2 m"``."""
    lo, hi = PLAUSIBLE_LENGTH_M
    out = []
    for L, v, z in zip(length_m, speed_m_s, climb_m, strict=True):
        why = []
        if np.isfinite(L) and not (lo <= L <= hi):
            why.append(f"length {L:.2f} m")
        if np.isfinite(v) and v > PLAUSIBLE_SPEED_M_S:
            why.append(f"speed {v:.1f} m/s")
        if np.isfinite(z) and abs(z) > PLAUSIBLE_CLIMB_M:
            why.append(f"climb {z:+.2f} m")
        out.append(", ".join(why))
    return tuple(out)


class Plausibility(NamedTuple):
    """What no walking person produces in one leg's trial, and the likely causes."""

    findings: tuple[str, ...]
    """One line each: implausible strides (by sample), a final displacement beyond the
    path, a loop that does not close, vertical travel."""
    causes: tuple[str, ...]
    """The likely causes, with the fix (empty when there are no findings)."""

    @property
    def ok(self) -> bool:
        return not self.findings

    def message(self) -> str:
        """One line for the console (empty when plausible)."""
        if self.ok:
            return ""
        return (
            "implausible: " + "; ".join(self.findings) + ". Likely cause: " + "; ".join(self.causes)
        )


#: A trial climbing more than this per stride (m) on a level walk is drift.
LEVEL_CLIMB_PER_STRIDE_M = 0.05
#: A loop whose end is further from its start than this share of its path does not close.
LOOP_CLOSURE_SHARE = 0.10


def check_plausibility(
    strides: Strides,
    position_m: np.ndarray,
    *,
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
    loop: bool = False,
    level: bool = False,
) -> Plausibility:
    """Strides and a trial that no walking person produces, and their likely cause.

    Findings: strides flagged ``implausible`` (:func:`implausible_reasons`); a final
    displacement beyond the path walked (the stride lengths, a stride without a length
    counted at the median length per median duration), more than 1.2 times it plus two
    strides; a ``loop`` that ends more than :data:`LOOP_CLOSURE_SHARE` of its path from
    its start; a net climb of more than :data:`LEVEL_CLIMB_PER_STRIDE_M` per stride (on a
    ``level`` walk or a loop a finding, else noted "unless the walk had stairs or
    slopes").

    Causes, each that applies: units (the acceleration at rest far from 9.81 m/s^2, an
    angular rate beyond any gyroscope's range), stance missed (strides without a
    length), a non-still opening (the first rest shorter than 0.5 s or not at the
    start: the gyroscope bias and attitude are then taken from motion), drift.
    """
    from .constants import STANDARD_GRAVITY_M_S2

    findings: list[str] = []
    s = strides
    bad = [k for k, f in enumerate(s.flags) if "implausible" in f.split(";")]
    if bad:
        why = implausible_reasons(s.length_m, s.speed_m_s, s.climb_m)
        listed = ", ".join(f"samples {s.i_start[k]}-{s.i_end[k]} ({why[k]})" for k in bad[:4])
        more = ", ..." if len(bad) > 4 else ""
        findings.append(f"{len(bad)} of {s.n} strides implausible: {listed}{more}")
    finite = np.isfinite(s.length_m)
    path = 0.0
    if finite.any():
        med_len = float(np.median(s.length_m[finite]))
        med_dur = float(np.median(s.duration_s))
        path = float(s.length_m[finite].sum() + med_len * (s.duration_s[~finite] / med_dur).sum())
        final = float(np.linalg.norm(position_m[-1] - position_m[0]))
        if not loop and final > 1.2 * path + 2 * med_len:
            findings.append(f"final displacement {final:.1f} m beyond the {path:.1f} m path")
        if loop and final > LOOP_CLOSURE_SHARE * path:
            findings.append(f"the loop ends {final:.2f} m from its start after a {path:.1f} m path")
    climbed = None
    if s.n:
        dz = float(position_m[-1, 2] - position_m[0, 2])
        if abs(dz) > LEVEL_CLIMB_PER_STRIDE_M * s.n:
            per = 100 * abs(dz) / s.n
            if loop or level:
                findings.append(
                    f"vertical drift {dz:+.2f} m over {s.n} strides ({per:.0f} cm per stride)"
                    " on a level walk"
                )
            else:
                climbed = (
                    f"climbs {dz:+.2f} m over {s.n} strides ({per:.0f} cm per stride): vertical"
                    " drift unless the walk had stairs or slopes"
                )
    if climbed is not None:
        findings.append(climbed)
    trial_level = len(findings) > (1 if bad else 0)
    if not findings:
        return Plausibility((), ())
    causes: list[str] = []
    lo = PLAUSIBLE_LENGTH_M[0]
    short = [k for k in bad if np.isfinite(s.length_m[k]) and s.length_m[k] < lo]
    other = [k for k in bad if k not in short]
    if short:
        causes.append(
            f"{len(short)} stride(s) shorter than {lo:g} m: a contact without a step (a"
            " weight shift or a foot tap while standing, or a shuffle)"
        )
    mag = np.linalg.norm(acc_m_s2, axis=1)
    rest_g = float(np.median(mag[stance])) if stance.any() else float("nan")
    if np.isfinite(rest_g) and abs(rest_g - STANDARD_GRAVITY_M_S2) > 0.1 * STANDARD_GRAVITY_M_S2:
        causes.append(
            f"units: the acceleration at rest reads {rest_g:.3g}, not 9.81 m/s^2; check its"
            " units (g or m/s^2) and the file's format"
        )
    top = float(np.percentile(np.abs(gyr_rad_s), 99.9))
    if top > 35.0:
        causes.append(
            f"units: the angular rate reaches {top:.0f} rad/s, beyond any gyroscope's range;"
            " deg/s read as rad/s?"
        )
    nolen = int((~finite).sum())
    if nolen:
        causes.append(
            f"stance missed: {nolen} of {s.n} strides without a length (no_stance,"
            " no_contact); raise stationary_threshold_m_s2, or check that the sensor is on"
            " the foot or shank"
        )
    r = _stance_runs(stance)
    first = r[0] if r.shape[0] else None
    if first is None or first[0] > 0 or (first[1] - first[0]) < 0.5 * fs_hz:
        where = "no rest" if first is None else f"its first rest is samples {first[0]}-{first[1]}"
        causes.append(
            f"a non-still opening ({where}): the gyroscope bias and the attitude are taken"
            " from motion; start the recording with 2 s standing still"
        )
    if trial_level or other or not causes:
        causes.append(
            "drift: the velocity was not reset in stance often enough, or the orientation"
            " drifted (gyroscope bias)"
        )
    return Plausibility(tuple(findings), tuple(dict.fromkeys(causes)))
