"""``gaitcal calibrate``: fit thresholds, effective rates and scales; write the file."""

from __future__ import annotations

import argparse

from . import _options


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", metavar="STUDY", help="manifest CSV (or one recording)")
    p.add_argument(
        "--objective",
        action="append",
        required=True,
        metavar="NAME[:WEIGHT]",
        help="mocap, endpoint, loop, distance or timestamps; repeatable",
    )
    p.add_argument("--out", required=True, help="calibration file to write (JSON)")
    p.add_argument(
        "--shared-threshold",
        action="store_true",
        help="one stance threshold for both legs of a wearer",
    )
    p.add_argument(
        "--fixed-pivot-radius",
        action="store_true",
        help="keep the pivot-aware update's radius (how high the bracelets sit above the "
        "ankles) at its setting for every wearer; by default, with --objective mocap and "
        "the pivot-aware update (shank legs' default), it is fitted per wearer relative to "
        "the first wearer of the devices they share",
    )
    p.add_argument(
        "--no-timestamps-prior",
        action="store_true",
        help="do not add the time stamps' rate as a prior (by default a recording with "
        "time stamps adds --objective timestamps, so that the fitted rate stays within "
        "their uncertainty)",
    )
    p.add_argument(
        "--anchor",
        metavar="DEVICE|left|right",
        help="device whose scale stays 1 when no objective fixes absolute scale",
    )
    p.add_argument("--length", choices=["horizontal", "3d"], default="horizontal")
    p.add_argument(
        "--include-turns",
        action="store_true",
        help="the mocap objective compares strides flagged turn too, as evaluate"
        " --include-turns counts them (loops in a small room turn at most strides); the"
        " held-out check then scores them too",
    )
    p.add_argument(
        "--trials",
        metavar="T1,T2,...",
        help="fit on these trials only (comma-separated trial names)",
    )
    p.add_argument(
        "--side",
        choices=["left", "right"],
        default="left",
        help="side of a single recording (default left)",
    )
    p.add_argument("--fs", type=float, help="nominal rate of a single recording, in Hz")
    p.add_argument("--device", help="device id of a single recording (default: its file stem)")
    _options.add_mount(p)
    p.add_argument(
        "--loop",
        action="store_true",
        help="a single recording is a closed loop (for --objective loop)",
    )
    _options.add_defaults(p)
    _options.add_zupt(p)
    _options.add_edge(p)
    hold = p.add_mutually_exclusive_group()
    hold.add_argument(
        "--folds",
        type=int,
        metavar="K",
        help="folds of the held-out check (by trial; default: a wearer's number of trials, "
        "at most 5): each fold is fitted on the other trials and judged by the runtime on "
        "its own against the mocap",
    )
    hold.add_argument(
        "--no-holdout",
        action="store_true",
        help="skip the held-out check (the file then says it was not checked)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite an existing --out; write the calibration even where the held-out "
        "check fails (the file then records the failure)",
    )


def load_study(args):
    """The study to fit (:func:`pipeline.io.read_study`), with ``--trials`` applied."""
    from pipeline.errors import InputError
    from pipeline.io import read_study
    from pipeline.types import Study

    study = read_study(
        args.study,
        side=args.side,
        fs_nominal_hz=args.fs,
        device=args.device,
        loop=args.loop,
        mount=args.mount,
    )
    if args.trials:
        keep = {t.strip() for t in args.trials.split(",") if t.strip()}
        trials = tuple(t for t in study.trials if t.trial in keep)
        if not trials:
            raise InputError(f"--trials {args.trials}: none of these trials is in the study")
        study = Study(trials, study.manifest)
    return study


def run(args) -> int:
    import sys
    import time

    from calib._jax import enable_x64

    enable_x64()  # before the twin's modules make any array
    from calib.calibrate import CalibrationSpec, calibrate, parse_objectives, to_calibration
    from calib.calibrate.export import check_applies
    from calib.calibrate.params import resolve_settings
    from calib.report import agreement_before_after, print_fit
    from pipeline._atomic import check_writable
    from pipeline.calibration import write_calibration
    from pipeline.errors import FitError, InputError

    objectives = parse_objectives(args.objective)
    out = check_writable(args.out, args.force)
    study = load_study(args)
    spec = CalibrationSpec(
        objectives,
        shared_threshold=args.shared_threshold,
        fit_pivot_radius=not args.fixed_pivot_radius,
        timestamps_prior=not args.no_timestamps_prior,
        anchor=args.anchor,
        length=args.length,
        base=_options.settings(args),
        include_turns=args.include_turns,
    )
    spec = resolve_settings(spec, study.trials)  # each leg's mount; refused where they differ
    print(f"fitting {len(study.trials)} trials with {', '.join(objectives)} ...", file=sys.stderr)
    _options.print_settings(
        ((leg.mount, spec.base) for t in study.trials for leg in t.legs), file=sys.stderr
    )
    if args.folds is not None and args.folds < 2:
        raise InputError(f"--folds {args.folds}: give 2 or more (or --no-holdout)")
    t_fit = time.perf_counter()
    cal = calibrate(
        study,
        spec,
        progress=lambda line: print(
            f"  [{time.perf_counter() - t_fit:.0f} s] {line}", file=sys.stderr, flush=True
        ),
    )
    data = {
        "study": str(args.study),
        "trials": [f"{t.subject}/{t.trial}" for t in study.trials],
        "devices": sorted({leg.recording.device for leg in cal.legs}),
        "wearers": sorted({leg.trial.subject for leg in cal.legs}),
    }
    calibration = to_calibration(cal, data)
    print_fit(cal)
    for note in check_applies(
        study.trials, calibration, cal.spec.base, out, include_turns=args.include_turns
    ):
        print(f"note: {note}", file=sys.stderr)
    if "mocap" in objectives and any(t.mocap is not None for t in study.trials):
        agreement_before_after(
            study, calibration, args.length, base=cal.spec.base, include_turns=args.include_turns
        )
    check = _holdout(args, study, cal)
    calibration.provenance["holdout"] = check.to_json()
    if check.status == "failed":
        if not args.force:
            raise FitError(
                f"'{out}': not written: the held-out check failed: {check.reason}; fit on more"
                " trials or fewer values (--shared-threshold), or --force to write it anyway"
                " (the file then records the failure)"
            )
        print(
            f"warning: the held-out check failed ({check.reason}); written with --force,"
            " and the file records the failure",
            file=sys.stderr,
        )
    write_calibration(calibration, out, force=args.force)
    print(f"wrote {out}")
    return 0


def _holdout(args, study, cal):
    """The held-out check (:mod:`calib.calibrate.holdout`), its progress on stderr and its
    table on stdout."""
    import sys

    from calib.calibrate.holdout import HoldoutCheck, holdout_check
    from calib.report import print_holdout

    if args.no_holdout:
        check = HoldoutCheck("not checked", "--no-holdout: the held-out check was turned off")
    else:
        check = holdout_check(
            study, cal, folds=args.folds, progress=lambda line: print(line, file=sys.stderr)
        )
    print_holdout(check)
    return check
