"""The seed's plain zero-velocity update on a real shank: can it give 0.4-5.7 %?

The seed (Visi et al. 2017) reports 0.4-5.7 % mean stride-length error (SD 1.3-2.7 %)
from shank IMUs with a plain zero-velocity update; on the simulated shank the same
algorithm under-reads by several times that. This experiment measures on the real shanks of
``../shared/data/neura-sparse-sample`` (one healthy walker, Xsens at 100 Hz, Vicon joint
centres row for row) what the seed's algorithm does there, and why::

    python experiments/seed_on_real_shank.py [--data ../shared/data] [--out DIR] [--no-search]

It prints, per shank sensor (both shanks, both sensor places):

1. the sensor's height above the point it pivots about in stance: from its own data
   (:func:`real_recordings.pivot_radius_fit`) and, independently, from the markers (the
   point on the ankle-to-knee line whose specific force matches the sensor's ``|a|``);
2. the seed's stride error, mean +- SD %, against the Vicon reference (the ankle between
   the middles of the reviewed stances, :func:`real_recordings.neura_reference`), over
   all matched strides and over the straight ones (the foot turns by at most 30 deg),
   with the seed's settings read two ways: ``as written`` (0.05 g on the acceleration
   alone, MATLAB's filter edges, lengths at the contacts) and gaitcal's ``--defaults
   seed`` (the same threshold, ZUPT and AHRS, with gaitcal's angular-rate gate, rest-
   level filter and lengths in stance); beside them the seed's 3D length and gaitcal's
   shank default (the pivot update: ``omega x r`` held in stance instead of zero);
3. what the shank does in the detected stance: stance share of each stride, the angular
   rate there, the sensor's true speed there (from the markers and as ``|omega| r``), the
   distance it travels in stance, and the error the plain update makes on the sensor's
   *true* motion (marker acceleration integrated by :func:`pipeline.integration.integrate`
   with the same stance and stride points: the error with exact data), and the same
   integration holding the markers' stance velocity (a check that returns the reference);
   the IMU's error against the sensor point between its own stride points (the seed's
   reference) beside the one against the ankle;
4. the error against the threshold (0.01-0.5 g) and the sensor height;
5. every plain-ZUPT setting the seed's text leaves open (threshold, stance filter, AHRS,
   filter edges, stride points) with the acceleration alone for stance (the seed's text)
   or with an angular-rate gate (a detector on another quantity), and which of them land
   inside the seed's 0.4-5.7 % with an SD under 2.7 % at each sensor height; apart, the
   seed's 256 Hz (the recordings resampled) and its 3D stride length;
6. the verdict: what the seed must have done for its figures.

Straight strides are few (3 left, 4 right per sensor): the figures describe one walker.
Exits 0 with a message when the data folder is absent.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from experiments._sibling import sibling  # noqa: E402
from pipeline.constants import STANDARD_GRAVITY_M_S2  # noqa: E402
from pipeline.integration import integrate  # noqa: E402
from pipeline.io import read_imu  # noqa: E402
from pipeline.mounts import mount_params  # noqa: E402
from pipeline.params import LegParams  # noqa: E402
from pipeline.study import process_trial  # noqa: E402
from pipeline.types import LegRecording, Trial  # noqa: E402

RR = sibling("real_recordings")

DEFAULT_DATA = Path(os.environ.get("GAITCAL_SHARED_DATA", ROOT.parent / "shared" / "data"))
NEURA = "neura-sparse-sample"
SHANKS = ("L_LowLeg", "R_LowLeg", "L_LowLeg2", "R_LowLeg2")
FS_HZ = 100.0
G = STANDARD_GRAVITY_M_S2

#: The seed's range of mean errors (%, absolute) and its largest SD (%), Table 1.
SEED_MEAN_PCT = (0.4, 5.7)
SEED_SD_MAX_PCT = 2.7

#: The seed's settings as its text and Madgwick's script have them: plain ZUPT, 0.05 g on
#: the filtered acceleration alone (no angular-rate gate), MATLAB's filtfilt edges (its
#: 0.001 Hz high-pass), stride length between the positions at the initial contacts.
SEED_AS_WRITTEN = mount_params("shank", defaults="seed").replace(
    stationary_gyr_rad_s=None, filter_edge="matlab", stride_point="contact"
)
#: gaitcal's ``--defaults seed``: the seed's ZUPT, threshold and AHRS with gaitcal's
#: angular-rate gate, rest-level stance filter and stride lengths read in stance.
SEED_GAITCAL = mount_params("shank", defaults="seed")
READINGS = {"as written": SEED_AS_WRITTEN, "--defaults seed": SEED_GAITCAL}
#: gaitcal's shank default, for comparison: the same threshold and AHRS, the stance
#: velocity ``omega x r`` about the ankle (radius estimated per bout) instead of zero.
PIVOT = mount_params("shank")

THRESHOLDS_G = (0.01, 0.02, 0.03, 0.05, 0.1, 0.2, 0.3, 0.5)


@dataclass
class Shank:
    """One real shank sensor, its reference and where it sits."""

    segment: str
    side: str
    rec: LegRecording
    ref: object  # real_recordings.Reference, rows of the cut CSVs
    offset: int  # raw-export row of the reference's row 0
    height_fit_m: float  # from the sensor's own stance data
    fit_share: float
    height_markers_m: float  # from the markers (specific-force match)


def _vicon(data: Path) -> pd.DataFrame:
    return pd.read_csv(data / NEURA / "vicon" / "S02-Trial-Walk-1.csv", comment="/")


def _joint(vicon: pd.DataFrame, name: str) -> np.ndarray:
    return vicon[[f"{name}_{k}" for k in (1, 2, 3)]].to_numpy(np.float64)


def shank_point(vicon: pd.DataFrame, side: str, height_m: float) -> np.ndarray:
    """``(n, 3)`` position (m, Vicon world, z up) of the point ``height_m`` above the
    ankle joint centre on the ankle-to-knee line of leg ``side``."""
    s = side[0].upper()
    ankle, knee = _joint(vicon, f"{s}TIO"), _joint(vicon, f"{s}FEO")
    u = (knee - ankle) / np.linalg.norm(knee - ankle, axis=1)[:, None]
    return ankle + height_m * u


def _second_difference(p: np.ndarray, fs_hz: float) -> np.ndarray:
    """Acceleration ``(n, 3)`` whose forward-Euler integrals give back ``p``'s steps."""
    a = np.zeros_like(p)
    a[1:-1] = (p[2:] - 2.0 * p[1:-1] + p[:-2]) * fs_hz**2
    return a


def marker_height(
    vicon: pd.DataFrame, rec: LegRecording, side: str, offset: int, rows: np.ndarray
) -> float:
    """The height (m) above the ankle on the ankle-to-knee line whose specific force
    magnitude best matches the sensor's ``|a|`` (least squares over ``rows`` of the
    reference, smoothed over 50 ms on both), independent of the sensor's gyroscope."""
    from scipy.ndimage import uniform_filter1d

    acc = np.linalg.norm(rec.acc_m_s2[offset : offset + len(vicon)], axis=1)
    acc = uniform_filter1d(acc, 5)
    best, best_cost = np.nan, np.inf
    for h in np.arange(0.0, 0.451, 0.005):
        f = _second_difference(shank_point(vicon, side, h), FS_HZ)
        f[:, 2] += G
        mag = uniform_filter1d(np.linalg.norm(f, axis=1), 5)
        cost = float(np.mean((mag[rows] - acc[rows]) ** 2))
        if cost < best_cost:
            best, best_cost = float(h), cost
    return best


def load_shanks(data: Path) -> list[Shank]:
    """The four shank sensors (whole MT Manager exports), each with its reference."""
    base = data / NEURA
    serials = pd.read_csv(base / "rawimu" / "serials.csv").set_index("segment")
    flags = pd.read_csv(base / "step-detect" / "S02-Trial-Walk-1-revStepDetect.csv")
    vicon = _vicon(data)
    out = []
    for seg in SHANKS:
        side = "left" if seg.startswith("L_") else "right"
        path = base / "rawimu" / serials.loc[seg, "raw_file"]
        offset = int(serials.loc[seg, "first_raw_row"])
        rec = read_imu(path, side=side, subject="S02", trial="Walk-1", device=seg)
        ref = RR.neura_reference(data, side)
        stance_rows = np.flatnonzero(flags["stepL" if side == "left" else "stepR"].to_numpy())
        h_fit, share = RR.pivot_radius_fit(path, stance_rows + offset)
        # the walk, from the first reference stride's start to the last one's end
        walk = np.arange(int(ref.start[0]), int(ref.end[-1]))
        h_mk = marker_height(vicon, rec, side, offset, walk)
        out.append(Shank(seg, side, rec, ref, offset, h_fit, share, h_mk))
    return out


# --------------------------------------------------------------------------- one run


@dataclass
class SeedRun:
    """The runtime on one shank with one setting, and its matched strides."""

    strides: pd.DataFrame  # imu_m, ref_m, eps_pct, turn_deg, straight, flags, a, b (cut rows)
    stance: np.ndarray  # over the raw export's rows
    zero_velocity_share: float  # median over strides of stance time / stride time
    walk_stance_share: float  # share of the walk's samples in stance


def run_seed(
    shank: Shank, params: LegParams, rec: LegRecording | None = None, length: str = "horizontal"
) -> SeedRun:
    """The runtime with ``params`` on ``shank`` (or on ``rec``, a resampled copy, whose
    rows are mapped back by its rate), matched to the reference strides. ``length``:
    the IMU's horizontal stride length, or ``"3d"`` (the seed's Euclidean distance between
    the contact points; the reference stays horizontal, on a level floor the same)."""
    rec = rec or shank.rec
    trial = Trial(subject="S02", trial="Walk-1", **{shank.side: rec})
    leg = process_trial(trial, base=params).legs[shank.side]
    s = leg.result.strides
    k = FS_HZ / leg.fs_hz  # reference rows per sample
    r0 = s.i_start * k - shank.offset
    r1 = s.i_end * k - shank.offset
    j = RR.match(r0, r1, shank.ref)
    imu_all = s.length_m if length == "3d" else s.length_horizontal_m
    m = (j >= 0) & np.isfinite(imu_all)
    ref_m = shank.ref.length_m[j[m]]
    imu_m = imu_all[m]
    turn = shank.ref.turn_deg[j[m]]
    df = pd.DataFrame(
        {
            "ref_stride": j[m],
            "imu_m": imu_m,
            "ref_m": ref_m,
            "eps_pct": (imu_m - ref_m) / ref_m * 100.0,
            "turn_deg": turn,
            "straight": np.abs(turn) <= RR.TURN_DEG,
            "flags": np.asarray(s.flags, dtype=object)[m] if s.n else [],
            "a": np.round(s.i_length_start[m] * k).astype(np.int64) - shank.offset,
            "b": np.round(s.i_length_end[m] * k).astype(np.int64) - shank.offset,
        }
    )
    share = s.zero_velocity_s / s.duration_s
    a0 = int(round((shank.ref.start[0] + shank.offset) / k))
    a1 = int(round((shank.ref.end[-1] + shank.offset) / k))
    return SeedRun(
        df,
        leg.result.stance,
        float(np.nanmedian(share)) if s.n else np.nan,
        float(np.mean(leg.result.stance[a0:a1])),
    )


def _mean_sd(x: pd.Series) -> tuple[float, float, int]:
    x = np.asarray(x, dtype=np.float64)
    sd = float(np.std(x, ddof=1)) if x.size > 1 else np.nan
    return (float(np.mean(x)) if x.size else np.nan), sd, int(x.size)


def error(run: SeedRun, straight: bool = True) -> tuple[float, float, int]:
    """Mean and SD (%) and N of the matched strides (only the straight ones by default)."""
    d = run.strides
    return _mean_sd(d.loc[d["straight"], "eps_pct"] if straight else d["eps_pct"])


# --------------------------------------------------------------------------- kinematics


def stance_kinematics(shank: Shank, run: SeedRun, vicon: pd.DataFrame) -> dict:
    """What the shank does in the stance the seed's detector finds, during the walk.

    The sensor's true motion is that of the point at its fitted height on the
    ankle-to-knee line (Vicon joint centres). ``zupt_on_truth_pct`` is the plain update's
    error on that true motion: its acceleration integrated by the runtime's own
    :func:`~pipeline.integration.integrate` with the detected stance, read at the same
    stride points, against the same reference (straight strides).
    """
    n = len(vicon)
    st = run.stance[shank.offset : shank.offset + n]
    walk = np.zeros(n, dtype=bool)
    walk[int(shank.ref.start[0]) : int(shank.ref.end[-1])] = True
    sw = st & walk
    p = shank_point(vicon, shank.side, shank.height_fit_m)
    v_h = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1) * FS_HZ
    v_h = np.append(v_h, v_h[-1])
    gyr = np.linalg.norm(shank.rec.gyr_rad_s[shank.offset : shank.offset + n], axis=1)
    travelled = v_h / FS_HZ
    res = integrate(_second_difference(p, FS_HZ), st, FS_HZ)
    d = run.strides[run.strides["straight"]]
    ok = (d["a"] >= 0) & (d["b"] < n)
    d = d[ok]
    est = np.linalg.norm(res.position_m[d["b"], :2] - res.position_m[d["a"], :2], axis=1)
    truth_eps = (est - d["ref_m"].to_numpy()) / d["ref_m"].to_numpy() * 100.0
    # the check of the machinery: the markers' own velocity held in stance instead of zero
    v = np.zeros_like(p)
    v[:-1] = np.diff(p, axis=0) * FS_HZ
    held = integrate(_second_difference(p, FS_HZ), st, FS_HZ, stance_velocity_m_s=v)
    est_v = np.linalg.norm(held.position_m[d["b"], :2] - held.position_m[d["a"], :2], axis=1)
    held_eps = (est_v - d["ref_m"].to_numpy()) / d["ref_m"].to_numpy() * 100.0
    # the seed's own reference: the sensor point (the plate) between the IMU's stride points
    own = np.linalg.norm(p[d["b"], :2] - p[d["a"], :2], axis=1)
    own_eps = (d["imu_m"].to_numpy() - own) / own * 100.0
    return {
        "stance_share_of_stride": run.zero_velocity_share,
        "stance_share_of_walk": float(sw.sum() / walk.sum()),
        "gyr_in_stance_deg_s": float(np.rad2deg(np.median(gyr[sw]))),
        "speed_markers_m_s": float(np.mean(v_h[sw])),
        "speed_omega_r_m_s": float(np.mean(gyr[sw]) * shank.height_fit_m),
        "stance_travel_pct": float(travelled[sw].sum() / travelled[walk].sum() * 100.0),
        "zupt_on_truth_pct": float(np.mean(truth_eps)) if truth_eps.size else np.nan,
        "imu_vs_sensor_point_pct": float(np.mean(own_eps)) if own_eps.size else np.nan,
        "zupt_markers_velocity_pct": float(np.mean(held_eps)) if held_eps.size else np.nan,
    }


# --------------------------------------------------------------------------- settings


def resampled(rec: LegRecording, fs_hz: float) -> LegRecording:
    """``rec`` resampled (polyphase, scipy) from 100 Hz to ``fs_hz`` (the seed's 256)."""
    from fractions import Fraction

    from scipy.signal import resample_poly

    f = Fraction(fs_hz / FS_HZ).limit_denominator(100)
    acc = resample_poly(rec.acc_m_s2, f.numerator, f.denominator, axis=0, padtype="line")
    gyr = resample_poly(rec.gyr_rad_s, f.numerator, f.denominator, axis=0, padtype="line")
    return LegRecording(
        side=rec.side,
        acc_m_s2=acc,
        gyr_rad_s=gyr,
        fs_nominal_hz=float(fs_hz),
        subject=rec.subject,
        trial=rec.trial,
        device=rec.device,
        source=rec.source,
    )


#: The plain-ZUPT settings the seed's text leaves open (the threshold, the stance
#: filter, a rate gate or none, the AHRS, the filter edges, where the length is read).
SEARCH = {
    "threshold_g": THRESHOLDS_G,
    "lp_cutoff_hz": (2.0, 5.0, 10.0),
    "gate_deg_s": (None, 30.0, 40.0, 60.0, 80.0),
    "ahrs": ("mahony", "vqf"),
    "filter_edge": ("matlab", "rest"),
    "stride_point": ("contact", "stance"),
}


def search_settings(shanks: list[Shank]) -> pd.DataFrame:
    """Every combination of :data:`SEARCH` on every shank: straight-stride error."""
    rows = []
    names = list(SEARCH)
    for values in itertools.product(*SEARCH.values()):
        c = dict(zip(names, values, strict=True))
        p = SEED_AS_WRITTEN.replace(
            stationary_threshold_m_s2=c["threshold_g"] * G,
            lp_cutoff_hz=c["lp_cutoff_hz"],
            stationary_gyr_rad_s=None if c["gate_deg_s"] is None else np.deg2rad(c["gate_deg_s"]),
            ahrs=c["ahrs"],
            filter_edge=c["filter_edge"],
            stride_point=c["stride_point"],
        )
        for sh in shanks:
            mean, sd, n = error(run_seed(sh, p))
            rows.append({**c, "segment": sh.segment, "mean_pct": mean, "sd_pct": sd, "n": n})
    return pd.DataFrame(rows)


def in_seed_range(mean_pct: float, sd_pct: float) -> bool:
    """A mean error of 0.4-5.7 % (either sign) with an SD of at most 2.7 %."""
    lo, hi = SEED_MEAN_PCT
    return bool(lo <= abs(mean_pct) <= hi and sd_pct <= SEED_SD_MAX_PCT)


def place(segment: str) -> str:
    return "low (LowLeg)" if segment.endswith("LowLeg") else "mid (LowLeg2)"


#: A setting counts in the search only where it measures at least this many of a
#: side's straight strides (3 left, 4 right): one that loses stances is not a candidate.
MIN_STRAIGHT = 3


def detector(gate_deg_s: float | None) -> str:
    """``"acceleration"`` (the seed's text: a threshold on the filtered |a| alone) or
    ``"acceleration + rate"`` (with an angular-rate gate: a detector on another quantity)."""
    return "acceleration" if gate_deg_s is None or not np.isfinite(gate_deg_s) else "acc + rate"


def verdict_by_place(search: pd.DataFrame) -> pd.DataFrame:
    """Per sensor place and stance detector: how many settings put both sides inside the
    seed's range (:func:`in_seed_range`), and the setting closest to zero error (the
    smaller |mean| on the worse side), among those that measure :data:`MIN_STRAIGHT`
    straight strides on both sides."""
    s = search.assign(
        place=search["segment"].map(place),
        detector=search["gate_deg_s"].map(detector),
        gate=search["gate_deg_s"].fillna(0.0),
    )
    keys = [k if k != "gate_deg_s" else "gate" for k in SEARCH]
    out = []
    for (pl, det), g in s.groupby(["place", "detector"], sort=False):
        per = g.groupby(keys).agg(
            worst_abs_mean=("mean_pct", lambda x: float(np.max(np.abs(x)))),
            best_abs_mean=("mean_pct", lambda x: float(np.min(np.abs(x)))),
            mean_of_sides=("mean_pct", "mean"),
            worst_sd=("sd_pct", "max"),
            n_min=("n", "min"),
            sides=("n", "size"),
        )
        per = per[(per["sides"] == 2) & (per["n_min"] >= MIN_STRAIGHT)]
        inside = per[
            (per["best_abs_mean"] >= SEED_MEAN_PCT[0])
            & (per["worst_abs_mean"] <= SEED_MEAN_PCT[1])
            & (per["worst_sd"] <= SEED_SD_MAX_PCT)
        ]
        row = {"place": pl, "detector": det, "settings": len(per), "inside_seed_range": len(inside)}
        if len(per):
            closest = per.sort_values("worst_abs_mean").head(1)
            row.update(
                closest=", ".join(
                    f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                    for k, v in zip(keys, closest.index[0], strict=True)
                ),
                closest_worst_abs_mean_pct=float(closest["worst_abs_mean"].iloc[0]),
                closest_mean_pct=float(closest["mean_of_sides"].iloc[0]),
                closest_worst_sd_pct=float(closest["worst_sd"].iloc[0]),
                least_under_read_pct=float(per["worst_abs_mean"].min()),
            )
        out.append(row)
    return pd.DataFrame(out)


# --------------------------------------------------------------------------- main


def _pm(m: float, s: float, n: int | None = None) -> str:
    if not np.isfinite(m):
        return "-"
    sd = f"{s:.1f}" if np.isfinite(s) else "?"
    return f"{m:+.1f} +- {sd}" + (f" (N={n})" if n is not None else "")


def measure(data: Path, search: bool = True, log=print) -> dict:
    """Every figure of the report, as tables (see the module docstring)."""
    shanks = load_shanks(data)
    vicon = _vicon(data)
    readings = {**READINGS, "as written, 3D": SEED_AS_WRITTEN, "pivot (gaitcal)": PIVOT}
    main_rows, kin_rows = [], []
    for sh in shanks:
        for lab, p in readings.items():
            r = run_seed(sh, p, length="3d" if lab.endswith("3D") else "horizontal")
            row = {
                "segment": sh.segment,
                "place": place(sh.segment),
                "height_fit_m": sh.height_fit_m,
                "height_markers_m": sh.height_markers_m,
                "reading": lab,
            }
            for straight, tag in ((True, "straight"), (False, "all")):
                m, s, n = error(r, straight)
                row.update({f"{tag}_mean_pct": m, f"{tag}_sd_pct": s, f"{tag}_n": n})
            main_rows.append(row)
            if lab == "as written":
                kin_rows.append({"segment": sh.segment, **stance_kinematics(sh, r, vicon)})
    scan = []
    for sh in shanks:
        for thr in THRESHOLDS_G:
            for lab, p in READINGS.items():
                r = run_seed(sh, p.replace(stationary_threshold_m_s2=thr * G))
                m, s, n = error(r)
                scan.append(
                    {
                        "segment": sh.segment,
                        "reading": lab,
                        "threshold_g": thr,
                        "mean_pct": m,
                        "sd_pct": s,
                        "n": n,
                        "stance_share": r.walk_stance_share,
                    }
                )
    rate = []
    for sh in shanks:
        for lab, p in READINGS.items():
            m, s, n = error(run_seed(sh, p, resampled(sh.rec, 256.0)))
            rate.append({"segment": sh.segment, "reading": lab, "mean_pct": m, "sd_pct": s, "n": n})
    out = {
        "main": pd.DataFrame(main_rows),
        "kinematics": pd.DataFrame(kin_rows),
        "scan": pd.DataFrame(scan),
        "rate256": pd.DataFrame(rate),
    }
    if search:
        log("searching the plain-ZUPT settings ...")
        out["search"] = search_settings(shanks)
        out["verdict"] = verdict_by_place(out["search"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="the shared data folder")
    ap.add_argument("--out", help="write the tables here as CSV")
    ap.add_argument("--no-search", action="store_true", help="skip the settings search")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not (data / NEURA / "rawimu" / "serials.csv").exists():
        print(f"skipped: {NEURA} not found under {data} (the real shank recording is needed)")
        return 0
    res = measure(data, search=not args.no_search)
    print_report(res)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for name in ("main", "kinematics", "scan", "rate256", "search", "verdict"):
            if name in res:
                res[name].to_csv(out / f"{name}.csv", index=False)
        print(f"\nwrote the tables to {out}/")
    return 0


def print_report(res: dict) -> None:
    print(
        "\nThe seed's plain ZUPT on the real shanks (neura-sparse-sample S02, Xsens 100 Hz,"
        " 0.05 g; eps = IMU - Vicon ankle between stance middles, horizontal stride, %;"
        " straight: the foot turns by <= 30 deg)\n"
    )
    main = res["main"]
    labels = list(dict.fromkeys(main["reading"]))
    head = f"{'sensor':10s} {'place':14s} {'height m':>8s} {'markers':>7s}" + "".join(
        f" | {lab + ': straight':>24s} {'all':>14s}" for lab in labels
    )
    print(head)
    print("-" * len(head))
    for seg, g in main.groupby("segment", sort=False):
        r0 = g.iloc[0]
        line = f"{seg:10s} {r0.place:14s} {r0.height_fit_m:8.3f} {r0.height_markers_m:7.3f}"
        for lab in labels:
            r = g[g["reading"] == lab].iloc[0]
            line += (
                f" | {_pm(r.straight_mean_pct, r.straight_sd_pct, int(r.straight_n)):>24s}"
                f" {_pm(r.all_mean_pct, r.all_sd_pct):>14s}"
            )
        print(line)
    print(
        "\n(height: the sensor's distance from the point it turns about in stance, fitted to its"
        " own data; markers: the point on the ankle-to-knee line whose |specific force| matches"
        " the sensor's)"
    )
    print(
        "\nIn the detected stance (seed as written, 0.05 g), during the walk: its share of each"
        " stride (median) and of the walk; |omega| (median); the sensor's true horizontal speed"
        " (mean; from the markers, and |omega| r); the distance the sensor travels in it (% of"
        " the walk); the plain update's error on the markers' motion of the sensor point (its"
        " acceleration integrated with the same stance and stride points); the IMU's error"
        " against the sensor point itself between its own stride points (the seed's reference)"
    )
    k = res["kinematics"]
    print(
        f"{'sensor':10s} {'stride':>6s} {'walk':>5s} {'|w| deg/s':>9s} {'v mk m/s':>8s}"
        f" {'|w|r m/s':>8s} {'travel %':>8s} {'ZUPT on markers %':>17s} {'vs sensor point %':>17s}"
    )
    for _, r in k.iterrows():
        print(
            f"{r.segment:10s} {r.stance_share_of_stride:6.2f} {r.stance_share_of_walk:5.2f}"
            f" {r.gyr_in_stance_deg_s:9.0f} {r.speed_markers_m_s:8.2f} {r.speed_omega_r_m_s:8.2f}"
            f" {r.stance_travel_pct:8.1f} {r.zupt_on_truth_pct:+17.1f}"
            f" {r.imu_vs_sensor_point_pct:+17.1f}"
        )
    print(
        "\nError (straight strides, mean %; - where a side keeps under 2) against the threshold (g):"
    )
    scan = res["scan"]
    for lab in READINGS:
        s = scan[scan["reading"] == lab]
        print(f"  {lab}")
        print("    " + f"{'sensor':10s}" + "".join(f"{t:>8.2f}" for t in THRESHOLDS_G))
        for seg, g in s.groupby("segment", sort=False):
            cells = [
                f"{v:>+8.1f}" if np.isfinite(v) and n >= 2 else f"{'-':>8s}"
                for v, n in zip(g["mean_pct"], g["n"], strict=True)
            ]
            print("    " + f"{seg:10s}" + "".join(cells))
        shares = s.groupby("threshold_g")["stance_share"].median()
        print(
            "    "
            + f"{'stance/walk':10s}"
            + "".join(f"{v:>8.2f}" for v in shares.reindex(THRESHOLDS_G))
        )
    print(
        "\nAt the seed's 256 Hz (the recordings resampled from 100 Hz), 0.05 g, straight strides:"
    )
    for _, r in res["rate256"].iterrows():
        print(f"  {r.segment:10s} {r.reading:16s} {_pm(r.mean_pct, r.sd_pct, int(r.n))}")
    if "verdict" in res:
        print(
            f"\nEvery plain-ZUPT setting ({' x '.join(f'{k} {len(v)}' for k, v in SEARCH.items())})"
            f" that measures >= {MIN_STRAIGHT} straight strides a side: how many put both sides"
            f" inside the seed's |mean| {SEED_MEAN_PCT[0]}-{SEED_MEAN_PCT[1]} % with SD <="
            f" {SEED_SD_MAX_PCT} %, and the one that under-reads least"
        )
        for _, r in res["verdict"].iterrows():
            line = f"  {r.place:14s} {r.detector:12s}: {r.inside_seed_range} of {r.settings}"
            if r.settings:
                line += (
                    f"; least under-read: {r.closest} (worse side |mean|"
                    f" {r.closest_worst_abs_mean_pct:.1f} %, mean of the sides"
                    f" {r.closest_mean_pct:+.1f} %, SD <= {r.closest_worst_sd_pct:.1f} %)"
                )
            print(line)
    print_verdict(res)


def print_verdict(res: dict) -> None:
    """The finding in words, from the figures above."""
    main = res["main"]
    seed = main[main["reading"] == "as written"].set_index("segment")
    low = seed[seed["place"].str.startswith("low")]
    mid = seed[seed["place"].str.startswith("mid")]
    piv = main[main["reading"] == "pivot (gaitcal)"]
    print("\nVerdict:")
    print(
        f"  - The seed's algorithm as written (0.05 g) under-reads the real shank by"
        f" {-low.straight_mean_pct.max():.1f} to {-low.straight_mean_pct.min():.1f} % (SD"
        f" {low.straight_sd_pct.min():.1f}-{low.straight_sd_pct.max():.1f} %) with the sensor"
        f" about {low.height_fit_m.mean():.2f} m from the ankle pivot,"
        f" and by {-mid.straight_mean_pct.max():.1f} to {-mid.straight_mean_pct.min():.1f} % with"
        f" it {mid.height_fit_m.min():.2f}-{mid.height_fit_m.max():.2f} m up (straight strides):"
        " the seed's 0.4-5.7 % (SD 1.3-2.7 %) is what a plain update gives low on the shank,"
        " near the ankle, not at mid-shank."
    )
    k = res["kinematics"]
    print(
        f"  - Why: in the detected stance the shank turns at {k.gyr_in_stance_deg_s.min():.0f}-"
        f"{k.gyr_in_stance_deg_s.max():.0f} deg/s, so the sensor moves at about |omega| r"
        f" ({k.speed_markers_m_s.min():.2f}-{k.speed_markers_m_s.max():.2f} m/s from the markers)"
        " while the plain update holds it still; the error grows with the sensor's height. The"
        f" pivot update on the same strides (omega x r in stance): {_span(piv.straight_mean_pct)} %."
    )
    if "verdict" in res:
        v = res["verdict"]
        vm = v[v["place"].str.startswith("mid")]
        vl = v[v["place"].str.startswith("low")]
        print(
            f"  - No plain-ZUPT setting of the search gives the seed's figures at mid-shank"
            f" ({int(vm.inside_seed_range.sum())} of {int(vm.settings.sum())}; the least"
            f" under-read there is {vm.least_under_read_pct.min():.1f} % on the worse side,"
            " a stance detector on the angular rate included); low on the shank"
            f" {int(vl.inside_seed_range.sum())} of {int(vl.settings.sum())} do."
        )
    k_mid = k[k["segment"].isin(mid.index)]
    k_low = k[k["segment"].isin(low.index)]
    print(
        "  - The plain update on the markers' own motion of the sensor point (exact"
        " kinematics, the same stance and stride points) under-reads more still:"
        f" {_span(k_low.zupt_on_truth_pct)} % low, {_span(k_mid.zupt_on_truth_pct)} % at"
        " mid-shank: the real sensor's own data lose less than the markers' motion says"
        " (left unexplained here; the same integration given the markers' stance velocity"
        f" instead of zero returns the reference: {_span(k.zupt_markers_velocity_pct)} %)."
        " The seed's reference (the sensor"
        " point between the IMU's own stride points) gives the same errors as the ankle's:"
        f" {_span(k_low.imu_vs_sensor_point_pct)} % low,"
        f" {_span(k_mid.imu_vs_sensor_point_pct)} % mid."
    )
    rate = res["rate256"].merge(
        main[["segment", "reading", "straight_mean_pct"]], on=["segment", "reading"]
    )
    rate_shift = float(np.max(np.abs(rate["mean_pct"] - rate["straight_mean_pct"])))
    least = (
        float(res["verdict"].query("place.str.startswith('mid')").least_under_read_pct.min())
        if "verdict" in res
        else np.nan
    )
    d3 = main[main["reading"] == "as written, 3D"].set_index("segment")
    three_d = float(np.max(np.abs(d3.straight_mean_pct - seed.straight_mean_pct)))
    dft = main[main["reading"] == "--defaults seed"]
    need = (
        100.0
        / (
            100.0
            + pd.concat(
                [mid.straight_mean_pct, dft[dft["segment"].isin(mid.index)].straight_mean_pct]
            )
        )
        - 1.0
    )
    print(
        "  - So the seed's figures come from its algorithm as written only if its plates sat"
        f" low on the shank ({low.height_markers_m.min():.2f}-{low.height_fit_m.max():.2f} m"
        " above the ankle, as the LowLeg sensors); with the bracelet at mid-shank"
        f" ({mid.height_fit_m.min():.2f}-{mid.height_fit_m.max():.2f} m) it must have corrected"
        f" the length by {need.min():+.0%} to {need.max():+.0%} (a scale, or a stance velocity"
        " such as omega x r)."
        + (
            " Of the plain-ZUPT settings that measure the straight strides (threshold, stance"
            " filter, rate gate, AHRS, filter edges, stride points) none comes within"
            f" {least:.0f} % of the reference there."
            if "verdict" in res
            else " (The settings search runs without --no-search.)"
        )
        + f" The seed's 256 Hz changes the error by {rate_shift:.1f} points at most, its 3D"
        f" length by {three_d:.1f}."
    )


def _span(x: pd.Series) -> str:
    return f"{x.min():+.1f} to {x.max():+.1f}"


if __name__ == "__main__":
    sys.exit(main())
