"""The seed's jerkage claim: initial contacts from jerkage peaks against raw-acceleration peaks.

Simulates the ``paper`` preset's two wearers (healthy; stroke survivor, paretic right)
under four conditions (hard and soft floor, light and heavy heel strike: heel-contact
speed x0.5 and x1.5). It detects initial contacts with the runtime's one detector on
each feature, with the same fixed parameters everywhere, and scores them against the
true contacts (a match within 100 ms, see ``pipeline.agreement.jerkage_claim``):
precision, recall, F1 and the timing error.

    python experiments/jerkage_claim.py [--seed 0] [--trials 2] [--mount shank|foot] [--csv FILE]
"""

from __future__ import annotations

import argparse
import sys

import pandas as pd


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=2, help="walks per wearer and condition")
    ap.add_argument("--mount", choices=["shank", "foot"], default="shank")
    ap.add_argument(
        "--tolerance",
        type=float,
        default=0.1,
        metavar="S",
        help="a detection within this of a true contact matches it (default 0.1 s)",
    )
    ap.add_argument("--csv", help="also write the table here")
    args = ap.parse_args(argv)

    from pipeline.agreement.jerkage_claim import claim_summary, claim_table

    table = claim_table(
        seed=args.seed, n_trials=args.trials, mount=args.mount, tolerance_s=args.tolerance
    )
    cols = [
        "floor",
        "heel_strike",
        "leg",
        "feature",
        "n_true",
        "tp",
        "fp",
        "fn",
        "precision",
        "recall",
        "f1",
        "timing_mean_ms",
        "timing_sd_ms",
    ]
    with pd.option_context("display.width", 160, "display.max_rows", 200):
        print(
            f"Initial contacts against the simulator's truth ({args.mount}, seed {args.seed},"
            f" {args.trials} walks per wearer and condition, match within"
            f" {1000 * args.tolerance:.0f} ms); detection parameters fixed\n"
        )
        print(table[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        print("\nPooled over every condition and leg (f1_min/f1_max: the spread across them):\n")
        print(claim_summary(table).to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if args.csv:
        from pipeline._atomic import atomic_path

        with atomic_path(args.csv) as tmp:
            table.to_csv(tmp, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
