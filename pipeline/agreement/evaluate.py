"""IMU strides against the mocap: reference lengths, mocap events, tables for a study.

For one leg of one trial (:func:`match_leg`):

1. the plate's reference point (:func:`pipeline.agreement.reference.plate_track`);
2. the IMU's samples on the mocap clock, ``t = offset_s + i / fs_hz``
   (:class:`pipeline.agreement.clock.ClockMap`). The offset comes from the manifest,
   or from cross-correlation (``offset="xcorr"``, or when the manifest gives none). The
   rate is the leg's (the rate it was processed with) or the rate that best aligns the
   IMU's angular rate with the plate's. With ``clock="auto"`` (the default), the
   alignment rate is used when the leg ran on its nominal rate. A wrong rate
   stretches the mapping: at a 0.4 % rate error, each stride's reference is read over a
   window 4 ms too long or short, which moves it by 0.4 % of its length, half the
   IMU's own error from that rate. That would make the reference follow the device
   error it is meant to measure. A calibrated rate, a rate from time stamps or an
   ``--fs`` is used as given;
3. reference stride lengths: the reference point at the mapped instants of the IMU
   stride's two initial contacts. The distance between them is taken in 3D and in the
   plane orthogonal to the mocap's up axis. Only strides captured in full by both
   systems count (both ends and every frame between them valid in the mocap, no
   excluded gap), and only those the runtime did not flag (``included``);
4. mocap gait events from the plate alone (:mod:`pipeline.agreement.mocap_events`). Each
   IMU contact, mapped onto the mocap clock, is matched to the nearest event within
   ``tolerance_s`` (one to one). A stride whose two contacts match two successive
   events of one run of frames gets the mocap's duration between them. A calibration
   compares that duration with the IMU's own duration, ``(i_end - i_start) / fs``, to
   find the effective rate without circularity.

Checks on the way (:class:`pipeline.errors.InputError`, one line naming file, trial,
leg and the fix): a plate marker with no data in the whole trial; mocap and IMU that
do not overlap in time; a manifest offset that the cross-correlation clearly refutes
(off by more than ``OFFSET_CHECK_S``); IMU and reference stride lengths of different
scale (a median ratio outside 1/10 to 10: the mocap's units are wrong).
Partial overlap is not an error: the strides outside are left out, and a note says
how much of the IMU recording the mocap covers.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..errors import InputError
from ..params import LegParams
from ..study import LegRun, TrialRun, process_trial, strides_table
from ..types import Study, Trial
from .clock import ClockMap, Sync, cross_correlate
from .mocap_events import MocapEvents, mocap_contacts
from .reference import (
    FILLED,
    MAX_GAP_S,
    REBUILT,
    SEEN,
    PlateTrack,
    plate_track,
    reference_strides,
    sample_track,
)
from .stats import agreement_table

__all__ = [
    "LegMatch",
    "Evaluation",
    "match_leg",
    "match_trial",
    "evaluate_study",
    "match_contacts",
    "OFFSET_MODES",
    "CLOCK_MODES",
    "LENGTHS",
    "MATCH_TOLERANCE_S",
    "OFFSET_CHECK_S",
]

OFFSET_MODES = ("manifest", "xcorr")
CLOCK_MODES = ("auto", "leg", "xcorr")
LENGTHS = ("horizontal", "3d")
#: An IMU contact and a mocap event within this are the same contact: under half of
#: the shortest plausible stride (0.5 s between contacts of one leg), well above the
#: lag of the end-of-swing event (some 40-70 ms) plus any residual clock error.
MATCH_TOLERANCE_S = 0.2
#: A manifest offset further than this from a clear cross-correlation estimate is
#: refused (a tenth of a stride; a lab's synchronisation is good to a frame or two).
OFFSET_CHECK_S = 0.1
#: IMU and reference stride lengths whose median ratio is outside this band are not
#: the same quantity: a unit slip is a factor of 10 (cm), 1000 (mm) or 0.3048 (ft)
#: squared away; a badly processed leg can under-read by half, which is a result to
#: report, not bad input.
_SCALE_BAND = (0.1, 10.0)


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
        Reference lengths (NaN where the stride is not captured in full).
    captured:
        Captured in full by the mocap (both ends valid, no missing frame between).
    trusted:
        The runtime did not flag it.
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

    Per IMU contact (``(c,)``):

    contact_i:
        Sample index of each of the runtime's initial contacts.
    contact_t_s:
        Its mocap-clock time.
    contact_event_s:
        The matched mocap event (NaN when none within the tolerance).

    And:

    clock:
        The mapping used.
    sync:
        The cross-correlation estimate behind it (or behind the offset check), if any.
    events:
        The mocap events of the leg.
    fs_used_hz, fs_source:
        The rate the leg was processed with and where it came from.
    frames_seen, frames_rebuilt, frames_filled:
        Frames of the plate with all markers, rebuilt from three, gap-filled.
    long_gaps_s:
        Interior gaps excluded (mocap clock, s).
    coverage:
        Fraction of the IMU recording's time span that the mocap recording covers.
    notes:
        What was handled on the way (partial overlap, estimated offset, ...).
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
    contact_i: np.ndarray
    contact_t_s: np.ndarray
    contact_event_s: np.ndarray
    clock: ClockMap
    sync: Sync | None
    events: MocapEvents
    fs_used_hz: float
    fs_source: str
    frames_seen: int
    frames_rebuilt: int
    frames_filled: int
    long_gaps_s: tuple[tuple[float, float], ...]
    coverage: float
    notes: tuple[str, ...]

    @property
    def n(self) -> int:
        return int(self.stride.size)

    @property
    def included(self) -> np.ndarray:
        """Counts in the agreement table: captured in full and not flagged."""
        return self.captured & self.trusted

    def lengths(self, length: str = "horizontal") -> tuple[np.ndarray, np.ndarray]:
        """``(imu_m, ref_m)`` on the chosen length (``"horizontal"`` or ``"3d"``)."""
        if length == "3d":
            return self.imu_length_m, self.ref_length_m
        return self.imu_length_horizontal_m, self.ref_length_horizontal_m

    @property
    def contact_lag_s(self) -> np.ndarray:
        """``(m,)`` IMU contact minus its matched mocap event, matched contacts only."""
        ok = np.isfinite(self.contact_event_s)
        return self.contact_t_s[ok] - self.contact_event_s[ok]


def match_contacts(a_s: np.ndarray, b_s: np.ndarray, tolerance_s: float) -> np.ndarray:
    """One-to-one nearest matching of times ``a_s`` to times ``b_s``.

    Returns
    -------
    ``(len(a_s),)`` int64: the index into ``b_s`` of each ``a``'s match, ``-1`` for none.
    Pairs are taken closest first, each time used once, none further than
    ``tolerance_s``.
    """
    a = np.asarray(a_s, dtype=np.float64)
    b = np.asarray(b_s, dtype=np.float64)
    out = np.full(a.size, -1, dtype=np.int64)
    if a.size == 0 or b.size == 0:
        return out
    d = np.abs(a[:, None] - b[None, :])
    ia, ib = np.nonzero(d <= tolerance_s)
    order = np.argsort(d[ia, ib], kind="stable")
    used_b = np.zeros(b.size, dtype=bool)
    for k in order:
        i, j = ia[k], ib[k]
        if out[i] < 0 and not used_b[j]:
            out[i] = j
            used_b[j] = True
    return out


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
        sync = cross_correlate(gyr, fs, track, fit_rate=fit_rate)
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
        rate = cross_correlate(gyr, fs, track, fixed_offset_s=off)
        if rate is not None and rate.peak >= 0.7:
            return ClockMap(off, rate.fs_hz, "manifest", "xcorr"), rate, notes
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
    ref3, refh, cap = reference_strides(track, t0, t1)
    trusted = s.trusted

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
    m = match_contacts(tc, events.times_s, tolerance_s)
    ev = np.where(m >= 0, events.times_s[np.maximum(m, 0)] if events.n else np.nan, np.nan)
    # strides: their contacts among the runtime's contacts
    pos = {int(i): k for k, i in enumerate(c)}
    ks = np.array([pos.get(int(i), -1) for i in s.i_start], dtype=np.int64)
    ke = np.array([pos.get(int(i), -1) for i in s.i_end], dtype=np.int64)
    es = np.where(ks >= 0, m[np.maximum(ks, 0)] if c.size else -1, -1)
    ee = np.where(ke >= 0, m[np.maximum(ke, 0)] if c.size else -1, -1)
    succ = (es >= 0) & (ee == es + 1)
    if events.n:
        succ &= events.run[np.maximum(es, 0)] == events.run[np.maximum(ee, 0)]
        ev_s = np.where(es >= 0, events.times_s[np.maximum(es, 0)], np.nan)
        ev_e = np.where(ee >= 0, events.times_s[np.maximum(ee, 0)], np.nan)
    else:
        ev_s = ev_e = np.full(s.n, np.nan)
    dur = np.where(succ, ev_e - ev_s, np.nan)
    rev3, revh, okq = reference_strides(
        track, np.where(succ, ev_s, t_m0), np.where(succ, ev_e, t_m0)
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
        mocap_duration_s=dur,
        event_start_s=ev_s,
        event_end_s=ev_e,
        ref_events_length_m=rev3,
        ref_events_length_horizontal_m=revh,
        contact_i=c,
        contact_t_s=tc,
        contact_event_s=ev,
        clock=cm,
        sync=sync,
        events=events,
        fs_used_hz=run.fs_hz,
        fs_source=run.fs_source,
        frames_seen=track.count(SEEN),
        frames_rebuilt=track.count(REBUILT),
        frames_filled=track.count(FILLED),
        long_gaps_s=track.long_gap_times_s(),
        coverage=float(coverage),
        notes=tuple(notes),
    )


def match_trial(trial_run: TrialRun, **kwargs) -> dict[str, LegMatch]:
    """:func:`match_leg` for every leg of a processed trial that has mocap."""
    t = trial_run.trial
    return {
        side: match_leg(t, leg, **kwargs)
        for side, leg in trial_run.legs.items()
        if t.mocap is not None and side in t.mocap_links
    }


@dataclass(frozen=True)
class Evaluation:
    """A study's evaluation against mocap.

    Attributes
    ----------
    runs:
        The runtime's results, one per trial with mocap.
    matches:
        One :class:`LegMatch` per leg with mocap.
    strides:
        ``strides.csv``: the runtime's stride columns plus the reference
        (:func:`strides_frame`).
    agreement:
        ``agreement.csv``: Table 1 (:func:`pipeline.agreement.stats.agreement_table`).
    contacts:
        ``contacts.csv``: per leg and trial, the IMU contacts against the mocap events.
    length:
        ``"horizontal"`` or ``"3d"``.
    notes:
        ``(subject, trial, side, note)`` for everything handled on the way.
    """

    runs: tuple[TrialRun, ...]
    matches: tuple[LegMatch, ...]
    strides: pd.DataFrame
    agreement: pd.DataFrame
    contacts: pd.DataFrame
    length: str
    notes: tuple[tuple[str, str, str, str], ...]


def strides_frame(
    runs: Iterable[TrialRun], matches: Iterable[LegMatch], length: str
) -> pd.DataFrame:
    """The stride table with the reference beside it, one row per IMU stride."""
    runs = list(runs)
    base = strides_table(runs)
    by_key = {(m.subject, m.trial, m.side): m for m in matches}
    extra = []
    fs_info = {
        (r.trial.subject, r.trial.trial, side): (leg.fs_hz, leg.fs_source, leg.recording.device)
        for r in runs
        for side, leg in r.legs.items()
    }
    groups = {(r.trial.subject, r.trial.trial): r.trial.group for r in runs}
    for row in base[["subject", "trial", "side", "stride"]].itertuples(index=False):
        key = (row.subject, row.trial, row.side)
        fs, fs_src, dev = fs_info[key]
        m = by_key.get(key)
        k = int(row.stride)
        rec = {
            "group": groups[(row.subject, row.trial)],
            "device": dev,
            "fs_used_hz": fs,
            "fs_source": fs_src,
        }
        if m is None:
            rec.update(
                ref_length_m=np.nan,
                ref_length_3d_m=np.nan,
                ref_length_horizontal_m=np.nan,
                captured=False,
                t_start_mocap_s=np.nan,
                t_end_mocap_s=np.nan,
                mocap_duration_s=np.nan,
                ref_events_length_m=np.nan,
            )
        else:
            rec.update(
                ref_length_m=(m.ref_length_m if length == "3d" else m.ref_length_horizontal_m)[k],
                ref_length_3d_m=m.ref_length_m[k],
                ref_length_horizontal_m=m.ref_length_horizontal_m[k],
                captured=bool(m.captured[k]),
                t_start_mocap_s=m.t_start_s[k],
                t_end_mocap_s=m.t_end_s[k],
                mocap_duration_s=m.mocap_duration_s[k],
                ref_events_length_m=(
                    m.ref_events_length_m if length == "3d" else m.ref_events_length_horizontal_m
                )[k],
            )
        extra.append(rec)
    ext = pd.DataFrame(extra, index=base.index)
    out = pd.concat([base, ext], axis=1)
    imu = out["length_m"] if length == "3d" else out["length_horizontal_m"]
    out["eps_mm"] = 1000.0 * (imu - out["ref_length_m"])
    out["eps_pct"] = 100.0 * (imu - out["ref_length_m"]) / out["ref_length_m"]
    out["included"] = out["captured"].astype(bool) & (out["flags"] == "")
    cols = [c for c in base.columns if c != "flags"] + [
        "flags",
        "group",
        "device",
        "fs_used_hz",
        "fs_source",
        "ref_length_m",
        "eps_mm",
        "eps_pct",
        "included",
        "captured",
        "ref_length_3d_m",
        "ref_length_horizontal_m",
        "t_start_mocap_s",
        "t_end_mocap_s",
        "mocap_duration_s",
        "ref_events_length_m",
    ]
    return out[cols]


CONTACT_COLUMNS = [
    "subject",
    "trial",
    "side",
    "n_imu_contacts",
    "n_mocap_events",
    "n_matched",
    "lag_mean_ms",
    "lag_sd_ms",
    "n_mocap_strides",
    "duration_diff_mean_ms",
    "duration_diff_sd_ms",
    "offset_s",
    "offset_source",
    "clock_fs_hz",
    "clock_fs_source",
    "fs_used_hz",
    "fs_source",
    "sync_r",
    "frames_seen",
    "frames_rebuilt",
    "frames_filled",
    "n_long_gaps",
    "coverage",
    "n_strides",
    "n_captured",
    "n_included",
]


def contacts_frame(matches: Iterable[LegMatch]) -> pd.DataFrame:
    """Per leg and trial: IMU contacts against mocap events, the clock, the mocap's state.

    ``lag`` is IMU contact minus matched mocap event (mocap clock); ``duration_diff`` is
    the IMU's stride duration on its own clock minus the mocap's, over strides with both.
    """
    rows = []
    for m in matches:
        lag = 1000.0 * m.contact_lag_s
        dd = 1000.0 * (m.imu_duration_s - m.mocap_duration_s)
        dd = dd[np.isfinite(dd)]
        rows.append(
            {
                "subject": m.subject,
                "trial": m.trial,
                "side": m.side,
                "n_imu_contacts": int(m.contact_i.size),
                "n_mocap_events": m.events.n,
                "n_matched": int(lag.size),
                "lag_mean_ms": float(np.mean(lag)) if lag.size else np.nan,
                "lag_sd_ms": float(np.std(lag, ddof=1)) if lag.size > 1 else np.nan,
                "n_mocap_strides": int(dd.size),
                "duration_diff_mean_ms": float(np.mean(dd)) if dd.size else np.nan,
                "duration_diff_sd_ms": float(np.std(dd, ddof=1)) if dd.size > 1 else np.nan,
                "offset_s": m.clock.offset_s,
                "offset_source": m.clock.offset_source,
                "clock_fs_hz": m.clock.fs_hz,
                "clock_fs_source": m.clock.fs_source,
                "fs_used_hz": m.fs_used_hz,
                "fs_source": m.fs_source,
                "sync_r": m.sync.peak if m.sync is not None else np.nan,
                "frames_seen": m.frames_seen,
                "frames_rebuilt": m.frames_rebuilt,
                "frames_filled": m.frames_filled,
                "n_long_gaps": len(m.long_gaps_s),
                "coverage": m.coverage,
                "n_strides": m.n,
                "n_captured": int(m.captured.sum()),
                "n_included": int(m.included.sum()),
            }
        )
    return pd.DataFrame(rows, columns=CONTACT_COLUMNS)


def evaluate_study(
    study: Study | Iterable[Trial],
    *,
    calibration=None,
    base: LegParams | None = None,
    fs_option: float | None = None,
    allow_other_devices: bool = False,
    ic_feature: str = "jerkage",
    length: str = "horizontal",
    offset: str = "manifest",
    clock: str = "auto",
    max_gap_s: float = MAX_GAP_S,
    tolerance_s: float = MATCH_TOLERANCE_S,
    check_offset: bool = True,
    progress: Callable[[Trial], None] | None = None,
) -> Evaluation:
    """Process every trial with mocap and compare it with the mocap.

    Parameters
    ----------
    study:
        The study (trials without mocap are skipped, with a note).
    calibration, base, fs_option, allow_other_devices, ic_feature:
        As :func:`pipeline.study.process_trial` (``base`` defaults to ``LegParams()``).
    length:
        ``"horizontal"`` (default, as DESIGN.md) or ``"3d"``.
    offset, clock, max_gap_s, tolerance_s, check_offset:
        As :func:`match_leg`.
    progress:
        Called with each trial before it is processed.

    Raises
    ------
    InputError
        No trial has mocap, or any check of :func:`match_leg` fails.
    """
    if length not in LENGTHS:
        raise InputError(f"--length must be one of {', '.join(LENGTHS)}, got {length!r}")
    trials = study.trials if isinstance(study, Study) else tuple(study)
    runs, matches, notes = [], [], []
    for t in trials:
        if t.mocap is None or not t.mocap_links:
            notes.append((t.subject, t.trial, "", "no mocap: trial skipped"))
            continue
        if progress is not None:
            progress(t)
        run = process_trial(
            t,
            calibration=calibration,
            fs_option=fs_option,
            base=LegParams() if base is None else base,
            allow_other_devices=allow_other_devices,
            ic_feature=ic_feature,
        )
        runs.append(run)
        for side, leg in run.legs.items():
            if side not in t.mocap_links:
                notes.append((t.subject, t.trial, side, "no mocap markers for this leg: skipped"))
                continue
            m = match_leg(
                t,
                leg,
                offset=offset,
                clock=clock,
                max_gap_s=max_gap_s,
                tolerance_s=tolerance_s,
                check_offset=check_offset,
            )
            matches.append(m)
            notes += [(t.subject, t.trial, side, x) for x in m.notes]
            notes += [(t.subject, t.trial, side, f"runtime: {x}") for x in leg.notes]
    if not matches:
        raise InputError(
            "no trial of the study has mocap for any leg; give mocap_path and"
            " mocap_markers in the manifest"
        )
    strides = strides_frame(runs, matches, length)
    table = agreement_table(
        strides.assign(
            imu_m=strides["length_m" if length == "3d" else "length_horizontal_m"],
            ref_m=strides["ref_length_m"],
        ),
        length=length,
    )
    return Evaluation(
        tuple(runs), tuple(matches), strides, table, contacts_frame(matches), length, tuple(notes)
    )


FIGURE_MODES = ("first", "all", "none")


def evaluation_markdown(
    ev: Evaluation, title: str = "Agreement of IMU and mocap stride lengths"
) -> str:
    """``agreement.md``: Table 1, the contacts' timing against the mocap, the notes."""
    from .mocap_events import RULE
    from .stats import agreement_markdown

    lines = [agreement_markdown(ev.agreement, title)]
    c = ev.contacts
    n_inc = int(ev.strides["included"].sum())
    lines.append(
        f"{n_inc} of {len(ev.strides)} IMU strides counted (captured in full by the"
        " mocap and not flagged by the runtime).\n"
    )
    lines.append("## Initial contacts: IMU against mocap events\n")
    lines.append(
        f"Mocap events: {RULE} (independent of the IMU). Lag = IMU contact mapped"
        " onto the mocap clock minus its mocap event; duration difference = IMU"
        " stride duration on its own clock minus the mocap's.\n"
    )
    lines.append(
        "| subject | side | matched / IMU contacts | lag mean (ms) | lag SD (ms) "
        "| strides with both durations | duration diff mean (ms) | SD (ms) "
        "| clock rate (Hz) |"
    )
    lines.append("|" + "---|" * 9)
    for (subject, side), g in c.groupby(["subject", "side"], sort=False):
        lag_n = g.n_matched.sum()
        lag = _pooled(g.lag_mean_ms, g.lag_sd_ms, g.n_matched)
        dd = _pooled(g.duration_diff_mean_ms, g.duration_diff_sd_ms, g.n_mocap_strides)
        fs = ", ".join(
            f"{v:.3f} ({s})"
            for v, s in dict.fromkeys(zip(g.clock_fs_hz.round(3), g.clock_fs_source, strict=True))
        )
        if len(fs) > 60:
            fs = (
                f"{g.clock_fs_hz.min():.3f}-{g.clock_fs_hz.max():.3f}"
                f" ({', '.join(sorted(set(g.clock_fs_source)))})"
            )
        lines.append(
            f"| {subject} | {side} | {lag_n} / {g.n_imu_contacts.sum()} | {lag[0]:.1f} "
            f"| {lag[1]:.1f} | {g.n_mocap_strides.sum()} | {dd[0]:.1f} | {dd[1]:.1f} "
            f"| {fs} |"
        )
    lines.append("")
    if ev.notes:
        lines.append("## Notes\n")
        for subject, trial, side, note in ev.notes:
            lines.append(f"- {subject}/{trial}{' ' + side if side else ''}: {note}")
        lines.append("")
    return "\n".join(lines)


def _pooled(means, sds, ns) -> tuple[float, float]:
    """Mean and SD of pooled groups from their means, SDs and counts."""
    m = np.asarray(means, dtype=np.float64)
    s = np.nan_to_num(np.asarray(sds, dtype=np.float64))
    n = np.asarray(ns, dtype=np.float64)
    ok = (n > 0) & np.isfinite(m)
    if not ok.any():
        return (np.nan, np.nan)
    m, s, n = m[ok], s[ok], n[ok]
    mean = float(np.sum(n * m) / n.sum())
    if n.sum() < 2:
        return (mean, np.nan)
    ss = np.sum((n - 1) * s**2 + n * (m - mean) ** 2)
    return (mean, float(np.sqrt(ss / (n.sum() - 1))))


def write_evaluation(
    ev: Evaluation, out_dir, *, force: bool = False, figures: str = "first"
) -> list:
    """Write ``agreement.csv``, ``strides.csv``, ``contacts.csv``, ``agreement.md`` and
    the figures under ``out_dir``; every file atomic, none overwritten without ``force``.

    Parameters
    ----------
    figures:
        ``"first"`` (per subject: the agreement figure, and the trajectory and jerkage
        figures of its first trial), ``"all"`` (those of every trial) or ``"none"``.

    Returns
    -------
    The paths written.
    """
    from pathlib import Path

    from .._atomic import atomic_path, check_writable, write_text_atomic

    if figures not in FIGURE_MODES:
        raise InputError(f"--figures must be one of {', '.join(FIGURE_MODES)}, got {figures!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"'{out}': exists and is not a folder; choose another --out")
    plan = _figure_plan(ev, figures)
    targets = [out / n for n in ("agreement.csv", "strides.csv", "contacts.csv", "agreement.md")]
    targets += [out / "figures" / name for name, _ in plan]
    for p in targets:  # refuse before writing anything
        check_writable(p, force)
    written = []
    for frame, name in (
        (ev.agreement, "agreement.csv"),
        (ev.strides, "strides.csv"),
        (ev.contacts, "contacts.csv"),
    ):
        with atomic_path(out / name) as tmp:
            frame.to_csv(tmp, index=False)
        written.append(out / name)
    write_text_atomic(out / "agreement.md", evaluation_markdown(ev))
    written.append(out / "agreement.md")
    if plan:
        from ..plots import save

        for name, make in plan:
            save(make(), out / "figures" / name)
            written.append(out / "figures" / name)
    return written


def _figure_plan(ev: Evaluation, figures: str) -> list:
    """``[(file name, () -> Figure)]`` for the figures to write."""
    if figures == "none":
        return []
    from ..plots import plot_jerkage
    from .figures import plot_agreement, plot_trajectories

    plan = []
    imu_col = "length_m" if ev.length == "3d" else "length_horizontal_m"
    inc = ev.strides[ev.strides["included"]]
    subjects = list(dict.fromkeys(m.subject for m in ev.matches))
    runs = {(r.trial.subject, r.trial.trial): r for r in ev.runs}
    for subject in subjects:
        d = inc[inc["subject"] == subject]

        def agree(d=d, subject=subject):
            return plot_agreement(
                d[imu_col].to_numpy(float),
                d["ref_length_m"].to_numpy(float),
                d["side"].to_numpy(),
                f"{subject}: stride length, IMU against mocap ({len(d)} strides)",
                ev.length,
            )

        plan.append((f"{_safe(subject)}_agreement.png", agree))
        legs = [m for m in ev.matches if m.subject == subject]
        if figures == "first":
            first = legs[0].trial if legs else None
            legs = [m for m in legs if m.trial == first]
        for m in legs:
            run = runs[(m.subject, m.trial)]
            leg = run.legs[m.side]
            stem = f"{_safe(m.subject)}_{_safe(m.trial)}_{m.side}"

            def traj(m=m, run=run, leg=leg, stem=stem):
                t = run.trial
                track = plate_track(t.mocap, t.mocap_links[m.side].markers)
                at_c, _ = sample_track(track, m.contact_t_s)
                at_e, _ = sample_track(track, m.events.times_s)
                return plot_trajectories(
                    leg.result.position_m,
                    leg.result.contacts,
                    track.position_m,
                    at_c,
                    at_e,
                    up_axis=track.up_axis,
                    title=f"{stem}: trajectory",
                )

            def jerk(leg=leg, stem=stem):
                r = leg.result
                return plot_jerkage(
                    leg.recording.acc_m_s2,
                    r.feature,
                    r.contacts,
                    leg.fs_hz,
                    r.stance,
                    f"{stem}: acceleration and jerkage",
                )

            plan.append((f"{stem}_trajectory.png", traj))
            plan.append((f"{stem}_jerkage.png", jerk))
    return plan


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(name)) or "_"
