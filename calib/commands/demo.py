"""``gaitcal demo``: simulate a paper-like bracelet pair, process it, calibrate it against
mocap and against the equal-endpoint constraint, and show the agreement before and after.
"""

from __future__ import annotations

import argparse

import numpy as np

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


class _Heartbeat:
    """Print the time elapsed every ``every_s`` while a long step runs (a fit: silence
    of a minute looks like a hang)."""

    def __init__(self, label: str, every_s: float = 15.0) -> None:
        import threading
        import time

        self._label, self._every = label, every_s
        self._stop = threading.Event()
        self._t0 = time.perf_counter()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self) -> None:
        import time

        while not self._stop.wait(self._every):
            print(f"   ... {self._label} ({time.perf_counter() - self._t0:.0f} s)", flush=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def _corrections(calibration, truth, bias_pct: dict[str, float]) -> list[str]:
    """Per device, the fitted rate beside the true one, and the length correction the
    fitted rate and scale make together beside the uncalibrated bias it corrects."""
    lines = []
    for dev, entry in calibration.devices.items():
        side = entry["side"]
        true = truth.devices[dev]
        fs = entry["fs_effective_hz"].value if "fs_effective_hz" in entry else true.fs_nominal_hz
        scale = entry["scale"].value if "scale" in entry else 1.0
        # a stride's length from double integration goes with the square of the sample
        # period: a slower clock, taken at its nominal rate, reads short
        factor = (true.fs_nominal_hz / fs) ** 2 * scale
        ideal = 1.0 / (1.0 + bias_pct[side] / 100.0)
        rate = (
            f"rate {fs:.3f} Hz (true {true.fs_effective_hz:.3f} Hz)"
            if entry.get("fs_effective_hz") is not None and entry["fs_effective_hz"].se is not None
            else f"rate not fitted ({fs:.3f} Hz; true {true.fs_effective_hz:.3f} Hz)"
        )
        lines.append(
            f"   {dev} ({side}): {rate}, scale {scale:.4f}: lengths x{factor:.4f} in all,"
            f" against an uncalibrated bias of {bias_pct[side]:+.2f} % on the test trials"
            f" (which x{ideal:.4f} would remove)"
        )
    return lines


def _effects(table, objective: str) -> str:
    """One line: what the calibration did to the agreement on the same strides."""
    rows = table.set_index(["calibration", "side"])
    parts = []
    for side in ("left", "right"):
        b, a = rows.loc[("none", side)], rows.loc[(objective, side)]
        parts.append(
            f"{side} bias {b.eps_mean_mm:+.1f} -> {a.eps_mean_mm:+.1f} mm,"
            f" SD {b.eps_sd_mm:.1f} -> {a.eps_sd_mm:.1f} mm"
        )
    return "; ".join(parts)


WHY = {
    "mocap": "fits each device's rate and scale and each leg's threshold to the mocap"
    " strides: it removes each leg's own bias",
    "endpoint": "asks only that both legs end each straight walk the same distance from"
    " where they started: it sets the right device's scale relative to the left one,"
    " which keeps scale 1 and its nominal rate (the anchor), so whatever the left leg"
    " misreads stays, and the right is scaled to match it; the distances include the"
    " walk's first and last steps, which are not strides. It cannot fix an absolute"
    " scale, only the two legs' ratio: use it for symmetry, with mocap or a known"
    " distance for absolute lengths",
}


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
            f"({(p.fs_effective_hz / p.fs_nominal_hz - 1) * 1e6:+.0f} ppm off its nominal "
            f"{p.fs_nominal_hz:g} Hz); accelerometer gains "
            f"{', '.join(f'{v:.3f}' for v in p.acc_scale)} (x, y, z)"
        )
    print(
        "   (a fitted scale multiplies stride lengths: it is not an accelerometer gain, and is"
        " compared below with the length bias it corrects)"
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
    ev0 = evaluate_study(test, base=base)
    table(
        ev0,
        f"uncalibrated (nominal 256 Hz, {p0.zupt} stance update, "
        f"{p0.stationary_threshold_m_s2:.2f} m/s^2 threshold)",
    )
    a0 = ev0.agreement[ev0.agreement["group"] == "all"].set_index("side")
    bias_pct = {s: float(a0.loc[s, "eps_mean_pct"]) for s in ("left", "right")}

    from calib.calibrate import CalibrationSpec, calibrate, to_calibration
    from calib.report import print_fit
    from pipeline.calibration import write_calibration
    from pipeline.errors import FitError

    evaluations, calibrations, skipped = {}, {}, {}
    written = []
    for objective, label in (
        ("mocap", "mocap strides and the mocap clock"),
        ("endpoint", "the equal-endpoint constraint (left device anchored)"),
    ):
        _say(
            f"3{'ab'[objective == 'endpoint']}. calibrate on the fitting trials "
            f"({', '.join(fit_names)}) with {label}"
        )
        print(f"   {objective}: {WHY[objective]}", flush=True)
        t_fit = time.perf_counter()
        try:
            with _Heartbeat("fitting (the twin compiles first)"):
                cal = calibrate(
                    fit,
                    CalibrationSpec({objective: 1.0}, base=base),
                    progress=lambda line, t=t_fit: print(
                        f"   [{time.perf_counter() - t:.0f} s] {line}", flush=True
                    ),
                )
        except FitError as exc:
            # an honest outcome, not a failure of the demo: say why no file is written
            print(f"   no {objective} calibration from these trials: {exc}")
            skipped[objective] = str(exc)
            continue
        print(f"   fitted in {time.perf_counter() - t_fit:.0f} s")
        print_fit(cal)
        calibration = to_calibration(cal, {"study": str(manifest), "trials": fit_names})
        for line in _corrections(calibration, sim.truth, bias_pct):
            print(line)
        path = out / f"calibration_{objective}.json"
        write_calibration(calibration, path, force=True)
        written.append(path)
        print(f"   wrote {path}")
        calibrations[objective] = calibration
        evaluations[objective] = evaluate_study(test, calibration=calibration, base=base)
        table(evaluations[objective], f"test trials after the {objective} calibration")

    _say("4. before and after, on the same strides")
    written += _before_after(out, ev0, evaluations, calibrations, test_names, skipped)
    print("   files:")
    for path in written:
        print(f"     {path}")
    _say(f"done in {time.perf_counter() - t0:.0f} s; everything is under {out}/")
    return 0


def _undetermined(calibration, side: str) -> list[str]:
    """The wearer values of ``side`` that the fit did not determine, as the file holds
    them (at their priors: the mount's defaults)."""
    out = []
    for subject, legs in calibration.wearers.items():
        for name, v in legs.get(side, {}).items():
            if v.se is None:
                out.append(f"{subject} {side} {name} {v.value:.3g} ({v.reason})")
    return out


def _why_not_included(ev, side: str) -> str:
    """Why strides of one leg are not included: not captured in full, or by flag."""
    leg = ev.strides[ev.strides["side"] == side]
    s = leg[~leg["included"].astype(bool)]
    parts = [f"{len(leg)} strides, {len(leg) - len(s)} included; left out:"]
    n_out = int((~s["captured"].astype(bool)).sum())
    if n_out:
        parts.append(f"{n_out} not captured in full by the mocap")
    flags = s[s["captured"].astype(bool)]["stride_flags"].fillna("")
    counts: dict[str, int] = {}
    for f in flags:
        for name in filter(None, f.split(";")):
            counts[name] = counts.get(name, 0) + 1
    parts += [f"{n} flagged {name}" for name, n in sorted(counts.items())]
    if len(parts) == 1:
        parts.append("none")
    return parts[0] + " " + ", ".join(parts[1:])


def _before_after(out, ev0, evaluations, calibrations, test_names, skipped=None) -> list:
    """The agreement on the strides every evaluation includes: printed, with each
    calibration's effect in one line; written as a table, a figure and a report."""
    from calib.calibrate.holdout import judge, stride_stats
    from pipeline._atomic import atomic_path, write_text_atomic
    from pipeline.agreement.compare import PAIR_TOLERANCE_S, before_after_table
    from pipeline.agreement.figures import plot_before_after
    from pipeline.plots import save

    table, common = before_after_table(ev0.strides, {k: v.strides for k, v in evaluations.items()})
    shown = table.rename(columns={"calibration": "calibrated with"})
    text = shown.to_string(index=False, float_format=lambda v: f"{v:.1f}")
    print("   " + text.replace("\n", "\n   "))
    n_common = len(common)
    counts = ", ".join(
        f"{name} {int(table[(table.calibration == name) & (table.side == 'both')].n_included.iloc[0])}"
        for name in ("none", *evaluations)
    )
    same = (
        f"   {n_common} strides compared in every row: those included by every evaluation,"
        f" paired by their contacts on the mocap clock (within {PAIR_TOLERANCE_S} s). Included"
        f" in all: {counts}."
    )
    print(same)
    if any(int(n) != n_common for n in table[table.side == "both"].n_included):
        print(
            "   The counts differ because a calibration changes the stance thresholds and the"
            " rate, and with them where strides are cut. Strides of each leg left out:"
        )
        for name, ev in (("none", ev0), *evaluations.items()):
            for side in ("left", "right"):
                print(f"     {name:>9s} {side:5s}: {_why_not_included(ev, side)}")
    effects = {}
    for objective in evaluations:
        effects[objective] = _effects(table, objective)
        # worse by the held-out check's rule (calibrate's): beyond the strides' noise
        verdicts = {}
        for s in ("left", "right"):
            sel = common[common["side"] == s]
            ref = sel["ref_length_m"].to_numpy()
            verdicts[s] = judge(
                stride_stats(sel["imu_none_m"].to_numpy(), ref),
                stride_stats(sel[f"imu_{objective}_m"].to_numpy(), ref),
            )
        worse = [s for s in ("left", "right") if verdicts[s][0] == "worse"]
        print(f"   {objective}: {effects[objective]}")
        noisy = [
            s for s in ("left", "right") if verdicts[s][0] == "ok" and _grew(table, objective, s)
        ]
        if noisy:
            note = (
                f"on the {' and '.join(noisy)} leg the change is within the noise of these"
                " strides (calibrate's held-out rule: worse is a |mean| or RMS error grown by"
                " more than twice its standard error and 0.5 % of stride), so these test"
                " trials cannot tell whether the calibration helps there"
            )
            effects[objective] += f". {note[0].upper()}{note[1:]}"
            print(f"   {objective}: {note}")
        if worse:
            worse = [f"{s} ({verdicts[s][1]})" for s in worse]
            held = [u for s in worse for u in _undetermined(calibrations[objective], s.split()[0])]
            if objective == "endpoint":
                why = WHY[objective]
            elif held:
                why = (
                    "the fitting trials did not determine some values, which the file keeps at"
                    " their priors (the mount's defaults): " + "; ".join(held)
                )
            else:
                why = (
                    "values fitted on two trials need not carry to others (see the notes"
                    " above: a threshold at an edge of the cost)"
                )
            effects[objective] += f". It worsens the {' and '.join(worse)} leg here: {why}"
            print(f"   {objective} worsens the {' and '.join(worse)} leg's agreement here: {why}")
    for objective, reason in (skipped or {}).items():
        effects[objective] = f"no calibration written: {reason}"
    paths = [out / "agreement_before_after.csv", out / "strides_before_after.csv"]
    with atomic_path(paths[0]) as tmp:
        table.to_csv(tmp, index=False)
    with atomic_path(paths[1]) as tmp:
        common.to_csv(tmp, index=False)
    fig_path = out / "agreement_before_after.png"
    save(plot_before_after(table, common, list(evaluations), test_names), fig_path)
    paths.append(fig_path)
    report = out / "report.md"
    write_text_atomic(report, _report(table, same.strip(), effects, test_names))
    paths.append(report)
    return paths


def _grew(table, objective: str, side: str) -> bool:
    """Whether ``objective``'s |bias| or RMS error (bias and SD together) on ``side`` is
    larger than uncalibrated (a bias removed at the cost of a slightly wider SD is not)."""
    rows = table.set_index(["calibration", "side"])
    a, b = rows.loc[(objective, side)], rows.loc[("none", side)]

    def rms(r) -> float:
        return float(np.hypot(r["eps_mean_mm"], r["eps_sd_mm"]))

    return bool(abs(a["eps_mean_mm"]) > abs(b["eps_mean_mm"]) or rms(a) > rms(b))


def _report(table, same: str, effects: dict, test_names) -> str:
    lines = [
        "# gaitcal demo: calibration before and after",
        "",
        f"Test trials {', '.join(test_names)} (not used by the fits); eps = IMU minus mocap,"
        " horizontal stride length. Columns as in docs/columns.md (agreement).",
        "",
        "| calibrated with | side | n | bias (mm) | bias (%) | SD (mm) | SD (%) | limits (mm) | included |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in table.itertuples(index=False):
        lines.append(
            f"| {r.calibration} | {r.side} | {r.n} | {r.eps_mean_mm:+.1f} | {r.eps_mean_pct:+.2f} |"
            f" {r.eps_sd_mm:.1f} | {r.eps_sd_pct:.2f} | {r.loa_low_mm:+.1f} to {r.loa_high_mm:+.1f} |"
            f" {r.n_included} |"
        )
    lines += ["", same, ""]
    for objective, effect in effects.items():
        lines.append(f"- **{objective}** ({WHY[objective]}): {effect}.")
    lines += [
        "",
        "Files: `agreement_before_after.csv` (this table), `strides_before_after.csv` (the",
        "strides compared, one row each), `agreement_before_after.png` (per leg: mean and SD",
        "of the error for each calibration; Bland-Altman before and after the mocap fit),",
        "`calibration_*.json` (the calibration files), `study/` (the simulated study).",
        "",
    ]
    return "\n".join(lines)
