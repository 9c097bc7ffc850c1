"""``gaitcal process``: strides and trial summaries from a study or a single recording.

Never imports JAX.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.constants import IMU_FORMATS

from . import _options


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="STUDY_OR_FILE", help="a manifest CSV or one recording")
    p.add_argument("--out", required=True, help="stride table (CSV)")
    p.add_argument("--summary", help="per-leg, per-trial summary table (CSV)")
    p.add_argument(
        "--plots",
        help="folder for figures: per trial, stride length over time and left against right;"
        " per leg, the trajectory and the contacts on the jerkage",
    )
    _options.add_calibration(p)
    p.add_argument(
        "--side",
        choices=["left", "right"],
        default="left",
        help="side of a single recording (default left)",
    )
    p.add_argument(
        "--device",
        help="device id of a single recording, for --calibration (default: its file stem, "
        "as gaitcal calibrate names it)",
    )
    p.add_argument(
        "--format",
        dest="fmt",
        choices=IMU_FORMATS,
        help="format of a single recording (detected when absent)",
    )
    _options.add_mount(p)
    _options.add_rate_and_threshold(p)
    _options.add_defaults(p)
    _options.add_ahrs(p)
    _options.add_zupt(p)
    _options.add_edge(p)
    _options.add_contacts(p)
    p.add_argument(
        "--include-start-end",
        action="store_true",
        help="count the gait initiation and termination strides (flagged start, end) in the"
        " summary's means (left out by default)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")


def run(args) -> int:
    from pipeline._atomic import check_outputs, output_set, write_csv
    from pipeline.calibration import read_calibration
    from pipeline.errors import InputError
    from pipeline.io import read_study
    from pipeline.study import process_study, strides_table, trials_table

    from ..cli import first_missing

    def need_vqf() -> None:
        if first_missing(("vqf",)):
            raise InputError(
                "--ahrs vqf needs the vqf package, which is not installed: pip install vqf"
                " (a dependency of gaitcal: reinstalling gaitcal brings it)"
            )

    if args.ahrs == "vqf":
        need_vqf()
    out, *rest = check_outputs([args.out, args.summary], args.force)
    summary = rest[0] if rest else None
    base = _options.settings(args)
    cal = read_calibration(args.calibration) if args.calibration else None
    study = read_study(
        args.input, side=args.side, fmt=args.fmt, device=args.device, mount=args.mount
    )
    plots = _plot_paths(study, Path(args.plots)) if args.plots else []
    check_outputs([out, summary, *(p for _, _, p in plots)], args.force)  # before the work
    if any(base.params(leg.mount).ahrs == "vqf" for t in study.trials for leg in t.legs):
        need_vqf()  # a mount whose default AHRS is VQF
    runs = list(
        process_study(
            study,
            calibration=cal,
            fs_option=args.fs,
            base=base,
            allow_other_devices=args.allow_other_devices,
            ic_feature=args.contacts,
            allow_far_rate=args.allow_far_rate,
        )
    )
    strides = strides_table(runs)
    trials = trials_table(runs, include={"start", "end"} if args.include_start_end else set())
    # one set: the tables and figures appear together or not at all, none over another
    with output_set(args.force) as claim:
        write_csv(strides, claim(out))
        if summary is not None:
            write_csv(trials, claim(summary))
        if plots:
            _plots(runs, plots, claim)
    for run_ in runs:
        for side, leg in run_.legs.items():
            for note in leg.notes:
                print(
                    f"warning: {run_.trial.subject}/{run_.trial.trial} {side}: {note}",
                    file=sys.stderr,
                )
    _options.print_settings(
        (leg.recording.mount, _options.used_params(leg))
        for run_ in runs
        for leg in run_.legs.values()
    )
    _print_summary(trials, out, summary)
    return 0


def _print_summary(trials, out, summary) -> None:
    cols = [
        "subject",
        "trial",
        "side",
        "mount",
        "n_strides",
        "n_in_means",
        "mean_stride_length_m",
        "final_displacement_m",
        "fs_used_hz",
        "fs_source",
    ]
    with __import__("pandas").option_context("display.width", 140, "display.max_rows", 200):
        print(trials[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"wrote {out}" + (f" and {summary}" if summary else ""))


def _plot_paths(study, folder: Path) -> list[tuple[tuple[str, str, str], str, Path]]:
    """``((subject, trial, side), kind, path)`` of every figure: file names made from the
    manifest's names by :func:`pipeline._atomic.safe_name` (never a path, never outside
    ``folder``), two legs whose names would share a file refused here."""
    from pipeline._atomic import safe_name
    from pipeline.errors import OutputError

    out, seen = [], {}
    for t in study.trials:
        for leg in t.legs:
            key = (t.subject, t.trial, leg.side)
            stem = "_".join(safe_name(v) for v in key)
            if stem.casefold() in seen and seen[stem.casefold()] != key:
                raise OutputError(
                    f"'{folder}': the figures of {'/'.join(seen[stem.casefold()])} and "
                    f"{'/'.join(key)} would share the name {stem}; rename a subject or trial"
                )
            seen[stem.casefold()] = key
            for kind in ("trajectory", "jerkage"):
                out.append((key, kind, folder / f"{stem}_{kind}.png"))
        # per trial: stride length over time, the legs side by side
        stem = "_".join(safe_name(v) for v in (t.subject, t.trial))
        out.append(((t.subject, t.trial, ""), "strides", folder / f"{stem}_strides.png"))
    return out


def _plots(runs, plots, claim) -> None:
    from pipeline.plots import plot_jerkage, plot_strides, plot_trajectory, render

    paths = {(key, kind): p for key, kind, p in plots}
    for run_ in runs:
        p = paths[((run_.trial.subject, run_.trial.trial, ""), "strides")]
        fig = plot_strides(
            {side: (leg.result.strides, leg.fs_hz) for side, leg in run_.legs.items()},
            f"{run_.trial.subject}/{run_.trial.trial}: stride length over time",
        )
        render(fig, claim(p), p)
        for side, leg in run_.legs.items():
            key = (run_.trial.subject, run_.trial.trial, side)
            title = "/".join(key)
            r = leg.result
            p = paths[(key, "trajectory")]
            render(plot_trajectory(r.position_m, r.contacts, f"{title}: trajectory"), claim(p), p)
            p = paths[(key, "jerkage")]
            fig = plot_jerkage(
                leg.recording.acc_m_s2,
                r.feature,
                r.contacts,
                leg.fs_hz,
                r.stance,
                f"{title}: acceleration and jerkage",
            )
            render(fig, claim(p), p)
