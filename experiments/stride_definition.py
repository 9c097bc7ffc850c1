"""Where a stride's length is read, and what clipping does to it, on the real recordings.

Two measurements behind :mod:`pipeline.strides` (issue 15), on every real recording with
a reference in ../shared/data (read as ``experiments/real_recordings.py`` reads them)::

    python experiments/real_recordings.py ...        # the table with the peers
    python experiments/stride_definition.py [--data ../shared/data] [--out DIR]

1. **Stride point.** Each stride of the runtime (default settings, the foot/shank's
   ``zupt="plain"``) is matched to its reference stride as the real-recordings harness
   does; its length is read at the contacts (``stride_point="contact"``) and in the
   stances after them (``"stance"``), for the IMU and for the reference marker itself
   (pyshoe: Vicon ``FOOT``; neura: the ankle joint centre), against the reference
   length (pyshoe: between the still stance positions; neura: between the middles of
   the reviewed stance periods). Per data set and per walk, mean +- SD in %.
2. **Saturation.** (a) Every recording's peaks clipped synthetically at 85 % and 70 %
   of each sensor's largest magnitude (gyroscope, accelerometer): the change of each
   stride's length against the unclipped recording, over the strides that reach the
   clip (same contacts only); (b) the pyshoe walks, whose gyroscope clips at about
   523 deg/s: the error of strides flagged ``gyro_saturated`` against the others of the
   same walk.

Writes ``stride_points.csv`` and ``saturation.csv`` to ``--out`` (default:
``stride-definition/``) and prints the tables.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "experiments"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import real_recordings as rr  # noqa: E402

from pipeline.io import read_mocap  # noqa: E402
from pipeline.process import process_leg  # noqa: E402
from pipeline.study import process_trial  # noqa: E402
from pipeline.types import Trial  # noqa: E402

#: Flags whose strides the comparison leaves out (their length is wrong or absent).
BAD = ("no_stance", "no_contact", "edge", "gap", "implausible")


def _marker(data: Path, case: rr.Case) -> np.ndarray:
    """``(rows, 2)`` horizontal reference-marker track in the reference's rows."""
    if case.dataset == "pyshoe-vicon":
        m = read_mocap(data / "pyshoe-vicon" / f"{case.name}_vicon.csv", fs_hz=200.0)
        return m.marker("FOOT")[:, :2]
    v = pd.read_csv(data / "neura-sparse-sample" / "vicon" / "S02-Trial-Walk-1.csv", comment="/")
    key = "LTIO" if case.rec.side == "left" else "RTIO"
    return v[[f"{key}_1", f"{key}_2"]].to_numpy(np.float64)


def stride_points(data: Path, cases: list[rr.Case]) -> pd.DataFrame:
    rows = []
    for case in (c for c in cases if c.kind == "strides"):
        rec = case.rec
        trial = Trial(subject="s", trial=case.name, **{rec.side: rec})
        mk = _marker(data, case)
        runs_ = {
            sp: process_trial(trial, base=rr.default_params(case.mount).replace(stride_point=sp))
            for sp in ("contact", "stance")
        }
        base = runs_["stance"].legs[rec.side].result.strides
        r0 = rr._rows(rec, base.i_start) - case.ref_row_offset
        r1 = rr._rows(rec, base.i_end) - case.ref_row_offset
        j = rr.match(r0, r1, case.ref)
        for k in np.flatnonzero(j >= 0):
            ref = case.ref.length_m[j[k]]
            if not np.isfinite(ref):
                continue
            row = {"group": case.group, "recording": case.name, "stride": int(k)}
            row["stride_flags"] = base.flags[k]
            row["ref_m"] = ref
            for sp, run in runs_.items():
                s = run.legs[rec.side].result.strides
                row[f"imu_{sp}_m"] = s.length_horizontal_m[k]
                a = int(rr._rows(rec, [s.i_length_start[k]])[0]) - case.ref_row_offset
                b = int(rr._rows(rec, [s.i_length_end[k]])[0]) - case.ref_row_offset
                ok = 0 <= a < mk.shape[0] and 0 <= b < mk.shape[0]
                row[f"ref_at_{sp}_m"] = float(np.linalg.norm(mk[b] - mk[a])) if ok else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _pct(x, ref):
    return (x - ref) / ref * 100.0


def _ms(x: pd.Series) -> str:
    x = x.dropna()
    return f"{x.mean():+.2f} +- {x.std():.2f} (N={x.size})" if x.size > 1 else "-"


def print_points(d: pd.DataFrame) -> None:
    ok = ~d["stride_flags"].fillna("").str.contains("|".join(BAD))
    slow = d["recording"] == "2017-11-22-11-49-03"  # the slow, short-stepped walk
    print("1. Stride point: error in % of the reference (valid strides)")
    cols = ("imu_contact_m", "imu_stance_m", "ref_at_contact_m", "ref_at_stance_m")
    print(f"   {'data set':34s}" + "".join(f"{c:>28s}" for c in cols))
    for label, sel in (("", ok), (" without the slow walk", ok & ~slow)):
        for g, x in d[sel].groupby("group", sort=False):
            line = f"   {(g + label)[:34]:34s}"
            line += "".join(f"{_ms(_pct(x[c], x['ref_m'])):>28s}" for c in cols)
            print(line)
    print("   per walk:")
    for (g, r), x in d[ok].groupby(["group", "recording"], sort=False):
        line = f"   {g[:16]:16s} {r[:19]:19s}"
        line += "".join(f"{_ms(_pct(x[c], x['ref_m'])):>28s}" for c in cols)
        print(line)


def saturation(cases: list[rr.Case], within: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for case in cases:
        rec = case.rec
        fs = float(rec.fs_nominal_hz or 100.0)
        base = process_leg(rec.acc_m_s2, rec.gyr_rad_s, fs, rr.default_params(case.mount))
        L0 = base.strides.length_horizontal_m
        for sensor in ("gyr", "acc"):
            x = rec.gyr_rad_s if sensor == "gyr" else rec.acc_m_s2
            top = float(np.abs(x).max())
            for frac in (0.85, 0.7):
                lim = frac * top
                xc = np.clip(x, -lim, lim)
                acc, gyr = (rec.acc_m_s2, xc) if sensor == "gyr" else (xc, rec.gyr_rad_s)
                res = process_leg(acc, gyr, fs, rr.default_params(case.mount))
                row = {
                    "dataset": case.dataset,
                    "recording": case.name,
                    "sensor": sensor,
                    "clip": frac,
                }
                if not np.array_equal(res.contacts, base.contacts):
                    row["note"] = "contacts moved"
                    rows.append(row)
                    continue
                hit = (np.abs(x) > lim).any(axis=1)
                c = np.concatenate([[0], np.cumsum(hit)])
                s = base.strides
                n_hit = c[s.i_length_end + 1] - c[s.i_length_start]
                sel = (n_hit > 0) & np.isfinite(L0) & (L0 > 0.3)
                d = _pct(res.strides.length_horizontal_m, L0)[sel]
                row.update(
                    n_strides=int(sel.sum()),
                    median_clipped_samples=float(np.median(n_hit[sel])) if sel.any() else 0.0,
                    mean_pct=float(np.mean(d)) if d.size else np.nan,
                    sd_pct=float(np.std(d, ddof=1)) if d.size > 1 else np.nan,
                    max_abs_pct=float(np.max(np.abs(d))) if d.size else np.nan,
                )
                rows.append(row)
    out = pd.DataFrame(rows)
    print("\n2a. Synthetic clipping at 85 % / 70 % of each sensor's peak: length change, %")
    with pd.option_context("display.width", 200, "display.max_rows", 200):
        print(out.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    print("\n2b. pyshoe (gyroscope clips at ~523 deg/s): gyro_saturated vs not, same walk")
    w = within[within["group"] == "pyshoe-vicon"].copy()
    w["pct"] = _pct(w["imu_stance_m"], w["ref_m"])
    fl = w["stride_flags"].fillna("")
    w = w[~fl.str.contains("|".join(BAD))]
    w["clipped"] = w["stride_flags"].fillna("").str.contains("gyro_saturated")
    for r, x in w.groupby("recording"):
        a, b = x[x.clipped]["pct"], x[~x.clipped]["pct"]
        if a.size and b.size:
            print(f"   {r}: clipped {_ms(a)}, not {_ms(b)}, difference {a.mean() - b.mean():+.2f}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(rr.DEFAULT_DATA))
    ap.add_argument("--out", default="stride-definition")
    args = ap.parse_args(argv)
    data = Path(args.data)
    cases, missing = rr.load_cases(data, "raw", log=lambda *a: None)
    for m in missing:
        print(f"skipped: {m}")
    pts = stride_points(data, cases)
    print_points(pts)
    sat = saturation(cases, pts)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pts.to_csv(out / "stride_points.csv", index=False)
    sat.to_csv(out / "saturation.csv", index=False)
    print(f"\nwrote {out / 'stride_points.csv'} and {out / 'saturation.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
