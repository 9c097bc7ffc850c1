"""Reproduce the seed's Table 1 on the simulator's ``paper`` preset.

Simulates the seed's study (a healthy subject and a stroke survivor, paretic side right,
one bracelet pair, six 8 m walks each, 100 Hz mocap over the middle 5 m) into a
temporary folder. It then runs ``gaitcal evaluate`` on it WITHOUT a calibration (the
seed's situation: nominal 256 Hz, its stance threshold), prints the table beside the
seed's own numbers, and, from the simulator's truth file, what the devices got wrong
(effective rate, accelerometer scale). The errors in the table should come from
those device parameters and from the runtime, not from a tuning to the seed's numbers.

    python experiments/reproduce_table1.py [--seed 0] [--trials 6] [--out DIR] [--figures]

With ``--out`` the simulated study and the evaluation are kept there.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

#: The seed's Table 1 (Visi et al. 2017, MOCO '17), quoted from the paper: side, group,
#: N of strides, R, eps mean (mm), eps mean (%), eps std (mm), eps std (%).
SEED_TABLE1 = [
    ("left", "healthy", 18, 0.946, 6.6, 0.4, 21.0, 1.3),
    ("left", "hemiparetic", 25, 0.979, 20.6, 2.3, 14.8, 1.7),
    ("left", "all", 43, 0.999, 14.8, 1.2, 18.8, 1.6),
    ("right", "healthy", 24, 0.997, 12.4, 0.9, 30.0, 2.2),
    ("right", "hemiparetic", 24, 0.970, 50.5, 5.7, 17.6, 2.0),
    ("right", "all", 48, 0.997, 31.5, 2.8, 31.0, 2.7),
    ("both", "healthy", 42, 0.996, 9.9, 0.7, 26.4, 1.8),
    ("both", "hemiparetic", 49, 0.942, 35.3, 4.0, 22.0, 2.5),
    ("both", "all", 91, 0.998, 23.6, 2.0, 27.2, 2.3),
]
SEED_COLUMNS = ["side", "group", "n", "r", "eps_mean_mm", "eps_mean_pct", "eps_sd_mm", "eps_sd_pct"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=6, help="walks per subject (the seed: 6)")
    ap.add_argument("--out", help="keep the simulated study and the evaluation here")
    ap.add_argument("--figures", action="store_true", help="write the figures too")
    ap.add_argument(
        "--zupt",
        choices=["pivot", "plain"],
        help="stance update: 'plain' is the seed's zero-velocity update, which "
        "under-reads the simulated shank by about 25 %% (it pivots in "
        "stance); 'pivot' is gaitcal's pivot-aware update (default: the shank's, "
        "pipeline.mounts)",
    )
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args(argv)

    from calib.cli import main as gaitcal
    from pipeline.mounts import mount_params
    from pipeline.sim import read_truth

    with tempfile.TemporaryDirectory(prefix="gaitcal-table1-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        study_dir, eval_dir = root / "study", root / "evaluation"
        force = ["--force"] if args.force else []
        rc = gaitcal(
            [
                "simulate",
                "--preset",
                "paper",
                "--seed",
                str(args.seed),
                "--trials",
                str(args.trials),
                "--out",
                str(study_dir),
                *force,
            ]
        )
        if rc:
            return rc
        rc = gaitcal(
            [
                "evaluate",
                str(study_dir / "manifest.csv"),
                "--out",
                str(eval_dir),
                "--figures",
                "first" if args.figures else "none",
                *(["--zupt", args.zupt] if args.zupt else []),
                *force,
            ]
        )
        if rc:
            return rc
        ours = pd.read_csv(eval_dir / "agreement.csv")
        truth = read_truth(study_dir / "truth.json")
        zupt = args.zupt or mount_params("shank").zupt
        print(f"\n(stance update: {zupt})")
        print_comparison(ours, truth)
    return 0


def print_comparison(ours: pd.DataFrame, truth) -> None:
    seed = pd.DataFrame(SEED_TABLE1, columns=SEED_COLUMNS)
    merged = seed.merge(
        ours[SEED_COLUMNS + ["mae_mm", "icc"]],
        on=["side", "group"],
        suffixes=("_seed", ""),
        how="left",
    )
    print(
        "\nTable 1 beside the seed's (eps = IMU - mocap, horizontal stride length; the seed's"
        " eps sign as printed)\n"
    )
    head = (
        f"{'side':6s} {'group':12s} | {'N':>4s} {'R':>6s} {'eps mm':>7s} {'eps %':>6s}"
        f" {'sd mm':>6s} {'sd %':>5s} | {'N':>4s} {'R':>6s} {'eps mm':>7s} {'eps %':>6s}"
        f" {'sd mm':>6s} {'sd %':>5s} {'MAE mm':>7s} {'ICC':>6s}"
    )
    print(f"{'':20s} | {'seed (Visi et al. 2017)':^37s} | {'gaitcal on the paper preset':^52s}")
    print(head)
    print("-" * len(head))
    for _, r in merged.iterrows():

        def f(v, w, nd):
            return f"{v:{w}.{nd}f}" if np.isfinite(v) else " " * (w - 1) + "-"

        print(
            f"{r.side:6s} {r.group:12s} | {int(r.n_seed):4d} {f(r.r_seed, 6, 3)}"
            f" {f(r.eps_mean_mm_seed, 7, 1)} {f(r.eps_mean_pct_seed, 6, 1)}"
            f" {f(r.eps_sd_mm_seed, 6, 1)} {f(r.eps_sd_pct_seed, 5, 1)} |"
            f" {int(r.n):4d} {f(r.r, 6, 3)} {f(r.eps_mean_mm, 7, 1)} {f(r.eps_mean_pct, 6, 1)}"
            f" {f(r.eps_sd_mm, 6, 1)} {f(r.eps_sd_pct, 5, 1)} {f(r.mae_mm, 7, 1)}"
            f" {f(r.icc, 6, 3)}"
        )
    print("\nWhat the simulated devices get wrong (truth.json):")
    for dev_id, d in truth.devices.items():
        side = "left" if dev_id.endswith("L") else "right" if dev_id.endswith("R") else "?"
        acc = ", ".join(f"{s:.3f}" for s in d.acc_scale)
        print(
            f"  {dev_id} ({side}): effective rate {d.fs_effective_hz:.3f} Hz"
            f" ({d.rate_error_ppm:+.0f} ppm; double integration at the nominal rate scales"
            f" lengths by {(d.fs_effective_hz / d.fs_nominal_hz) ** 2 - 1:+.2%}),"
            f" accelerometer scale ({acc})"
        )
    strides = truth.strides_in_capture()
    print(f"  strides inside the capture volume (truth): {strides}")


if __name__ == "__main__":
    sys.exit(main())
