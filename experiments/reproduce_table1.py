"""Reproduce the seed's Table 1 on the simulator's ``paper`` preset, beside the real shank.

Simulates the seed's study (a healthy subject and a stroke survivor, paretic side right,
one bracelet pair, six 8 m walks each, 100 Hz mocap over the middle 5 m) into a
temporary folder and evaluates it against the mocap WITHOUT a calibration, with the
seed's algorithm and settings (``--settings seed``, the default: plain zero-velocity
update, one 0.05 g threshold for both legs, Mahony AHRS, the acceleration alone for
stance, MATLAB's filter edges, lengths between the contacts; the nominal 256 Hz). The
errors come from the seed's named causes as the preset models them (the shared threshold,
the nominal rate against the right board's slow clock, the right IMU's under-reading
accelerometer: printed from the truth file) and from the algorithm, never from a tuning
to the seed's numbers. It prints:

1. the seed's Table 1 beside the simulated one, and per cell whether it is reproduced
   (mean error inside the seed's 0.4-5.7 %, SD inside 1.3-2.7 %), then the pattern (the
   right stroke leg worst, the right IMU under-reading, the left one more accurate);
2. the real shank measurement (``experiments/seed_on_real_shank.py`` on
   ``../shared/data/neura-sparse-sample``, when present): the plain update's error on
   a real shank with the sensor low (about 0.10 m above the ankle pivot) and at
   mid-shank (0.27-0.30 m), where the preset puts its bracelets (0.31 m and 0.24 m,
   assumed: the seed does not say);
3. the simulator beside the real shank: the preset's healthy walker with ideal devices
   (the real sensors are calibrated Xsens) at the real sensors' two heights, the same
   algorithm;
4. Table 1 again with the bracelets at the low height (the placement the seed must then
   have had), the preset's devices otherwise.

::

    python experiments/reproduce_table1.py [--seed 0] [--trials 6] [--out DIR] [--figures]
        [--settings seed|defaults-seed|mount] [--zupt plain|pivot] [--data ../shared/data]
        [--no-real]

With ``--out`` the simulated studies and the evaluations are kept there.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from experiments._sibling import sibling  # noqa: E402

DEFAULT_DATA = Path(os.environ.get("GAITCAL_SHARED_DATA", ROOT.parent / "shared" / "data"))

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

#: The seed's ranges over its cells (%): mean error (absolute; the paper prints the
#: magnitudes and says the right IMU under-estimates) and SD.
SEED_MEAN_RANGE_PCT = (0.4, 5.7)
SEED_SD_RANGE_PCT = (1.3, 2.7)

#: The real shank sensors' heights above the ankle pivot (m), rounded from
#: ``seed_on_real_shank`` (fitted to their own stance data: 0.100 and 0.101 for the
#: LowLeg sensors, 0.265 and 0.298 for LowLeg2), used when the data are absent.
REAL_HEIGHTS_M = {"low (LowLeg)": 0.10, "mid (LowLeg2)": 0.28}


def settings(name: str, zupt: str | None = None):
    """The runtime settings by name: ``seed`` (the seed's algorithm as written,
    :data:`seed_on_real_shank.SEED_AS_WRITTEN`), ``defaults-seed`` (gaitcal's
    ``--defaults seed``) or ``mount`` (gaitcal's shank defaults, the pivot update);
    ``zupt`` overrides the stance update."""
    from pipeline.mounts import mount_params

    seed = sibling("seed_on_real_shank")
    p = {
        "seed": seed.SEED_AS_WRITTEN,
        "defaults-seed": seed.SEED_GAITCAL,
        "mount": mount_params("shank"),
    }[name]
    return p.replace(zupt=zupt) if zupt else p


def simulate_and_evaluate(
    out: Path, params, *, seed: int, trials: int, extra: list[str] = (), figures: str = "none"
):
    """``gaitcal simulate --preset paper`` into ``out/study`` and the evaluation with
    ``params`` (every leg); returns ``(agreement, truth, notes)``. With ``figures`` other
    than ``"none"`` the evaluation is written to ``out/evaluation`` too."""
    from calib.cli import main as gaitcal
    from pipeline.agreement import evaluate_study, write_evaluation
    from pipeline.io import read_study
    from pipeline.sim import read_truth

    study_dir = out / "study"
    args = ["simulate", "--preset", "paper", "--seed", str(seed), "--trials", str(trials)]
    with contextlib.redirect_stdout(io.StringIO()):  # the simulator's own summary
        rc = gaitcal([*args, *extra, "--out", str(study_dir), "--force"])
    if rc:
        raise SystemExit(rc)
    ev = evaluate_study(read_study(study_dir / "manifest.csv"), base=params)
    if figures != "none":
        write_evaluation(ev, out / "evaluation", force=True, figures=figures)
    return ev.agreement, read_truth(study_dir / "truth.json"), ev.notes


def cell_verdicts(ours: pd.DataFrame) -> pd.DataFrame:
    """The seed's table beside ``ours`` with, per cell, whether the mean error is inside
    the seed's range (:data:`SEED_MEAN_RANGE_PCT`, absolute) and the SD inside
    :data:`SEED_SD_RANGE_PCT`."""
    seed = pd.DataFrame(SEED_TABLE1, columns=SEED_COLUMNS)
    m = seed.merge(
        ours[SEED_COLUMNS + ["mae_mm", "icc"]], on=["side", "group"], suffixes=("_seed", "")
    )
    lo, hi = SEED_MEAN_RANGE_PCT
    m["mean_ok"] = m["eps_mean_pct"].abs().between(lo, hi)
    m["sd_ok"] = m["eps_sd_pct"].between(*SEED_SD_RANGE_PCT)
    return m


def pattern_verdicts(ours: pd.DataFrame) -> list[tuple[str, bool, str]]:
    """The seed's pattern: ``(claim, holds, the figures)``."""
    t = ours.set_index(["side", "group"])["eps_mean_pct"]
    cells = {k: t[k] for k in t.index if k[0] != "both" and k[1] != "all"}
    worst = max(cells, key=lambda k: abs(cells[k]))
    return [
        (
            "the right stroke leg is worst",
            worst == ("right", "hemiparetic"),
            f"worst |mean|: {worst[0]} {worst[1]} {cells[worst]:+.1f} %",
        ),
        (
            "the right IMU under-reads",
            bool(t["right", "all"] < 0),
            f"right, all: {t['right', 'all']:+.1f} %",
        ),
        (
            "the left IMU is more accurate in both groups",
            bool(
                abs(t["left", "healthy"]) < abs(t["right", "healthy"])
                and abs(t["left", "hemiparetic"]) < abs(t["right", "hemiparetic"])
            ),
            f"|mean| left/right: healthy {abs(t['left', 'healthy']):.1f}/"
            f"{abs(t['right', 'healthy']):.1f} %, hemiparetic {abs(t['left', 'hemiparetic']):.1f}/"
            f"{abs(t['right', 'hemiparetic']):.1f} %",
        ),
    ]


def _f(v, w, nd):
    return f"{v:{w}.{nd}f}" if np.isfinite(v) else " " * (w - 1) + "-"


def print_table1(ours: pd.DataFrame, title: str) -> int:
    """Print the seed's Table 1 beside ``ours`` with the verdicts; returns the number of
    the simulated cells reproduced (mean and SD)."""
    m = cell_verdicts(ours)
    print(f"\n{title}\n")
    head = (
        f"{'side':6s} {'group':12s} | {'N':>4s} {'R':>6s} {'eps mm':>7s} {'eps %':>6s}"
        f" {'sd mm':>6s} {'sd %':>5s} | {'N':>4s} {'R':>6s} {'eps mm':>7s} {'eps %':>6s}"
        f" {'sd mm':>6s} {'sd %':>5s} {'ICC':>6s} | {'mean':>4s} {'SD':>4s}"
    )
    print(f"{'':20s} | {'seed (Visi et al. 2017)':^37s} | {'simulated':^45s} | reproduced")
    print(head)
    print("-" * len(head))
    for _, r in m.iterrows():
        print(
            f"{r.side:6s} {r.group:12s} | {int(r.n_seed):4d} {_f(r.r_seed, 6, 3)}"
            f" {_f(r.eps_mean_mm_seed, 7, 1)} {_f(r.eps_mean_pct_seed, 6, 1)}"
            f" {_f(r.eps_sd_mm_seed, 6, 1)} {_f(r.eps_sd_pct_seed, 5, 1)} |"
            f" {int(r.n):4d} {_f(r.r, 6, 3)} {_f(r.eps_mean_mm, 7, 1)} {_f(r.eps_mean_pct, 6, 1)}"
            f" {_f(r.eps_sd_mm, 6, 1)} {_f(r.eps_sd_pct, 5, 1)} {_f(r.icc, 6, 3)} |"
            f" {'yes' if r.mean_ok else 'no':>4s} {'yes' if r.sd_ok else 'no':>4s}"
        )
    n_ok = int((m["mean_ok"] & m["sd_ok"]).sum())
    print(
        f"(reproduced: |mean| inside the seed's {SEED_MEAN_RANGE_PCT[0]}-{SEED_MEAN_RANGE_PCT[1]} %,"
        f" SD inside {SEED_SD_RANGE_PCT[0]}-{SEED_SD_RANGE_PCT[1]} %; the seed prints the"
        f" magnitudes. Cells with both: {n_ok} of {len(m)})"
    )
    for claim, holds, figures in pattern_verdicts(ours):
        print(f"  {claim}: {'yes' if holds else 'no'} ({figures})")
    return n_ok


def print_devices(truth) -> None:
    print("The seed's named causes as the preset models them (truth.json):")
    print("  one stance threshold for both legs (the settings above), the nominal 256 Hz, and:")
    for dev_id, d in truth.devices.items():
        side = "left" if dev_id.endswith("L") else "right" if dev_id.endswith("R") else "?"
        acc = ", ".join(f"{s:.3f}" for s in d.acc_scale)
        print(
            f"  {dev_id} ({side}): effective rate {d.fs_effective_hz:.3f} Hz"
            f" ({d.rate_error_ppm:+.0f} ppm; double integration at the nominal rate scales"
            f" lengths by {(d.fs_effective_hz / d.fs_nominal_hz) ** 2 - 1:+.2%}),"
            f" accelerometer scale ({acc})"
        )
    print(f"  strides inside the capture volume (truth): {truth.strides_in_capture()}")


def real_shank(data: Path, log=print) -> pd.DataFrame | None:
    """The real shank measurement (seed_on_real_shank's main table), or ``None``."""
    seed = sibling("seed_on_real_shank")
    if not (data / seed.NEURA / "rawimu" / "serials.csv").exists():
        log(f"(the real shank measurement needs {data / seed.NEURA}: not found)")
        return None
    return seed.measure(data, search=False, log=lambda *a: None)["main"]


def healthy_rows(ag: pd.DataFrame) -> dict[str, tuple[float, float, int]]:
    a = ag[ag["group"] == "healthy"].set_index("side")
    return {
        s: (a.loc[s, "eps_mean_pct"], a.loc[s, "eps_sd_pct"], int(a.loc[s, "n"])) for s in a.index
    }


def _pm(m, s, n=None) -> str:
    return f"{m:+.1f} +- {s:.1f}" + (f" (N={n})" if n is not None else "")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=6, help="walks per subject (the seed: 6)")
    ap.add_argument("--out", help="keep the simulated studies and the evaluations here")
    ap.add_argument("--figures", action="store_true", help="write the evaluation's figures too")
    ap.add_argument(
        "--settings",
        choices=["seed", "defaults-seed", "mount"],
        default="seed",
        help="seed (default): the seed's algorithm as written; defaults-seed: gaitcal's"
        " --defaults seed (with its rate gate, rest-level filter, lengths in stance);"
        " mount: gaitcal's shank defaults (pivot update)",
    )
    ap.add_argument("--zupt", choices=["pivot", "plain"], help="override the stance update")
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="the shared data folder")
    ap.add_argument(
        "--no-real", action="store_true", help="leave out the real shank and the comparisons"
    )
    args = ap.parse_args(argv)

    from pipeline.mounts import describe_params

    params = settings(args.settings, args.zupt)
    figures = "first" if args.figures else "none"
    with tempfile.TemporaryDirectory(prefix="gaitcal-table1-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        print(
            f"settings ({args.settings}): {describe_params(params)}, rate gate"
            f" {'none' if params.stationary_gyr_rad_s is None else 'on'}, filter edges"
            f" {params.filter_edge}, lengths at the {params.stride_point}"
        )
        ours, truth, notes = simulate_and_evaluate(
            root / "paper", params, seed=args.seed, trials=args.trials, figures=figures
        )
        print(
            f"({len(notes)} notes from the evaluation: strides outside the capture, gaps;"
            " gaitcal evaluate prints them)"
        )
        print_table1(
            ours,
            "1. Table 1 on the paper preset (bracelets 0.31 m and 0.24 m above the ankle;"
            " eps = IMU - mocap, horizontal stride length)",
        )
        print_devices(truth)
        if args.no_real:
            return 0
        real = real_shank(Path(args.data))
        if real is not None:
            print(
                "\n2. The real shank (neura-sparse-sample S02, one healthy walker, Xsens 100 Hz;"
                " straight strides; experiments/seed_on_real_shank.py for the whole measurement):"
            )
            for _, r in real.iterrows():
                print(
                    f"  {r.segment:10s} {r.place:14s} {r.height_fit_m:.3f} m  {r.reading:16s}"
                    f" {_pm(r.straight_mean_pct, r.straight_sd_pct, int(r.straight_n))}"
                )
            heights = {
                pl: round(float(g["height_fit_m"].mean()), 2)
                for pl, g in real.groupby("place", sort=False)
            }
        else:
            heights = dict(REAL_HEIGHTS_M)
        print(
            "\n3. The simulator beside the real shank: the paper preset's healthy walker, ideal"
            " devices, every bracelet at the real sensors' height, the same settings"
        )
        print(
            f"  {'place':14s} {'height m':>8s} | {'simulated left':>22s} {'right':>22s} | real (same settings)"
        )
        beside = []
        for pl, h in heights.items():
            ag, _, _ = simulate_and_evaluate(
                root / f"ideal-{h:.2f}",
                params,
                seed=args.seed,
                trials=args.trials,
                extra=["--sensor-height", f"{h}", "--no-device-errors"],
            )
            sim = healthy_rows(ag)
            beside.append((pl, h, sim))
            line = f"  {pl:14s} {h:8.2f} | {_pm(*sim['left']):>22s} {_pm(*sim['right']):>22s} |"
            if real is not None:
                rr = real[(real["place"] == pl) & (real["reading"] == _reading(args.settings))]
                line += " " + ", ".join(
                    f"{r.segment} {_pm(r.straight_mean_pct, r.straight_sd_pct)}"
                    for _, r in rr.iterrows()
                )
            print(line)
        low = min(heights.values())
        ours_low, _, _ = simulate_and_evaluate(
            root / f"paper-{low:.2f}",
            params,
            seed=args.seed,
            trials=args.trials,
            extra=["--sensor-height", f"{low}"],
        )
        print_table1(
            ours_low,
            f"4. Table 1 with the bracelets {low:.2f} m above the ankle (the low placement),"
            " the preset's devices and walkers otherwise",
        )
        print("\nVerdict:")
        for line in verdict_lines(ours, ours_low, beside, real, _reading(args.settings), truth):
            print("  - " + line)
    return 0


def verdict_lines(ours, ours_low, beside, real, reading: str, truth) -> list[str]:
    """The finding in words, from the figures printed above."""
    right = [d for k, d in truth.devices.items() if k.endswith("R")]
    causes = (
        (right[0].fs_effective_hz / right[0].fs_nominal_hz) ** 2 * np.mean(right[0].acc_scale) - 1.0
        if right
        else np.nan
    )

    def cells(ag):
        c = cell_verdicts(ag)
        return int((c["mean_ok"] & c["sd_ok"]).sum()), c

    n1, c1 = cells(ours)
    n4, c4 = cells(ours_low)
    side_cells = c1[(c1["side"] != "both") & (c1["group"] != "all")]
    side_low = c4[(c4["side"] != "both") & (c4["group"] != "all")]
    pat1 = all(h for _, h, _ in pattern_verdicts(ours))
    pat4 = all(h for _, h, _ in pattern_verdicts(ours_low))
    out = [
        f"At the preset's heights the seed's algorithm gives {n1} of 9 cells of Table 1: mean"
        f" errors {side_cells.eps_mean_pct.min():+.1f} to {side_cells.eps_mean_pct.max():+.1f} %"
        " per group and side against the seed's 0.4-5.7 %; the pattern (right stroke leg"
        f" worst, right IMU under-reading, left more accurate) {'holds' if pat1 else 'fails'},"
        " but the size of the error is the plain update's stance loss, not the modelled"
        " causes (the right board's slow clock and low accelerometer take about"
        f" {-causes:.1%} off the right leg's lengths).",
    ]
    if real is not None:
        r = real[real["reading"] == reading]
        low = r[r["place"].str.startswith("low")]
        mid = r[r["place"].str.startswith("mid")]
        out.append(
            f"The real shank with the same settings: {low.straight_mean_pct.min():+.1f} to"
            f" {low.straight_mean_pct.max():+.1f} % with the sensor about"
            f" {low.height_fit_m.mean():.2f} m above the ankle pivot,"
            f" {mid.straight_mean_pct.min():+.1f} to {mid.straight_mean_pct.max():+.1f} % at"
            f" {mid.height_fit_m.min():.2f}-{mid.height_fit_m.max():.2f} m: the seed's figures"
            " cannot come from its algorithm as written with the bracelets at mid-shank (where"
            " the preset has them); they can with the plates low on the shank, or with a"
            " length correction (seed_on_real_shank.py searches every plain-ZUPT setting the"
            " seed's text allows)."
        )
        for pl, h, sim in beside:
            rr = r[r["place"] == pl]
            sim_m = np.mean([sim[s][0] for s in ("left", "right")])
            sim_sd = max(sim[s][1] for s in ("left", "right"))
            out.append(
                f"Simulator beside the real shank at {h:.2f} m ({pl}): simulated {sim_m:+.1f} %"
                f" (SD <= {sim_sd:.1f} %), real {rr.straight_mean_pct.mean():+.1f} % (SD"
                f" {rr.straight_sd_pct.min():.1f}-{rr.straight_sd_pct.max():.1f} %): the mean"
                f" {'within' if abs(sim_m - rr.straight_mean_pct.mean()) <= 3.0 else 'more than'}"
                f" 3 points ({sim_m - rr.straight_mean_pct.mean():+.1f}), the simulated spread"
                f" {sim_sd / rr.straight_sd_pct.min():.1f}x to"
                f" {sim_sd / rr.straight_sd_pct.max():.1f}x the real one."
            )
    if real is not None and len(beside) == 2:
        (pl0, h0, s0), (pl1, h1, s1) = sorted(beside, key=lambda b: b[1])
        r = real[real["reading"] == reading]
        sim_slope = (np.mean([s1[x][0] for x in s1]) - np.mean([s0[x][0] for x in s0])) / (
            (h1 - h0) * 100.0
        )
        real_slope = (
            r[r["place"] == pl1].straight_mean_pct.mean()
            - r[r["place"] == pl0].straight_mean_pct.mean()
        ) / (
            (r[r["place"] == pl1].height_fit_m.mean() - r[r["place"] == pl0].height_fit_m.mean())
            * 100.0
        )
        out.append(
            f"The error against the sensor height: simulated {sim_slope:+.2f} points per cm,"
            f" real {real_slope:+.2f} points per cm (between the two heights)."
        )
    sd_ok = side_low.eps_sd_pct.between(*SEED_SD_RANGE_PCT).all()
    mean_ok = side_low.eps_mean_pct.abs().between(*SEED_MEAN_RANGE_PCT).all()
    why = [] if sd_ok else ["the simulated stride-to-stride spread is too small"]
    if not mean_ok:
        why.append("the simulated mean errors are too large")
    out.append(
        "With the bracelets low (the placement the seed must then have had):"
        f" {n4} of 9 cells; means {side_low.eps_mean_pct.min():+.1f} to"
        f" {side_low.eps_mean_pct.max():+.1f} %, SDs {side_low.eps_sd_pct.min():.1f}-"
        f"{side_low.eps_sd_pct.max():.1f} % against the seed's 1.3-2.7 %; the pattern"
        f" {'holds' if pat4 else 'fails'}."
        + (f" Not reproduced: {' and '.join(why)}." if why else " Reproduced.")
    )
    return out


def _reading(settings_name: str) -> str:
    """The real-shank table's reading for a ``--settings`` name."""
    return {"seed": "as written", "defaults-seed": "--defaults seed", "mount": "pivot (gaitcal)"}[
        settings_name
    ]


if __name__ == "__main__":
    sys.exit(main())
