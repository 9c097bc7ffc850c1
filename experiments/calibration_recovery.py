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

Over a cohort (issue 18's "50 cohort subjects"), each subject fitted on the first half of
its own trials (its own bracelet pair) and judged on the rest, the same rows per subject::

    python experiments/calibration_recovery.py --preset cohort --subjects 50 [--seed S]
        [--jobs 2] [--csv FILE]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _halves(study):
    """``(fit, test)``: the first half of the trial names and the rest."""
    from pipeline.types import Study

    names = sorted({t.trial for t in study.trials})
    fit_names, test_names = names[: len(names) // 2], names[len(names) // 2 :]
    fit = Study(tuple(t for t in study.trials if t.trial in fit_names))
    test = Study(tuple(t for t in study.trials if t.trial in test_names))
    return fit, test


def _one_seed(job) -> list[dict]:
    """The mocap fit of one paper-preset seed (see the module docstring)."""
    seed, mount, n_trials, zupt = job
    from pipeline.sim import simulate_study

    t0 = time.perf_counter()
    sim = simulate_study("paper", seed=seed, mount=mount, n_trials=n_trials)
    fs_true = {d: t.fs_effective_hz for d, t in sim.truth.devices.items()}
    return _fit_and_judge({"seed": seed, "unit": f"seed {seed}"}, sim.study, fs_true, zupt, t0)


def _packed(trial) -> dict:
    """A trial's fields in a form processes can pass (its mapping proxy is not picklable)."""
    import dataclasses

    fields = {f.name: getattr(trial, f.name) for f in dataclasses.fields(trial)}
    fields["mocap_links"] = dict(fields["mocap_links"])
    return fields


def _one_subject(job) -> list[dict]:
    """The mocap fit of one cohort subject (its own trials and bracelet pair)."""
    from pipeline.types import Study, Trial

    seed, subject, trials, fs_true, zupt = job
    study = Study(tuple(Trial(**f) for f in trials))
    return _fit_and_judge(
        {"seed": seed, "unit": subject}, study, fs_true, zupt, time.perf_counter()
    )


def _scale_floor(strides) -> dict:
    """What one length correction per device can reach on these strides: each device's
    best scale (least squares over all its included strides, every wearer's), then the
    mean error per side and group in %. Wearers who share a device but read differently
    before (their own, algorithm-and-device, bias) keep half their difference: that is
    the floor of any calibration with one scale per device."""
    s = strides[strides["included"].astype(bool)]
    x = 1.0 + s["eps_pct"].to_numpy(float) / 100.0
    out = {}
    fixed = np.empty_like(x)
    for dev in s["device"].unique():
        m = (s["device"] == dev).to_numpy()
        fixed[m] = x[m] * (x[m].sum() / (x[m] ** 2).sum()) - 1.0
    for side in ("left", "right", "both"):
        on = np.ones(len(s), bool) if side == "both" else (s["side"] == side).to_numpy()
        for group in (*s["group"].unique(), "all"):
            m = on & ((s["group"] == group).to_numpy() if group != "all" else True)
            if m.any():
                out[side, group] = 100.0 * float(fixed[m].mean())
    return out


def _fit_and_judge(key: dict, study, fs_true: dict, zupt: str, t0: float) -> list[dict]:
    """Fit on the first half of ``study``'s trials, judge on the rest: rows per side and
    group (``fs_true``: each device's true effective rate)."""
    from calib._jax import enable_x64

    enable_x64()
    from calib.calibrate import CalibrationSpec, calibrate, to_calibration
    from calib.calibrate.holdout import holdout_check
    from pipeline.agreement import evaluate_study
    from pipeline.errors import FitError
    from pipeline.mounts import MountSettings

    fit, test = _halves(study)
    base = MountSettings(zupt=zupt)  # the mount's defaults, as gaitcal calibrate
    ev_before = evaluate_study(test, base=base)
    before, floor = ev_before.agreement, _scale_floor(ev_before.strides)
    row0 = {
        **key,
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
            abs(cal.result.values[i] / fs_true[p.owner] - 1) * 100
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
        row["mean_pct_floor"] = floor.get((b["side"], b["group"]), np.nan)
        if after is not None:
            a = after[(after["side"] == b["side"]) & (after["group"] == b["group"])]
            if len(a):
                row["n_after"] = int(a["n"].iloc[0])
                row["mean_pct_after"] = float(a["eps_mean_pct"].iloc[0])
                row["sd_pct_after"] = float(a["eps_sd_pct"].iloc[0])
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def _many(args, zupt: str) -> None:
    """``--seeds`` (paper preset, one study per seed) or ``--preset cohort`` (one study
    per subject): fit each, print each as it ends, then the issue's goals over all."""
    import concurrent.futures as cf

    import pandas as pd

    t0 = time.perf_counter()
    if args.preset == "cohort":
        from pipeline.sim import simulate_study

        sim = simulate_study(
            "cohort",
            seed=args.seed,
            n_subjects=args.subjects,
            mount=args.mount,
            n_trials=args.trials,
            workers=args.jobs,
        )
        fs_true = {d: t.fs_effective_hz for d, t in sim.truth.devices.items()}
        subjects = sorted({t.subject for t in sim.study.trials})
        jobs = [
            (
                args.seed,
                s,
                [_packed(t) for t in sim.study.trials if t.subject == s],
                fs_true,
                zupt,
            )
            for s in subjects
        ]
        run, what = _one_subject, f"cohort preset, seed {args.seed}, {len(subjects)} subjects"
        print(f"simulated {len(subjects)} subjects ({time.perf_counter() - t0:.0f} s)", flush=True)
    else:
        lo, _, hi = args.seeds.partition("-")
        seeds = list(range(int(lo), int(hi or lo) + 1))
        jobs = [(s, args.mount, args.trials, zupt) for s in seeds]
        run, what = _one_seed, f"paper preset, {len(seeds)} seeds"
    rows = []
    ctx = __import__("multiprocessing").get_context("spawn")
    with cf.ProcessPoolExecutor(args.jobs, mp_context=ctx) as pool:
        for unit_rows in pool.map(run, jobs):
            r = unit_rows[0]
            print(
                f"{r['unit']}: {r['status']} (held-out check: {r['holdout'] or '-'});"
                f" rate error {r['rate_err_pct_max']:.3f} %;"
                f" held: {r['held'] or 'none'} ({r['wall_s']:.0f} s)",
                flush=True,
            )
            rows += unit_rows
            if args.csv:  # as it goes: a long run leaves what it finished
                pd.DataFrame(rows).to_csv(args.csv, index=False)
    _summary(
        pd.DataFrame(rows), f"{args.mount} mount, zupt {zupt}, {what}", time.perf_counter() - t0
    )


def _summary(df, what: str, wall_s: float) -> None:
    """The issue's goals over every unit (seed or subject) of ``df``."""
    groups = df[df["group"] != "all"] if (df["group"] != "all").any() else df
    status = df.groupby("unit")["status"].first()
    ok = status == "ok"
    n = len(status)
    print(f"\n{what}, fit on the first half of the trials, judged on the rest ({wall_s:.0f} s)")
    print(
        f"fits that wrote a calibration: {int(ok.sum())} of {n} (the rest: "
        + "; ".join(f"{st} x{k}" for st, k in status[~ok].str[:60].value_counts().items())
        + ")"
    )
    rate = df.groupby("unit")["rate_err_pct_max"].first()
    print(
        f"largest rate error against the truth: {np.nanmax(rate):.3f} % "
        f"({int((rate <= 0.05).sum())} of {int(rate.notna().sum())} within 0.05 %)"
    )
    written = groups[groups["status"] == "ok"]
    for when, g in (("before", groups), ("after", written)):
        m, sd = g[f"mean_pct_{when}"], g[f"sd_pct_{when}"]
        print(
            f"test trials, per side and group, {when} ({g['unit'].nunique()} units): |mean|"
            f" median {np.nanmedian(m.abs()):.2f} %, largest {np.nanmax(m.abs()):.2f} %"
            f" ({int((m.abs() <= 0.5).sum())} of {int(m.notna().sum())} within 0.5 %); SD"
            f" median {np.nanmedian(sd):.2f} %, largest {np.nanmax(sd):.2f} %"
            f" ({int((sd <= 1.0).sum())} of {int(sd.notna().sum())} within 1.0 %)"
        )
        by = g.groupby(["side", "group"])[
            [f"mean_pct_{when}", f"sd_pct_{when}", "mean_pct_floor"]
        ].median()
        for (side, grp), r in by.iterrows():
            print(
                f"  {side} {grp}: median over units of the mean {r.iloc[0]:+.2f} %,"
                f" of the SD {r.iloc[1]:.2f} % (one scale per device at best:"
                f" {r.iloc[2]:+.2f} %)"
            )
    f = written["mean_pct_floor"]
    gap = (written["mean_pct_after"] - f).abs()
    print(
        f"the best one scale per device can do on the test trials: |mean| median"
        f" {np.nanmedian(f.abs()):.2f} % ({int((f.abs() <= 0.5).sum())} of {int(f.notna().sum())}"
        f" within 0.5 %); after, |mean - that| median {np.nanmedian(gap):.2f} %"
    )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mount", choices=["shank", "foot"], default="shank")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", help="a range of seeds, e.g. 101-120: the mocap fit of each")
    ap.add_argument(
        "--preset",
        choices=["paper", "cohort"],
        default="paper",
        help="cohort: --subjects wearers of --seed, each fitted on its own trials",
    )
    ap.add_argument("--subjects", type=int, default=50, help="with --preset cohort")
    ap.add_argument("--jobs", type=int, default=1, help="processes for --seeds or a cohort")
    ap.add_argument(
        "--csv", help="with --seeds or a cohort: the rows, one per study, side and group"
    )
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
    if args.seeds or args.preset == "cohort":
        _many(args, zupt)
        return

    from calib.calibrate import CalibrationSpec, calibrate, to_calibration
    from calib.report import print_fit
    from pipeline.agreement import evaluate_study
    from pipeline.params import LegParams
    from pipeline.sim import simulate_study

    t0 = time.perf_counter()
    sim = simulate_study("paper", seed=args.seed, mount=args.mount, n_trials=args.trials)
    study = sim.study
    fit, test = _halves(study)
    fit_names = sorted({t.trial for t in fit.trials})
    test_names = sorted({t.trial for t in test.trials})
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
