"""The evaluation's tables: ``strides.csv`` (the runtime's strides beside the mocap's
reference) and ``contacts.csv`` (per leg and trial, IMU contacts against mocap events)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from ..study import TrialRun, strides_table
from .match import LegMatch

__all__ = ["strides_frame", "contacts_frame", "REFERENCE_COLUMNS", "CONTACT_COLUMNS"]

#: The columns ``strides.csv`` has after the runtime's stride columns
#: (:data:`pipeline.study.STRIDE_COLUMNS`, whose ``stride_flags`` moves here, first).
REFERENCE_COLUMNS = [
    "stride_flags",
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


#: The columns :func:`strides_frame` adds per stride before the errors.
_EXTRA_COLUMNS = [
    "group",
    "device",
    "fs_used_hz",
    "fs_source",
    "ref_length_m",
    "ref_length_3d_m",
    "ref_length_horizontal_m",
    "captured",
    "trusted_",
    "t_start_mocap_s",
    "t_end_mocap_s",
    "mocap_duration_s",
    "ref_events_length_m",
]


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
                trusted_=False,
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
                trusted_=bool(m.trusted[k]),
                t_start_mocap_s=m.t_start_s[k],
                t_end_mocap_s=m.t_end_s[k],
                mocap_duration_s=m.mocap_duration_s[k],
                ref_events_length_m=(
                    m.ref_events_length_m if length == "3d" else m.ref_events_length_horizontal_m
                )[k],
            )
        extra.append(rec)
    # the columns named: a leg with no stride still gets them
    ext = pd.DataFrame(extra, index=base.index, columns=_EXTRA_COLUMNS)
    out = pd.concat([base, ext], axis=1)
    imu = out["length_m"] if length == "3d" else out["length_horizontal_m"]
    out["eps_mm"] = 1000.0 * (imu - out["ref_length_m"])
    out["eps_pct"] = 100.0 * (imu - out["ref_length_m"]) / out["ref_length_m"]
    # the match's own trust (evaluate_study may count turn strides)
    out["included"] = out["captured"].astype(bool) & out["trusted_"].astype(bool)
    return out[[c for c in base.columns if c != "stride_flags"] + REFERENCE_COLUMNS]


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
        lag = 1000.0 * m.info.contact_lag_s
        dd = 1000.0 * (m.imu_duration_s - m.mocap_duration_s)
        dd = dd[np.isfinite(dd)]
        rows.append(
            {
                "subject": m.subject,
                "trial": m.trial,
                "side": m.side,
                "n_imu_contacts": int(m.info.contact_i.size),
                "n_mocap_events": m.info.events.n,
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
                "frames_seen": m.info.frames_seen,
                "frames_rebuilt": m.info.frames_rebuilt,
                "frames_filled": m.info.frames_filled,
                "n_long_gaps": len(m.info.long_gaps_s),
                "coverage": m.info.coverage,
                "n_strides": m.n,
                "n_captured": int(m.captured.sum()),
                "n_included": int(m.included.sum()),
            }
        )
    return pd.DataFrame(rows, columns=CONTACT_COLUMNS)
