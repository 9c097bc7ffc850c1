"""``gaitcal convert FILE --out canonical.csv``: any supported IMU format to canonical CSV.

The repairs of the reader are applied (exact duplicates dropped, gaps filled); ``time_s``
is kept where the source has time stamps. Acceleration is written in m/s^2 and angular
rate in rad/s unless ``--acc-unit-out``/``--gyr-unit-out`` say otherwise. The output is
written atomically and an existing one is refused without ``--force``. Never imports JAX.
"""

from __future__ import annotations

import argparse

from pipeline.constants import IMU_FORMATS


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "file",
        metavar="FILE",
        help="an IMU recording (canonical CSV, NGIMU, x-IMU, gaitmap CSV, Xsens MT text export or gaittoolbox CSV)",
    )
    parser.add_argument("--out", required=True, metavar="CSV", help="the canonical CSV to write")
    parser.add_argument(
        "--format",
        dest="fmt",
        choices=IMU_FORMATS,
        help="the file's format (detected when omitted)",
    )
    parser.add_argument(
        "--fs",
        type=float,
        metavar="HZ",
        help="the device's nominal rate (reported; the canonical file does not store it)",
    )
    parser.add_argument(
        "--side",
        choices=("left", "right"),
        default="left",
        help="the leg (picks the sensor in a two-sensor gaitmap file); default left",
    )
    parser.add_argument(
        "--sensor", metavar="NAME", help="the sensor to read from a gaitmap file that holds several"
    )
    parser.add_argument(
        "--acc-unit",
        choices=("g", "m_s2"),
        help="accelerometer unit of the input, where it does not state it",
    )
    parser.add_argument(
        "--gyr-unit",
        choices=("deg_s", "rad_s"),
        help="gyroscope unit of the input, where it does not state it",
    )
    parser.add_argument(
        "--acc-unit-out",
        choices=("g", "m_s2"),
        default="m_s2",
        help="accelerometer unit to write (default m_s2)",
    )
    parser.add_argument(
        "--gyr-unit-out",
        choices=("deg_s", "rad_s"),
        default="rad_s",
        help="gyroscope unit to write (default rad_s)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from pipeline._atomic import check_writable
    from pipeline.errors import InputError
    from pipeline.io import read_imu, write_canonical_imu

    src, out = Path(args.file), Path(args.out)
    if out.exists() and src.exists() and out.resolve() == src.resolve():
        raise InputError(f"'{out}': --out names the input file; write the canonical CSV elsewhere")
    check_writable(out, args.force)  # fail before reading a large file
    rec = read_imu(
        src,
        fmt=args.fmt,
        side=args.side,
        fs_nominal_hz=args.fs,
        acc_unit=args.acc_unit,
        gyr_unit=args.gyr_unit,
        sensor=args.sensor,
    )
    write_canonical_imu(
        rec, out, force=args.force, acc_unit=args.acc_unit_out, gyr_unit=args.gyr_unit_out
    )
    rep = rec.report
    time_note = "time_s kept" if rec.time_s is not None else "no time stamps in the source"
    print(
        f"wrote {out}: {rec.n_samples} samples from {rep.n_rows} rows ({rep.n_duplicates_removed} duplicates dropped,"
        f" {rep.n_missing} samples filled in {len(rep.gaps)} gaps); acc {rep.units['acc']} -> {args.acc_unit_out},"
        f" gyr {rep.units['gyr']} -> {args.gyr_unit_out}; {time_note}"
    )
    print(
        "the nominal rate is not stored in a canonical file: give it in the manifest (fs_nominal_hz) or with --fs"
    )
    return 0
