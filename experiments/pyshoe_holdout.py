"""Calibrate on one half of the pyshoe-vicon walks, test on the other (issue 18).

The ten foot walks of ``../shared/data/pyshoe-vicon`` (one shoe sensor, Vicon ``FOOT``)
are split in two halves in the manifest's order (walks 1-5 and 6-10). For each half,
``gaitcal calibrate --objective mocap`` is run on it (the foot mount's settings; the time
stamps' prior is added by default), and the file is applied with ``gaitcal evaluate`` to
the *other* half; ``gaitcal evaluate`` without a calibration gives the defaults on the same
walks. Both evaluations are compared on the same strides: the included strides of the two
``strides.csv`` whose start and end rows agree within ``--match-rows`` rows. Prints, per
held-out half, the mean and SD of eps (IMU minus Vicon, % of the Vicon stride) with the
defaults and with the calibration, and whether the issue's goal is met (held-out |mean|
<= 0.5 %, SD <= 2.5 %, better than the defaults)::

    python experiments/pyshoe_holdout.py [--data ../shared/data] [--out pyshoe-holdout/]
        [--holdout] [--walks K] [--exclude-turns]

The room is small: most strides turn by more than 30 degrees and are flagged ``turn``
(two to seven of a half's strides are not). The Vicon reads a turning stride's length
between its two footprints as any other, so by default both the fit and the evaluations
count them (``calibrate --include-turns``, ``evaluate --include-turns``);
``--exclude-turns`` leaves them out of both, as the commands' defaults do. ``--walks K``
takes the first ``K`` walks of each half only (a quick run).

Each calibration runs with ``--no-holdout`` (this script is the held-out check; ``--holdout``
runs the built-in one as well). A fit that fails prints the command's own message.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]

#: Issue 18's goal on a held-out half: |mean eps| and SD of eps, % of the Vicon stride.
GOAL_MEAN_PCT = 0.5
GOAL_SD_PCT = 2.5


def _gaitcal(args: list[str]) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("gaitcal")
    cmd = [str(exe) if exe.exists() else "gaitcal", *args]
    print("$ gaitcal " + " ".join(args), flush=True)
    return subprocess.run(cmd, capture_output=True, text=True)


def _half_manifest(rows: pd.DataFrame, folder: Path, path: Path) -> Path:
    """A manifest of ``rows`` with absolute paths and ``mount`` foot."""
    out = rows.copy()
    for col in ("imu_path", "mocap_path"):
        out[col] = [str((folder / p).resolve()) for p in out[col]]
    out["mount"] = "foot"
    out.to_csv(path, index=False)
    return path


def _same_strides(before: pd.DataFrame, after: pd.DataFrame, rows: int) -> pd.DataFrame:
    """Included strides of both tables whose start and end rows agree within ``rows``."""
    b = before[before["included"].astype(bool)]
    a = after[after["included"].astype(bool)]
    out = []
    for (trial, side), gb in b.groupby(["trial", "side"]):
        ga = a[(a["trial"] == trial) & (a["side"] == side)]
        for _, rb in gb.iterrows():
            d = (ga["i_start"] - rb["i_start"]).abs() + (ga["i_end"] - rb["i_end"]).abs()
            if len(d) and d.min() <= 2 * rows:
                ra = ga.loc[d.idxmin()]
                out.append(
                    {
                        "trial": trial,
                        "ref_m": rb["ref_length_m"],
                        "eps_pct_defaults": 100 * rb["eps_mm"] / 1e3 / rb["ref_length_m"],
                        "eps_pct_calibrated": 100 * ra["eps_mm"] / 1e3 / ra["ref_length_m"],
                    }
                )
    return pd.DataFrame(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--out", type=Path, default=Path("pyshoe-holdout"))
    ap.add_argument("--match-rows", type=int, default=5)
    ap.add_argument("--holdout", action="store_true", help="run calibrate's own check too")
    ap.add_argument("--walks", type=int, help="the first K walks of each half only")
    ap.add_argument(
        "--fit-on",
        choices=["A", "B", "both"],
        default="both",
        help="the half (or halves) to calibrate on; each is tested on the other",
    )
    ap.add_argument(
        "--exclude-turns",
        action="store_true",
        help="leave strides flagged turn out of the fit and the evaluations",
    )
    args = ap.parse_args(argv)
    folder = args.data / "pyshoe-vicon"
    if not (folder / "manifest.csv").is_file():
        print(f"{folder}/manifest.csv not found: give --data", file=sys.stderr)
        return 2
    manifest = pd.read_csv(folder / "manifest.csv")
    args.out.mkdir(parents=True, exist_ok=True)
    n = len(manifest)
    halves = {"A": manifest.iloc[: n // 2], "B": manifest.iloc[n // 2 :]}
    if args.walks is not None:
        if args.walks < 1:
            print(f"--walks {args.walks}: give 1 or more", file=sys.stderr)
            return 2
        halves = {h: r.iloc[: args.walks] for h, r in halves.items()}
    turns = [] if args.exclude_turns else ["--include-turns"]
    paths = {h: _half_manifest(r, folder, args.out / f"half_{h}.csv") for h, r in halves.items()}
    results = []
    defaults: dict[str, tuple[pd.DataFrame, str]] = {}  # per tested half: strides, stderr
    for fit, test in (("A", "B"), ("B", "A")):
        if args.fit_on not in (fit, "both"):
            continue
        cal = args.out / f"cal_{fit}.json"
        t0 = time.perf_counter()
        argv_cal = ["calibrate", str(paths[fit]), "--objective", "mocap", "--out", str(cal), *turns]
        res = _gaitcal([*argv_cal, "--force"] + ([] if args.holdout else ["--no-holdout"]))
        wall = time.perf_counter() - t0
        (args.out / f"calibrate_{fit}.log").write_text(res.stdout + res.stderr)
        print(res.stdout[-4000:])
        if res.returncode != 0:
            print(f"calibration on half {fit} failed (exit {res.returncode}, {wall:.0f} s):")
            print("  " + res.stderr.strip().splitlines()[-1])
            results.append(
                {"fit": fit, "test": test, "status": res.stderr.strip().splitlines()[-1]}
            )
            continue
        print(f"calibration on half {fit}: {wall:.0f} s")
        evs = {}
        for name, extra in (("defaults", []), ("calibrated", ["--calibration", str(cal)])):
            d = args.out / f"eval_{test}_{name}_{fit}"
            r = _gaitcal(["evaluate", str(paths[test]), "--out", str(d), "--force", *turns, *extra])
            if r.returncode != 0:
                print(r.stderr[-2000:])
                return 1
            evs[name] = pd.read_csv(d / "strides.csv")
            if name == "defaults":
                defaults[test] = (evs[name], r.stderr)
        same = _same_strides(evs["defaults"], evs["calibrated"], args.match_rows)
        row = {"fit": fit, "test": test, "status": "ok", "n_strides": len(same)}
        for name in ("defaults", "calibrated"):
            e = same[f"eps_pct_{name}"].to_numpy(float)
            row[f"mean_pct_{name}"] = float(np.mean(e))
            row[f"sd_pct_{name}"] = float(np.std(e, ddof=1))
            row[f"rms_pct_{name}"] = float(np.sqrt(np.mean(e**2)))
        results.append(row)
    for h, (st, err) in defaults.items():  # what the defaults leave to compare with
        no_events = len(
            {
                line.split()[1]
                for line in err.splitlines()
                if "no gait events" in line and line.startswith("note:")
            }
        )
        print(
            f"half {h}, defaults: {int(st['included'].sum())} of {len(st)} strides included"
            f" in the agreement; {no_events} of {len(halves[h])} walks without mocap gait"
            " events (durations: the rate rests on the time stamps)"
        )
        inc = st[st["included"].astype(bool)]
        walks = inc.groupby("trial", sort=False).agg(
            n=("eps_pct", "size"), mean=("eps_pct", "mean"), speed=("speed_m_s", "median")
        )
        for trial, w in walks.iterrows():
            print(
                f"  {trial}: {int(w['n'])} strides, defaults mean {w['mean']:+.2f} %,"
                f" median speed {w['speed']:.2f} m/s"
            )
        if len(walks) > 1:
            print(
                f"  walk means of half {h}: SD {walks['mean'].std(ddof=1):.2f} %, standard error"
                f" of their mean {walks['mean'].std(ddof=1) / np.sqrt(len(walks)):.2f} %"
            )
    for r in results:
        if r["status"] == "ok":
            r["goal_met"] = goal_met(r)
    table = pd.DataFrame(results)
    table.to_csv(args.out / "pyshoe_holdout.csv", index=False)
    what = "counting strides flagged turn" if turns else "strides flagged turn left out"
    print(
        f"\nheld-out half: eps = IMU - Vicon, % of the Vicon stride, on the same strides ({what})"
    )
    for r in results:
        if r["status"] != "ok":
            print(f"  fit {r['fit']} -> test {r['test']}: no calibration: {r['status']}")
            continue
        print(
            f"  fit {r['fit']} -> test {r['test']} ({r['n_strides']} strides): defaults "
            f"{r['mean_pct_defaults']:+.2f} +- {r['sd_pct_defaults']:.2f} %, calibrated "
            f"{r['mean_pct_calibrated']:+.2f} +- {r['sd_pct_calibrated']:.2f} % (RMS "
            f"{r['rms_pct_defaults']:.2f} -> {r['rms_pct_calibrated']:.2f} %); goal "
            f"{'met' if r['goal_met'] else 'not met'}"
        )
    met = all(r["status"] == "ok" and r["goal_met"] for r in results)
    print(
        f"goal (held-out |mean| <= {GOAL_MEAN_PCT:g} %, SD <= {GOAL_SD_PCT:g} %, |mean| and RMS"
        f" below the defaults', on every held-out half): {'met' if met else 'NOT met'}"
    )
    return 0


def goal_met(row: dict) -> bool:
    """Issue 18's goal on one held-out half (a row of ``pyshoe_holdout.csv``): |mean| <=
    :data:`GOAL_MEAN_PCT`, SD <= :data:`GOAL_SD_PCT`, and better than the defaults on the
    same strides: |mean| and RMS both lower (the held-out check's two measures; a scale
    ``k`` multiplies the SD of eps in % by ``k``, so a scale above 1 cannot lower it)."""
    return bool(
        abs(row["mean_pct_calibrated"]) <= GOAL_MEAN_PCT
        and row["sd_pct_calibrated"] <= GOAL_SD_PCT
        and abs(row["mean_pct_calibrated"]) < abs(row["mean_pct_defaults"])
        and row["rms_pct_calibrated"] < row["rms_pct_defaults"]
    )


if __name__ == "__main__":
    raise SystemExit(main())
