"""``gaitcal demo``: simulate a paper-like bracelet pair, process it, calibrate it against
mocap and against the equal-endpoint constraint, and show the agreement before and after.
"""

from __future__ import annotations

import argparse

from . import _options


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", default="demo-output", help="folder for everything (default demo-output)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--mount",
        choices=["shank", "foot"],
        default="shank",
        help="sensor mounting of the simulated pair (default shank, as the seed); it is "
        "processed with that mount's defaults (see --defaults)",
    )
    _options.add_defaults(p)
    p.add_argument(
        "--trials", type=int, default=4, help="trials per subject: half fit, half test (default 4)"
    )
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")


def _say(msg: str) -> None:
    print(f"\n== {msg}", flush=True)


def run(args) -> int:
    import shutil
    import time
    from pathlib import Path

    from calib._jax import enable_x64
    from pipeline.errors import InputError

    enable_x64()  # before the twin's modules make any array

    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        if not args.force:
            raise InputError(f"'{out}': exists and is not empty; pass --force to replace it")
        shutil.rmtree(out)
    if args.trials < 2 or args.trials % 2:
        raise InputError(f"--trials {args.trials}: give an even number, at least 2")
    t0 = time.perf_counter()
    from pipeline.sim import simulate_study, write_sim_study

    _say(
        f"1. simulate the 'paper' preset (seed {args.seed}, {args.mount} mount, "
        f"{args.trials} trials per subject): one healthy and one hemiparetic subject, one "
        "bracelet pair whose right IMU under-reads"
    )
    sim = simulate_study("paper", seed=args.seed, mount=args.mount, n_trials=args.trials)
    manifest = write_sim_study(sim, out / "study", force=True)
    for dev, p in sim.truth.devices.items():
        print(
            f"   {dev}: true effective rate {p.fs_effective_hz:.4f} Hz "
            f"({(p.fs_effective_hz / p.fs_nominal_hz - 1) * 1e6:+.0f} ppm), "
            f"acc scale {', '.join(f'{v:.3f}' for v in p.acc_scale)}"
        )
    print(f"   wrote {manifest}")

    from pipeline.agreement.evaluate import evaluate_study
    from pipeline.io import read_study
    from pipeline.mounts import describe_legs
    from pipeline.types import Study

    base = _options.settings(args)  # each leg's mount (the manifest's mount column)
    study = read_study(manifest)
    legs = [(leg.mount, base.params(leg.mount)) for t in study.trials for leg in t.legs]
    for line in describe_legs(legs):
        print(f"   {line}")
    names = sorted({t.trial for t in study.trials})
    fit_names, test_names = names[: len(names) // 2], names[len(names) // 2 :]
    fit = Study(tuple(t for t in study.trials if t.trial in fit_names), study.manifest)
    test = Study(tuple(t for t in study.trials if t.trial in test_names), study.manifest)

    def table(ev, title):
        a = ev.agreement
        a = a[a["group"] == "all"][
            ["side", "n", "eps_mean_mm", "eps_mean_pct", "eps_sd_mm", "eps_sd_pct"]
        ]
        print(f"   {title}")
        print(
            "   "
            + a.to_string(index=False, float_format=lambda v: f"{v:.1f}").replace("\n", "\n   ")
        )

    _say(
        f"2. the runtime without calibration, against mocap on the test trials "
        f"({', '.join(test_names)})"
    )
    p0 = base.params(args.mount)
    table(
        evaluate_study(test, base=base),
        f"uncalibrated (nominal 256 Hz, {p0.zupt} stance update, "
        f"{p0.stationary_threshold_m_s2:.2f} m/s^2 threshold)",
    )

    from calib.calibrate import CalibrationSpec, calibrate, to_calibration
    from calib.report import print_fit
    from pipeline.calibration import write_calibration

    for objective, label in (
        ("mocap", "mocap strides and the mocap clock"),
        ("endpoint", "the equal-endpoint constraint (left device anchored)"),
    ):
        _say(
            f"3{'ab'[objective == 'endpoint']}. calibrate on the fitting trials "
            f"({', '.join(fit_names)}) with {label}"
        )
        cal = calibrate(fit, CalibrationSpec({objective: 1.0}, base=base))
        print_fit(cal)
        calibration = to_calibration(cal, {"study": str(manifest), "trials": fit_names})
        path = out / f"calibration_{objective}.json"
        write_calibration(calibration, path, force=True)
        print(f"   wrote {path}")
        table(
            evaluate_study(test, calibration=calibration, base=base),
            f"test trials after the {objective} calibration",
        )
    _say(f"done in {time.perf_counter() - t0:.0f} s; everything is under {out}/")
    return 0
