"""``gaitcal evaluate``: agreement of the runtime's strides with mocap, in the layout of
the seed's Table 1 (:mod:`pipeline.agreement`).

Writes ``DIR/agreement.csv``, ``DIR/strides.csv``, ``DIR/contacts.csv``,
``DIR/agreement.md`` and ``DIR/figures/``; prints the table. Never imports JAX.
"""

from __future__ import annotations

import argparse
import sys

from . import _options


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="STUDY", help="a manifest CSV whose rows name mocap files")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    _options.add_calibration(p)
    p.add_argument(
        "--length",
        choices=["horizontal", "3d"],
        default="horizontal",
        help="stride length compared (default horizontal)",
    )
    p.add_argument(
        "--offset",
        choices=["manifest", "xcorr"],
        default="manifest",
        help="IMU-mocap offset: the manifest's mocap_offset_s (estimated when it is"
        " empty), or estimated by cross-correlating angular rates",
    )
    p.add_argument(
        "--clock",
        choices=["auto", "leg", "xcorr"],
        default="auto",
        help="rate mapping IMU samples onto the mocap clock: the leg's rate (leg),"
        " the rate that aligns IMU and mocap (xcorr), or xcorr when the leg ran"
        " on its nominal rate (auto, default)",
    )
    p.add_argument(
        "--no-offset-check",
        action="store_true",
        help="do not refuse a manifest offset that the cross-correlation refutes, nor a"
        " mocap whose cross-correlation offset does not single out its trial",
    )
    p.add_argument(
        "--max-gap",
        type=float,
        default=0.1,
        metavar="S",
        help="fill mocap gaps up to this long (s), exclude longer ones (default 0.1)",
    )
    p.add_argument(
        "--trials",
        metavar="T1,T2",
        help="score these trials only (comma-separated trial names; e.g. the held-out ones)",
    )
    p.add_argument(
        "--include-turns",
        action="store_true",
        help="count strides flagged turn (loops in a small room turn at most strides)",
    )
    p.add_argument(
        "--figures",
        choices=["first", "all", "none"],
        default="first",
        help="figures per subject: of its first trial (default), all, none",
    )
    _options.add_rate_and_threshold(p)
    _options.add_defaults(p)
    _options.add_zupt(p)
    _options.add_contacts(p)
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")


def run(args) -> int:
    from pathlib import Path

    import pandas as pd

    from pipeline.agreement import evaluate_study, write_evaluation
    from pipeline.agreement.stats import AGREEMENT_COLUMNS
    from pipeline.calibration import read_calibration
    from pipeline.errors import InputError
    from pipeline.io import is_manifest, read_study, study_path

    path = study_path(args.input)
    from pipeline.io.study import check_not_a_broken_manifest

    check_not_a_broken_manifest(path)
    if not is_manifest(path):
        raise InputError(
            f"'{path}': not a manifest (its header names no imu_path); evaluate"
            " needs a manifest whose rows give mocap_path and mocap_markers"
        )
    if args.max_gap < 0:
        raise InputError(f"--max-gap must be >= 0 s, got {args.max_gap}")
    base = _options.settings(args)
    cal = read_calibration(args.calibration) if args.calibration else None
    out = Path(args.out)
    for name in ("agreement.csv", "strides.csv", "contacts.csv", "agreement.md"):
        if (out / name).exists() and not args.force:  # fail before the work
            raise InputError(f"'{out / name}': output exists; choose another --out or pass --force")
    study = read_study(path)
    ev = evaluate_study(
        study,
        calibration=cal,
        base=base,
        fs_option=args.fs,
        allow_other_devices=args.allow_other_devices,
        ic_feature=args.contacts,
        length=args.length,
        offset=args.offset,
        clock=args.clock,
        max_gap_s=args.max_gap,
        check_offset=not args.no_offset_check,
        allow_far_rate=args.allow_far_rate,
        trials=None
        if args.trials is None
        else [t.strip() for t in args.trials.split(",") if t.strip()],
        include_turns=args.include_turns,
    )
    write_evaluation(ev, out, force=args.force, figures=args.figures)
    for subject, trial, side, note in ev.notes:
        print(f"note: {subject}/{trial}{' ' + side if side else ''}: {note}", file=sys.stderr)
    _options.print_settings(
        (leg.recording.mount, _options.used_params(leg))
        for run in ev.runs
        for leg in run.legs.values()
    )
    # the console table: the agreement columns up to the ICC, without the percentage MAE
    cols = [c for c in AGREEMENT_COLUMNS[: AGREEMENT_COLUMNS.index("icc") + 1] if c != "mae_pct"]
    with pd.option_context("display.width", 160, "display.max_rows", 100):
        print(ev.agreement[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(
        f"eps = IMU - mocap on {ev.length} stride length; wrote {out}/agreement.csv,"
        " strides.csv, contacts.csv, agreement.md"
        + ("" if args.figures == "none" else " and figures/")
    )
    return 0
