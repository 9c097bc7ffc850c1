"""IMU strides against the mocap, one leg of one trial: reference lengths and mocap events.

For one leg of one trial (:func:`match_leg`):

1. the plate's reference point (:func:`pipeline.agreement.reference.plate_track`);
2. the IMU's samples on the mocap clock, ``t = offset_s + i / fs_hz``
   (:class:`pipeline.agreement.clock.ClockMap`). The offset comes from the manifest,
   or from cross-correlation (``offset="xcorr"``, or when the manifest gives none). The
   rate is the leg's (the rate it was processed with) or the rate that best aligns the
   IMU's angular rate with the plate's (fitted together with the offset, within
   ``OFFSET_CHECK_S`` of the manifest's: offset source ``manifest+xcorr``). With
   ``clock="auto"`` (the default), the alignment rate is used when the leg ran on its
   nominal rate. A wrong rate
   stretches the mapping: at a 0.4 % rate error, each stride's reference is read over a
   window 4 ms too long or short, which moves it by 0.4 % of its length, half the
   IMU's own error from that rate. That would make the reference follow the device
   error it is meant to measure. A calibrated rate, a rate from time stamps or an
   ``--fs`` is used as given;
3. reference stride lengths from the markers alone: the plate's stances (between swings
   of its speed) and a footprint in each (:func:`pipeline.agreement.mocap_events.
   mocap_stances`: the foot plate's centre at its slowest frames; on the shank the point
   fixed in the plate that stays still in stance, the ankle). A reference stride runs
   from one stance's footprint to the next one's, on straight walks and loops alike.
   Each IMU stride is matched to the reference stride whose two stances hold its two
   stride points (where the runtime reads its length, within ``STANCE_TOLERANCE_S``);
   the IMU's timing never sets where the reference is read. The distance is taken in
   3D and in the plane orthogonal to the mocap's up axis. Only strides captured in full
   count (every frame between the two stances' slowest frames valid, no excluded gap),
   and only those whose length the runtime trusts (``included``: no flag but ``start``,
   ``end``, ``pause`` or ``saturated``);
4. mocap gait events from the plate alone (:mod:`pipeline.agreement.mocap_events`). Each
   IMU contact, mapped onto the mocap clock, is matched to the nearest event within
   ``tolerance_s`` (one to one). A stride whose two contacts match two successive events
   of one run of frames gets the mocap's duration between them
   (:func:`pipeline.agreement.pairing.match_strides`). A calibration compares that
   duration with the IMU's own duration, ``(i_end - i_start) / fs``, to find the
   effective rate without circularity.

Checks on the way (:class:`pipeline.errors.InputError`, one line naming file, trial,
leg and the fix): a plate marker with no data in the whole trial; mocap and IMU that
do not overlap in time; a manifest offset that the cross-correlation clearly refutes
(off by more than ``OFFSET_CHECK_S``); IMU and reference stride lengths of different
scale (a median ratio outside 1/10 to 10: the mocap's units are wrong). Per trial
(:func:`check_alignment`, from :func:`match_trial` and the evaluation): an offset found
by cross-correlation that does not single out this trial's walk (another trial's mocap).
Partial overlap is not an error: the strides outside are left out, and a note says
how much of the IMU recording the mocap covers.

Steps 3 and 4 on arrays alone, without the runtime's types: :func:`reference_strides
<pipeline.agreement.reference.reference_strides>` on the contacts' mocap times, and
:mod:`pipeline.agreement.pairing` for the events.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..strides import length_trusted
from ..study import LegRun, TrialRun
from ..types import Trial
from .clock import ClockMap, Sync, cross_correlate
from .mocap_events import MocapEvents, MocapStances, mocap_contacts, mocap_stances
from .pairing import MATCH_TOLERANCE_S, contact_index, match_strides
from .reference import (
    FILLED,
    MAX_GAP_S,
    REBUILT,
    SEEN,
    PlateTrack,
    captured,
    horizontal,
    plate_track,
    reference_strides,
)

__all__ = [
    "LegMatch",
    "MatchInfo",
    "match_leg",
    "match_trial",
    "OFFSET_MODES",
    "CLOCK_MODES",
    "OFFSET_CHECK_S",
    "MIN_DISTINCTNESS",
    "check_alignment",
]

OFFSET_MODES = ("manifest", "xcorr")
CLOCK_MODES = ("auto", "leg", "xcorr")
#: A manifest offset further than this from a clear cross-correlation estimate is
#: refused (a tenth of a stride; a lab's synchronisation is good to a frame or two).
OFFSET_CHECK_S = 0.1
#: An offset found by cross-correlation is the trial's own only if the best mapping fits
#: this many times better (mismatch ``1 - r``) than the best mapping half a stride or more
#: away (:attr:`pipeline.agreement.clock.Sync.distinctness`; the geometric mean over the
#: legs of a trial that share its mocap, each leg over its quantity's value). The trial's
#: own mocap lines each stride up with itself, leaving only noise; another trial's compares
#: different strides at every mapping. Measured on the simulated paper preset (seeds 0-2,
#: two or three trials, both wearers, every wrong trial of the same wearer): angular rate,
#: own mocap 5.4 or more, another trial's 3.5 or less (4.3 is their geometric middle); on
#: the pyshoe Vicon walks (one marker, specific force): own 1.7 or more, another walk's 1.11
#: or less (1.4). The specific force of one marker is noisier (a second derivative, a lever
#: arm), which narrows its contrast.
MIN_DISTINCTNESS = {"angular rate": 4.3, "specific force": 1.4}
#: An IMU stride point belongs to a mocap stance it lies in or within this of (s).
STANCE_TOLERANCE_S = 0.15
#: IMU and reference stride lengths whose median ratio is outside this band are not
#: the same quantity: a unit slip is a factor of 10 (cm), 1000 (mm) or 0.3048 (ft)
#: squared away; a badly processed leg can under-read by half, which is a result to
#: report, not bad input.
_SCALE_BAND = (0.1, 10.0)


class MatchInfo(NamedTuple):
    """How a leg was matched: its contacts against the mocap's events, the mocap's state.

    Diagnostics of :class:`LegMatch` (``contacts.csv``, the figures, the notes); nothing
    a calibration consumes.

    Attributes
    ----------
    contact_i:
        ``(c,)`` sample index of each of the runtime's initial contacts.
    contact_t_s:
        ``(c,)`` its mocap-clock time.
    contact_event_s:
        ``(c,)`` the matched mocap event (NaN when none within the tolerance).
    events:
        The mocap events of the leg.
    frames_seen, frames_rebuilt, frames_filled:
        Frames of the plate with all markers, rebuilt from three, gap-filled.
    long_gaps_s:
        Interior gaps excluded (mocap clock, s).
    coverage:
        Fraction of the IMU recording's time span that the mocap recording covers.
    notes:
        What was handled on the way (partial overlap, estimated offset, ...).
    stances:
        The mocap stances the reference strides run between.
    """

    contact_i: np.ndarray
    contact_t_s: np.ndarray
    contact_event_s: np.ndarray
    events: MocapEvents
    frames_seen: int
    frames_rebuilt: int
    frames_filled: int
    long_gaps_s: tuple[tuple[float, float], ...]
    coverage: float
    notes: tuple[str, ...]
    stances: MocapStances | None = None

    @property
    def contact_lag_s(self) -> np.ndarray:
        """``(m,)`` IMU contact minus its matched mocap event, matched contacts only."""
        ok = np.isfinite(self.contact_event_s)
        return self.contact_t_s[ok] - self.contact_event_s[ok]


@dataclass(frozen=True)
class LegMatch:
    """One leg of one trial: its IMU strides beside the mocap.

    Per IMU stride (``(n,)`` arrays, in the order of the runtime's strides):

    Attributes
    ----------
    subject, trial, side, group, device:
        Whose leg.
    stride:
        Stride number within the leg and trial (0-based, as ``strides.csv``).
    i_start, i_end:
        Sample indices of the stride's initial contacts in the leg's recording.
    imu_length_m, imu_length_horizontal_m:
        The runtime's stride lengths.
    imu_duration_s:
        ``(i_end - i_start) / fs_used_hz``: the duration on the IMU's clock at the rate
        the leg was processed with.
    t_start_s, t_end_s:
        The contacts on the mocap clock.
    ref_length_m, ref_length_horizontal_m:
        Reference lengths: the displacement between the footprints of the two mocap
        stances that hold the stride's length samples (NaN where the stride spans no two
        successive stances or is not captured in full).
    captured:
        Captured in full by the mocap (both ends valid, no missing frame between).
    trusted:
        The runtime trusts its length: no flag, or only flags that say where in the walk
        it lies (``start``, ``end``, ``pause``) or one kept in means
        (:func:`pipeline.strides.length_trusted`).
    flags:
        The runtime's flags.
    mocap_duration_s:
        Duration between the mocap events matched to its two contacts when they are
        successive events of one run of frames, else NaN.
    event_start_s, event_end_s:
        Those events (NaN when unmatched).
    ref_events_length_m, ref_events_length_horizontal_m:
        A reference independent of the IMU's timing: the reference point's displacement
        between those two mocap events (NaN unless the stride has a mocap duration and
        is captured in full).

    And:

    clock:
        The mapping used.
    sync:
        The cross-correlation estimate behind it (or behind the offset check), if any.
    fs_used_hz, fs_source:
        The rate the leg was processed with and where it came from.
    info:
        The diagnostics (:class:`MatchInfo`): contacts against events, the plate's
        frames, coverage, notes.
    """

    subject: str
    trial: str
    side: str
    group: str
    device: str
    stride: np.ndarray
    i_start: np.ndarray
    i_end: np.ndarray
    imu_length_m: np.ndarray
    imu_length_horizontal_m: np.ndarray
    imu_duration_s: np.ndarray
    t_start_s: np.ndarray
    t_end_s: np.ndarray
    ref_length_m: np.ndarray
    ref_length_horizontal_m: np.ndarray
    captured: np.ndarray
    trusted: np.ndarray
    flags: tuple[str, ...]
    mocap_duration_s: np.ndarray
    event_start_s: np.ndarray
    event_end_s: np.ndarray
    ref_events_length_m: np.ndarray
    ref_events_length_horizontal_m: np.ndarray
    clock: ClockMap
    sync: Sync | None
    fs_used_hz: float
    fs_source: str
    info: MatchInfo

    @property
    def n(self) -> int:
        return int(self.stride.size)

    @property
    def included(self) -> np.ndarray:
        """Counts in the agreement table: captured in full and its length trusted."""
        return self.captured & self.trusted

    def with_turns(self) -> LegMatch:
        """This match with the strides flagged ``turn`` trusted like any other (their
        length is read from the mocap's footprints as on a straight walk; on loops in a
        small room most strides turn): what ``--include-turns`` compares, in ``gaitcal
        evaluate`` and in ``gaitcal calibrate`` alike."""
        return replace(self, trusted=trusted_with_turns(self.flags))

    def lengths(self, length: str = "horizontal") -> tuple[np.ndarray, np.ndarray]:
        """``(imu_m, ref_m)`` on the chosen length (``"horizontal"`` or ``"3d"``)."""
        if length == "3d":
            return self.imu_length_m, self.ref_length_m
        return self.imu_length_horizontal_m, self.ref_length_horizontal_m


def _where(trial: Trial, side: str) -> str:
    return f"trial {trial.subject}/{trial.trial} {side}"


def _leg_clock(
    trial: Trial, run: LegRun, track: PlateTrack, *, offset: str, clock: str, check_offset: bool
) -> tuple[ClockMap, Sync | None, list[str]]:
    side = run.recording.side
    link = trial.mocap_links[side]
    gyr = run.recording.gyr_rad_s
    fs = run.fs_hz
    src = trial.mocap.source or "mocap"
    ctx = f"'{src}' ({_where(trial, side)})"
    notes: list[str] = []
    fit_rate = clock == "xcorr" or (clock == "auto" and run.fs_source == "nominal")
    if offset == "xcorr" or not link.offset_given:
        if offset == "manifest":
            notes.append(
                "the manifest gives no mocap_offset_s: offset estimated by cross-correlation"
            )
        sync = cross_correlate(
            gyr,
            fs,
            track,
            fit_rate=fit_rate,
            acc_m_s2=run.recording.acc_m_s2,
            refine_runner_up=True,
        )
        if sync is None:
            raise InputError(
                f"{ctx}: cannot estimate the IMU-mocap offset: too little of the plate is seen"
                " (or it overlaps too little with the IMU); give mocap_offset_s in the manifest"
            )
        if not sync.clear:
            notes.append(
                f"cross-correlation offset is not clear-cut (r {sync.peak:.3f}, next"
                f" best {sync.runner_up:.3f} at least 0.3 s away)"
            )
        return (
            ClockMap(
                sync.offset_s,
                sync.fs_hz if fit_rate else fs,
                "xcorr",
                "xcorr" if fit_rate else "leg",
            ),
            sync,
            notes,
        )
    off = float(link.offset_s)
    sync = None
    if check_offset:
        glob = cross_correlate(gyr, fs, track, fit_rate=True)
        if glob is not None and glob.clear and abs(glob.offset_s - off) > OFFSET_CHECK_S:
            local = cross_correlate(gyr, fs, track, fixed_offset_s=off)
            if local is None or (1.0 - local.peak) > 2.0 * (1.0 - glob.peak):
                raise InputError(
                    f"{ctx}: mocap_offset_s {off:g} s looks wrong: cross-correlating the IMU's"
                    f" angular rate with the plate's puts the IMU's first sample at"
                    f" {glob.offset_s:.3f} s on the mocap clock (r {glob.peak:.3f} there,"
                    f" {'none' if local is None else f'{local.peak:.3f}'} at the manifest's);"
                    " fix mocap_offset_s in the manifest or run with --offset xcorr"
                )
        sync = glob
    if fit_rate:
        # offset and rate together, the offset within OFFSET_CHECK_S of the manifest's:
        # with the offset held, its synchronisation error (a few ms) would bend the rate
        # (by 3e-4 for 5 ms over a 15 s trial, measured on the simulator)
        rate = cross_correlate(gyr, fs, track, around_s=off, window_s=OFFSET_CHECK_S, fit_rate=True)
        if rate is not None and rate.peak >= 0.7:
            return ClockMap(rate.offset_s, rate.fs_hz, "manifest+xcorr", "xcorr"), rate, notes
        notes.append(
            "the clock rate could not be aligned on the mocap (weak correlation):"
            " the leg's own rate maps its samples"
        )
    return ClockMap(off, fs, "manifest", "leg"), sync, notes


def match_leg(
    trial: Trial,
    run: LegRun,
    *,
    offset: str = "manifest",
    clock: str = "auto",
    max_gap_s: float = MAX_GAP_S,
    tolerance_s: float = MATCH_TOLERANCE_S,
    check_offset: bool = True,
) -> LegMatch:
    """One leg's IMU strides with their reference lengths and mocap durations.

    This is the function a calibration calls: for each stride of ``run`` (the runtime's
    result for the leg) the reference length from the mocap, whether it counts, and the
    duration between the matched mocap events (see the module).

    Parameters
    ----------
    trial:
        The trial, with its mocap and the leg's :class:`~pipeline.types.MocapLink`.
    run:
        The leg's :class:`~pipeline.study.LegRun` (``process_trial(trial).legs[side]``).
    offset:
        ``"manifest"`` (default; estimated when the manifest gives none) or ``"xcorr"``.
    clock:
        ``"auto"`` (default), ``"leg"`` or ``"xcorr"``: the rate that maps IMU samples
        onto the mocap clock (see the module).
    max_gap_s:
        Mocap gaps up to this long are filled, longer ones excluded.
    tolerance_s:
        Largest distance between an IMU contact and its mocap event.
    check_offset:
        Refuse a manifest offset that the cross-correlation clearly refutes.

    Raises
    ------
    InputError
        No mocap for the leg, a marker with no data, no overlap in time, a wrong offset,
        or IMU and reference lengths of different scale.
    """
    if offset not in OFFSET_MODES:
        raise InputError(f"--offset must be one of {', '.join(OFFSET_MODES)}, got {offset!r}")
    if clock not in CLOCK_MODES:
        raise InputError(f"--clock must be one of {', '.join(CLOCK_MODES)}, got {clock!r}")
    rec = run.recording
    side = rec.side
    where = _where(trial, side)
    if trial.mocap is None or side not in trial.mocap_links:
        raise InputError(
            f"{where}: no mocap for this leg; give mocap_path and mocap_markers in the manifest"
        )
    link = trial.mocap_links[side]
    track = plate_track(trial.mocap, link.markers, max_gap_s=max_gap_s, where=where)
    src = trial.mocap.source or "mocap"
    ctx = f"'{src}' ({where})"
    # overlap in time, on the manifest's offset when there is one
    t_m0, t_m1 = float(track.time_s[0]), float(track.time_s[-1])
    n = rec.n_samples
    notes: list[str] = []
    if link.offset_given and offset == "manifest":
        a, b = link.offset_s, link.offset_s + (n - 1) / run.fs_hz
        if b < t_m0 or a > t_m1:
            raise InputError(
                f"{ctx}: mocap ({t_m0:.2f} to {t_m1:.2f} s) and IMU ({a:.2f} to {b:.2f} s on the"
                f" mocap clock, with mocap_offset_s {link.offset_s:g}) do not overlap in time;"
                " check mocap_offset_s and that the mocap file is this trial's"
            )
    cm, sync, clock_notes = _leg_clock(
        trial, run, track, offset=offset, clock=clock, check_offset=check_offset
    )
    notes += clock_notes
    a, b = cm.to_mocap(0), cm.to_mocap(n - 1)
    coverage = max(0.0, min(b, t_m1) - max(a, t_m0)) / max(b - a, 1e-9)
    if coverage <= 0:
        raise InputError(
            f"{ctx}: mocap ({t_m0:.2f} to {t_m1:.2f} s) and IMU ({a:.2f} to {b:.2f} s on the"
            " mocap clock) do not overlap in time; check mocap_offset_s and the mocap file"
        )
    if coverage < 0.999:
        notes.append(
            f"partial overlap: the mocap recording covers {100 * coverage:.0f} % of the"
            f" IMU's (mocap {t_m0:.2f}-{t_m1:.2f} s, IMU {a:.2f}-{b:.2f} s); strides"
            " outside it are excluded"
        )
    inside = (track.time_s >= a) & (track.time_s <= b)
    if not (track.valid & inside).any():
        notes.append("the plate is never seen while the IMU records: no stride is captured")
    if track.long_gaps:
        spans = ", ".join(f"{x:.2f}-{y:.2f} s" for x, y in track.long_gap_times_s())
        notes.append(f"mocap gaps over {max_gap_s:g} s excluded: {spans}")

    s = run.result.strides
    t0 = cm.to_mocap(s.i_start)
    t1 = cm.to_mocap(s.i_end)
    # the reference stride runs between two stances found in the plate's motion alone;
    # each IMU stride is matched to it by its stride points (where the runtime reads its
    # length) falling in those two successive stances
    stances = mocap_stances(track, pivot=rec.mount == "shank")
    k0 = stances.index(cm.to_mocap(s.i_length_start), STANCE_TOLERANCE_S)
    k1 = stances.index(cm.to_mocap(s.i_length_end), STANCE_TOLERANCE_S)
    paired = (k0 >= 0) & (k1 == k0 + 1)
    paired[paired] &= stances.run[k0[paired]] == stances.run[k1[paired]]
    ka, kb = np.where(paired, k0, 0), np.where(paired, k1, 0)
    if stances.n:
        cap = paired & captured(track, stances.event_s[ka], stances.event_s[kb])
        d = stances.point_m[kb] - stances.point_m[ka]
    else:
        cap = np.zeros(s.n, dtype=bool)
        d = np.zeros((s.n, 3))
    ref3 = np.where(cap, np.linalg.norm(d, axis=1), np.nan)
    refh = np.where(cap, np.linalg.norm(horizontal(d, track.up_axis), axis=1), np.nan)
    n_unpaired = int((~paired).sum())
    if n_unpaired:
        notes.append(
            f"{n_unpaired} of {s.n} IMU strides do not span two successive stances of the"
            " mocap: no reference"
        )
    trusted = length_trusted(s.flags)

    ok = cap & trusted & (refh > 0.05)
    if ok.sum() >= 2:
        ratio = float(np.median(s.length_horizontal_m[ok] / refh[ok]))
        if not (_SCALE_BAND[0] <= ratio <= _SCALE_BAND[1]):
            raise InputError(
                f"{ctx}: IMU and mocap stride lengths differ by a factor of {ratio:.3g} (median"
                f" over {int(ok.sum())} strides): not the same quantity; check the mocap's units"
                " (mm or m in its column names) and the leg's mocap_markers"
            )

    events = mocap_contacts(track)
    notes += list(events.notes)
    c = np.asarray(run.result.contacts, dtype=np.int64)
    tc = cm.to_mocap(c)
    se = match_strides(
        tc,
        contact_index(c, s.i_start),
        contact_index(c, s.i_end),
        events.times_s,
        events.run,
        tolerance_s,
    )
    succ = se.successive
    rev3, revh, okq = reference_strides(
        track, np.where(succ, se.event_start_s, t_m0), np.where(succ, se.event_end_s, t_m0)
    )
    okq &= succ & cap
    rev3, revh = np.where(okq, rev3, np.nan), np.where(okq, revh, np.nan)

    return LegMatch(
        subject=trial.subject,
        trial=trial.trial,
        side=side,
        group=trial.group,
        device=rec.device,
        stride=np.arange(s.n),
        i_start=np.asarray(s.i_start, dtype=np.int64),
        i_end=np.asarray(s.i_end, dtype=np.int64),
        imu_length_m=np.asarray(s.length_m, dtype=np.float64),
        imu_length_horizontal_m=np.asarray(s.length_horizontal_m, dtype=np.float64),
        imu_duration_s=(s.i_end - s.i_start) / run.fs_hz,
        t_start_s=t0,
        t_end_s=t1,
        ref_length_m=ref3,
        ref_length_horizontal_m=refh,
        captured=cap,
        trusted=trusted,
        flags=tuple(s.flags),
        mocap_duration_s=se.mocap_duration_s,
        event_start_s=se.event_start_s,
        event_end_s=se.event_end_s,
        ref_events_length_m=rev3,
        ref_events_length_horizontal_m=revh,
        clock=cm,
        sync=sync,
        fs_used_hz=run.fs_hz,
        fs_source=run.fs_source,
        info=MatchInfo(
            contact_i=c,
            contact_t_s=tc,
            contact_event_s=se.contact_event_s,
            events=events,
            frames_seen=track.count(SEEN),
            frames_rebuilt=track.count(REBUILT),
            frames_filled=track.count(FILLED),
            long_gaps_s=track.long_gap_times_s(),
            coverage=float(coverage),
            notes=tuple(notes),
            stances=stances,
        ),
    )


def trusted_with_turns(flags) -> np.ndarray:
    """``(k,)`` bool: :func:`pipeline.strides.length_trusted` with the flag ``turn``
    disregarded (``--include-turns``)."""
    return length_trusted([";".join(x for x in f.split(";") if x != "turn") for f in flags])


def check_alignment(trial: Trial, matches: dict[str, LegMatch]) -> None:
    """Refuse a trial whose cross-correlation offsets do not single out its own walk.

    For the legs whose offset came from cross-correlation, the geometric mean of each
    leg's :attr:`~pipeline.agreement.clock.Sync.distinctness` over its quantity's
    :data:`MIN_DISTINCTNESS` must be at least 1 (legs without a runner-up are left out).

    Raises
    ------
    InputError
        Naming the mocap file, the trial, the figures and the fix.
    """
    legs = {
        side: m.sync
        for side, m in matches.items()
        if m.clock.offset_source == "xcorr"
        and m.sync is not None
        and np.isfinite(m.sync.distinctness)
    }
    if not legs:
        return
    ratio = np.exp(
        np.mean([np.log(s.distinctness / MIN_DISTINCTNESS[s.quantity]) for s in legs.values()])
    )
    if ratio >= 1.0:
        return
    src = trial.mocap.source if trial.mocap is not None and trial.mocap.source else "mocap"
    each = ", ".join(
        f"{side} {s.distinctness:.2f} (r {s.peak:.3f} vs {s.runner_up_fit:.3f}, {s.quantity},"
        f" needs {MIN_DISTINCTNESS[s.quantity]:g})"
        for side, s in legs.items()
    )
    raise InputError(
        f"'{src}' (trial {trial.subject}/{trial.trial}): this mocap does not look like this"
        " trial's: the IMU-mocap alignment found by cross-correlation fits hardly better than"
        f" one half a stride or more away ({each});"
        " check mocap_path in the trial's manifest rows, or give mocap_offset_s there and"
        " run without --offset xcorr"
    )


def match_trial(trial_run: TrialRun, **kwargs) -> dict[str, LegMatch]:
    """:func:`match_leg` for every leg of a processed trial that has mocap, then
    :func:`check_alignment` (unless ``check_offset=False``)."""
    t = trial_run.trial
    out = {
        side: match_leg(t, leg, **kwargs)
        for side, leg in trial_run.legs.items()
        if t.mocap is not None and side in t.mocap_links
    }
    if kwargs.get("check_offset", True):
        check_alignment(t, out)
    return out
