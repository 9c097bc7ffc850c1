"""``gaitcal simulate``: a bracelet pair's walks with mocap and a truth file.

Writes canonical IMU CSVs, one mocap file per trial, ``manifest.csv`` and ``truth.json``
into ``--out`` (see :mod:`pipeline.sim.files`) and prints what it wrote: subjects,
trials, strides inside the capture volume per subject, and each device's parameters.
Never imports JAX.
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset",
        choices=("paper", "cohort"),
        default="paper",
        help="paper: the seed's two subjects and one bracelet pair; cohort: drawn wearers",
    )
    parser.add_argument(
        "--subjects", type=int, metavar="N", help="cohort size (cohort preset only; default 10)"
    )
    parser.add_argument(
        "--trials", type=int, default=6, metavar="N", help="trials per subject (default 6)"
    )
    parser.add_argument(
        "--mount",
        choices=("shank", "foot"),
        default="shank",
        help="sensor placement (default shank)",
    )
    parser.add_argument(
        "--floor", choices=("hard", "soft"), default="hard", help="floor (default hard)"
    )
    parser.add_argument(
        "--walk-length",
        type=float,
        default=8.0,
        metavar="M",
        help="straight walk length (default 8)",
    )
    parser.add_argument(
        "--capture-length",
        type=float,
        default=5.0,
        metavar="M",
        help="length of the mocap capture volume over the middle of the walk (default 5)",
    )
    parser.add_argument(
        "--heel-strike-scale",
        type=float,
        default=1.0,
        metavar="X",
        help="multiplies every heel-contact speed (default 1)",
    )
    parser.add_argument(
        "--sensor-height",
        type=float,
        metavar="M",
        help="every wearer's shank sensor this high above the ankle (0.08-0.42 m;"
        " default: the preset's)",
    )
    parser.add_argument(
        "--cadence",
        type=float,
        metavar="STEPS_MIN",
        help="every wearer walks at this cadence (40-160 steps/min; default: the preset's)",
    )
    parser.add_argument(
        "--no-device-errors",
        action="store_true",
        help="ideal devices: nominal rate, no scale, bias, misalignment, quantisation or clipping",
    )
    parser.add_argument("--no-noise", action="store_true", help="no sensor or marker noise")
    parser.add_argument(
        "--timestamps", action="store_true", help="write host time stamps (with latency and jitter)"
    )
    parser.add_argument(
        "--stream-defects", action="store_true", help="lose and duplicate rare samples"
    )
    parser.add_argument(
        "--mocap-format",
        choices=("csv", "tsv", "c3d"),
        default="csv",
        help="mocap files: canonical CSV, QTM TSV or C3D (default csv)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        required=True,
        help="seeds everything; the same seed writes the same files",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output folder (refused when not empty, unless --force)",
    )
    parser.add_argument("--force", action="store_true", help="write into a non-empty folder")


def run(args: argparse.Namespace) -> int:
    from pipeline.errors import InputError
    from pipeline.sim import simulate_study, write_sim_study

    if args.preset == "paper" and args.subjects is not None:
        raise InputError(
            "--subjects applies to --preset cohort only; the paper preset has its two subjects"
        )
    if args.trials < 1:
        raise InputError(f"--trials must be at least 1, got {args.trials}")
    if args.subjects is not None and args.subjects < 1:
        raise InputError(f"--subjects must be at least 1, got {args.subjects}")
    if not args.heel_strike_scale >= 0.0:  # also refuses nan
        raise InputError(f"--heel-strike-scale must be >= 0, got {args.heel_strike_scale}")
    # the other ranges (sensor height, cadence, heel strike) are simulate_study's
    sim = simulate_study(
        args.preset,
        seed=args.seed,
        n_subjects=args.subjects,
        mount=args.mount,
        device_errors=not args.no_device_errors,
        noise=not args.no_noise,
        n_trials=args.trials,
        walk_length_m=args.walk_length,
        floor=args.floor,
        heel_strike_scale=args.heel_strike_scale,
        capture_length_m=args.capture_length,
        timestamps=args.timestamps,
        stream_defects=args.stream_defects,
        sensor_height_m=args.sensor_height,
        cadence_steps_min=args.cadence,
    )
    manifest = write_sim_study(sim, args.out, mocap_format=args.mocap_format, force=args.force)
    truth = sim.truth
    n_trials = len(truth.trials)
    print(
        f"gaitcal simulate: preset {truth.preset}, seed {truth.seed}, {len(truth.subjects)} subjects,"
        f" {n_trials} trials, {args.mount} mount, {args.floor} floor,"
        f" device errors {'off' if args.no_device_errors else 'on'}, noise {'off' if args.no_noise else 'on'}"
    )
    print(
        f"wrote {manifest} ({2 * n_trials} IMU files, {n_trials} {args.mocap_format} mocap files) and {manifest.parent / 'truth.json'}"
    )
    show = list(truth.subjects.values())
    for s in show[:20]:
        nl, nr = (
            truth.strides_in_capture(s.subject, "left"),
            truth.strides_in_capture(s.subject, "right"),
        )
        print(
            f"  {s.subject}: {s.group}{'' if s.paretic_side == 'none' else ', paretic ' + s.paretic_side},"
            f" stride {s.stride_length_m:.2f} m at {s.stride_time_s:.2f} s;"
            f" strides in the capture volume: {nl + nr} (left {nl}, right {nr})"
        )
    if len(show) > 20:
        total = truth.strides_in_capture()
        print(f"  ... {len(show) - 20} more subjects; {total} strides in the capture volume in all")
    devices = list(truth.devices.values())
    for d in devices[:8]:
        scale = ", ".join(f"{x:.3f}" for x in d.acc_scale)
        gscale = ", ".join(f"{x:.3f}" for x in d.gyr_scale)
        print(
            f"  device {d.device_id}: fs_effective {d.fs_effective_hz:.4f} Hz ({d.rate_error_ppm:+.0f} ppm),"
            f" acc scale [{scale}], gyr scale [{gscale}]"
            + ("" if not args.no_device_errors else " (errors switched off in the files)")
        )
    if len(devices) > 8:
        print(f"  ... {len(devices) - 8} more devices (all in truth.json)")
    return 0
