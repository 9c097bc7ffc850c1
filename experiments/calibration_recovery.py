"""Recovery of known device errors by calibration (issue 6, "How good").

Simulates a `paper`-preset pair (known effective rates and scale errors), fits on the
first half of each subject's trials and tests on the other half:

- mocap objective: fitted effective rates against the truth; agreement of the test
  trials with mocap before and after, per side and group;
- equal-endpoint objective (left device anchored): the left/right ratio of mean stride
  lengths on the test trials against the true ratio (from the simulator's truth).

    python experiments/calibration_recovery.py [--mount shank|foot] [--seed S] [--trials N]

Over many seeds (issue 18's "20 simulated paper studies with seeds nobody used before"),
mocap objective only, one row per seed and leg group in ``--csv``::

    python experiments/calibration_recovery.py --seeds 101-120 [--jobs 2] [--csv FILE]

Per seed: whether a calibration comes out (the fit converges and ``gaitcal calibrate``'s
own held-out check on the fitting trials passes), each fitted rate against the truth, and
on the test trials (never fitted) the mean and SD of eps (IMU - mocap, % of the mocap
stride) per side and group, before, and after for the calibrations that come out; then
the issue's goals over all seeds (every fit writes, rates within 0.05 % of the truth,
held-out |mean| <= 0.5 % and SD <= 1.0 %).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _one_seed(job) -> list[dict]:
    """The mocap fit of one seed (see the module docstring): rows per side and group."""
    seed, mount, n_trials, zupt = job
    from calib._jax import enable_x64

    enable_x64()
    from calib.calibrate import CalibrationSpec, calibrate, to_calibration
    from calib.calibrate.holdout import holdout_check
    from pipeline.agreement import evaluate_study
    from pipeline.errors import FitError
    from pipeline.mounts import MountSettings
    from pipeline.sim import simulate_study
    from pipeline.types import Study

    t0 = time.perf_counter()
    sim = simulate_study("paper", seed=seed, mount=mount, n_trials=n_trials)
    names = sorted({t.trial for t in sim.study.trials})
    fit_names, test_names = names[: len(names) // 2], names[len(names) // 2 :]
    fit = Study(tuple(t for t in sim.study.trials if t.trial in fit_names))
    test = Study(tuple(t for t in sim.study.trials if t.trial in test_names))
    base = MountSettings(zupt=zupt)  # the mount's defaults, as gaitcal calibrate
    before = evaluate_study(test, base=base).agreement
    row0 = {
        "seed": seed,
        "status": "ok",
        "rate_err_pct_max": np.nan,
        "held": "",
        "holdout": "",
        "holdout_reason": "",
    }
    try:
        cal = calibrate(fit, CalibrationSpec({"mocap": 1.0}, base=base))
    except FitError as exc:
        row0["status"] = f"no calibration: {exc}"
        after = None
    else:
        errs = [
            abs(cal.result.values[i] / sim.truth.devices[p.owner].fs_effective_hz - 1) * 100
            for i, p in enumerate(cal.params)
            if p.kind == "fs" and cal.result.determined(i)[0] is not None
        ]
        row0["rate_err_pct_max"] = max(errs) if errs else np.nan
        row0["held"] = " ".join(p.name for p in cal.result.problem.params if not p.free)
        # what gaitcal calibrate would do with it: its held-out check on the fitting trials
        check = holdout_check(fit, cal)
        row0["holdout"] = check.status
        row0["holdout_reason"] = check.reason
        if check.status == "failed":
            row0["status"] = "refused by the held-out check"
        after = evaluate_study(test, calibration=to_calibration(cal, {}), base=base).agreement
    rows = []
    for _, b in before.iterrows():
        row = dict(row0, side=b["side"], group=b["group"], n_before=int(b["n"]))
        row["mean_pct_before"], row["sd_pct_before"] = b["eps_mean_pct"], b["eps_sd_pct"]
        if after is not None:
            a = after[(after["side"] == b["side"]) & (after["group"] == b["group"])]
            if len(a):
                row["n_after"] = int(a["n"].iloc[0])
                row["mean_pct_after"] = float(a["eps_mean_pct"].iloc[0])
                row["sd_pct_after"] = float(a["eps_sd_pct"].iloc[0])
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def _many_seeds(args, zupt: str) -> None:
    import concurrent.futures as cf

    import pandas as pd

    lo, _, hi = args.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    jobs = [(s, args.mount, args.trials, zupt) for s in seeds]
    t0 = time.perf_counter()
    rows = []
    ctx = __import__("multiprocessing").get_context("spawn")
    with cf.ProcessPoolExecutor(args.jobs, mp_context=ctx) as pool:
        for seed_rows in pool.map(_one_seed, jobs):
            r = seed_rows[0]
            print(
                f"seed {r['seed']}: {r['status']} (held-out check: {r['holdout'] or '-'});"
                f" rate error {r['rate_err_pct_max']:.3f} %;"
                f" held: {r['held'] or 'none'} ({r['wall_s']:.0f} s)",
                flush=True,
            )
            rows += seed_rows
            if args.csv:  # as it goes: a long run leaves what it finished
                pd.DataFrame(rows).to_csv(args.csv, index=False)
    df = pd.DataFrame(rows)
    groups = df[df["group"] != "all"]
    ok = df.groupby("seed")["status"].first() == "ok"
    print(
        f"\n{args.mount} mount, zupt {zupt}, {len(seeds)} seeds, fit on the first half of the "
        f"trials, judged on the rest ({time.perf_counter() - t0:.0f} s)"
    )
    print(
        f"fits that wrote a calibration: {int(ok.sum())} of {len(seeds)} (the rest: "
        + "; ".join(
            f"{st} x{n}"
            for st, n in df.groupby("seed")["status"].first()[~ok].str[:60].value_counts().items()
        )
        + ")"
    )
    rate = df.groupby("seed")["rate_err_pct_max"].first()
    print(
        f"largest rate error against the truth: {np.nanmax(rate):.3f} % "
        f"({int((rate <= 0.05).sum())} of {int(rate.notna().sum())} seeds within 0.05 %)"
    )
    written = groups[groups["status"] == "ok"]
    for when, g in (("before", groups), ("after", written)):
        m, sd = g[f"mean_pct_{when}"], g[f"sd_pct_{when}"]
        print(
            f"test trials, per side and group, {when} ({g['seed'].nunique()} seeds): |mean| median {np.nanmedian(m.abs()):.2f} %,"
            f" largest {np.nanmax(m.abs()):.2f} % ({int((m.abs() <= 0.5).sum())} of "
            f"{int(m.notna().sum())} within 0.5 %); SD median {np.nanmedian(sd):.2f} %, largest"
            f" {np.nanmax(sd):.2f} % ({int((sd <= 1.0).sum())} of {int(sd.notna().sum())} within"
            " 1.0 %)"
        )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mount", choices=["shank", "foot"], default="shank")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", help="a range of seeds, e.g. 101-120: the mocap fit of each")
    ap.add_argument("--jobs", type=int, default=1, help="processes for --seeds")
    ap.add_argument("--csv", help="with --seeds: the rows, one per seed, side and group")
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument(
        "--zupt",
        choices=["plain", "pivot"],
        default=None,
        help="default: pivot for shank, plain for foot",
    )
    args = ap.parse_args(argv)
    from pipeline.mounts import mount_params

    zupt = args.zupt or mount_params(args.mount).zupt
    if args.seeds:
        _many_seeds(args, zupt)
        return

    from calib.calibrate import CalibrationSpec, calibrate, to_calibration
    from calib.report import print_fit
    from pipeline.agreement import evaluate_study
    from pipeline.params import LegParams
    from pipeline.sim import simulate_study
    from pipeline.types import Study

    t0 = time.perf_counter()
    sim = simulate_study("paper", seed=args.seed, mount=args.mount, n_trials=args.trials)
    study = sim.study
    names = sorted({t.trial for t in study.trials})
    fit_names, test_names = names[: len(names) // 2], names[len(names) // 2 :]
    fit = Study(tuple(t for t in study.trials if t.trial in fit_names))
    test = Study(tuple(t for t in study.trials if t.trial in test_names))
    base = LegParams(zupt=zupt)
    print(
        f"paper preset, seed {args.seed}, {args.mount} mount, zupt {zupt}; fit on "
        f"{fit_names}, test on {test_names}"
    )

    def show(ev, title):
        a = ev.agreement[
            ["side", "group", "n", "eps_mean_mm", "eps_mean_pct", "eps_sd_mm", "eps_sd_pct"]
        ]
        print(title)
        print(a.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
        return a

    show(evaluate_study(test, base=base), "\ntest trials, uncalibrated:")

    cal = calibrate(fit, CalibrationSpec({"mocap": 1.0}, base=base))
    print("\nmocap calibration:")
    print_fit(cal)
    print("\neffective rate, fitted against the truth:")
    for i, p in enumerate(cal.params):
        if p.kind == "fs":
            true = sim.truth.devices[p.owner].fs_effective_hz
            v = cal.result.values[i]
            print(
                f"  {p.owner}: fitted {v:.4f} Hz, true {true:.4f} Hz, "
                f"error {(v / true - 1) * 100:+.4f} %"
            )
    calibration = to_calibration(cal, {"trials": fit_names})
    after = show(
        evaluate_study(test, calibration=calibration), "\ntest trials after the mocap calibration:"
    )
    worst_mean = np.nanmax(np.abs(after["eps_mean_pct"]))
    worst_sd = np.nanmax(after["eps_sd_pct"])
    print(
        f"largest |mean error| {worst_mean:.2f} % (goal <= 0.5 %), largest SD "
        f"{worst_sd:.2f} % (goal <= 1.0 %)"
    )

    cal_e = calibrate(fit, CalibrationSpec({"endpoint": 1.0}, base=base))
    print("\nequal-endpoint calibration:")
    print_fit(cal_e)
    calibration_e = to_calibration(cal_e, {"trials": fit_names})
    ev = evaluate_study(test, calibration=calibration_e)
    s = ev.strides
    s = s[s["stride_flags"].fillna("") == ""]
    ratio = (
        s[s.side == "left"].length_horizontal_m.mean()
        / s[s.side == "right"].length_horizontal_m.mean()
    )
    true_l, true_r = [], []
    for tt in sim.truth.trials:
        if tt.trial in test_names:
            true_l += list(tt.legs["left"].stride_length_horizontal_m)
            true_r += list(tt.legs["right"].stride_length_horizontal_m)
    true_ratio = np.mean(true_l) / np.mean(true_r)
    print(
        f"left/right ratio of mean stride length on the test trials: {ratio:.4f} after the "
        f"endpoint calibration, true {true_ratio:.4f}: {(ratio / true_ratio - 1) * 100:+.2f} % "
        "(goal within 0.5 %)"
    )
    print(f"\ndone in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
