"""How real does the simulator look? Its statistics beside every real recording's.

For the simulated shank and foot (preset ``paper`` by default: the healthy H01 and the
hemiparetic S01, each leg; the median over its trials) and for every real recording in
``../shared/data`` of the same mount (shank: ``neura-sparse-sample`` ``LowLeg`` and
``LowLeg2``; foot: ``pyshoe-vicon``, ``gaitmap-healthy``, ``gaitmap-ms``,
``xio-gait-tracking``, ``ximu``, the ``neura`` feet; read by
``experiments/real_recordings.py``'s loaders; the strides the runtime flags ``turn`` left
out, since the simulator walks straight), the statistics of
:mod:`pipeline.sim.realism`, and pass or fail against the range the real recordings of
that mount span. The stream defects are a device's, not a mount's: their range is over
every real recording::

    python experiments/realism.py [--preset paper|cohort] [--seed 0] [--subjects N]
        [--data ../shared/data] [--out realism.csv]

Then the shank again for a simulated wearer who walks the real shank walker's own gait
(stride length and time from its Vicon reference; the preset's healthy wearer and devices
otherwise), since the one real shank walker is slower than the preset's.

Exit status 0 whatever passes (it is a report); the table says which statistics fail.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from experiments._sibling import sibling  # noqa: E402
from pipeline.sim import simulate_study  # noqa: E402
from pipeline.sim.realism import STATISTICS, RealRange, leg_statistics, real_ranges  # noqa: E402

#: Statistics whose real range is taken over every recording, whatever its mount.
DEVICE_STATISTICS = ("defects_per_10k",)


def real_statistics(data: Path) -> tuple[pd.DataFrame, list[str]]:
    """One row per real leg recording: ``mount``, ``recording`` and the statistics."""
    R = sibling("real_recordings", "real_recordings_harness")
    cases, missing = R.load_cases(data, neura="raw", log=lambda *a: None)
    rows = []
    for c in cases:
        rec = c.rec
        if c.window_s is not None:  # the span the recording's own script used
            fs = rec.fs_nominal_hz
            a, b = (int(t * fs) for t in c.window_s)
            rec = replace(
                rec,
                acc_m_s2=rec.acc_m_s2[a:b],
                gyr_rad_s=rec.gyr_rad_s[a:b],
                time_s=None,
                row_index=None,
            )
        turning, n_turning = turning_samples(rec, c.mount)
        rows.append(
            {
                "mount": c.mount,
                "recording": c.key,
                **leg_statistics(rec, exclude=turning),
                "turning_strides": n_turning,
            }
        )
    return pd.DataFrame(rows), missing


def turning_samples(rec, mount: str) -> tuple[np.ndarray, int]:
    """The samples of the strides the runtime flags ``turn`` (its heading changed by more
    than 30 degrees; the mount's defaults), and how many strides those are: the simulator
    walks straight, so a real recording's turns are left out of its statistics."""
    from pipeline.errors import InputError
    from pipeline.mounts import mount_params
    from pipeline.process import process_leg

    out = np.zeros(rec.acc_m_s2.shape[0], dtype=bool)
    try:
        res = process_leg(rec.acc_m_s2, rec.gyr_rad_s, rec.fs_nominal_hz, mount_params(mount))
    except InputError:
        return out, 0
    st = res.strides
    n = 0
    for a, b, flags in zip(st.i_start, st.i_end, st.flags, strict=True):
        if "turn" in str(flags).split(";"):
            out[int(a) : int(b)] = True
            n += 1
    return out, n


def _median_over_trials(trials, mount: str) -> pd.DataFrame:
    """One row per subject and leg of simulated ``trials``: the median of each statistic."""
    rows = [
        {
            "mount": mount,
            "subject": trial.subject,
            "side": side,
            **leg_statistics(trial.leg(side), trial.leg(side).fs_nominal_hz),
        }
        for trial in trials
        for side in ("left", "right")
    ]
    df = pd.DataFrame(rows)
    return df.groupby(["mount", "subject", "side"], as_index=False)[list(STATISTICS)].median()


def sim_statistics(preset: str, seed: int, n_subjects: int | None) -> pd.DataFrame:
    """One row per simulated mount, subject and leg: the median over its trials."""
    parts = []
    for mount in ("shank", "foot"):
        sim = simulate_study(preset, seed=seed, mount=mount, n_subjects=n_subjects)
        parts.append(_median_over_trials([st.trial for st in sim.trials], mount))
    df = pd.concat(parts).sort_values(["mount", "subject", "side"])
    return df.reset_index(drop=True)


#: The simulated wearer who walks the real shank walker's gait (:func:`matched_statistics`).
MATCHED = "M01"


def matched_statistics(data: Path, seed: int, n_trials: int = 6) -> tuple[pd.DataFrame, str]:
    """The paper preset's healthy wearer and devices, shank bracelets, walking the gait of
    the real shank recording (``neura-sparse-sample``: its stride length and time from the
    Vicon reference, :mod:`experiments.shank_kinematics`): one row per leg, the median
    over ``n_trials`` walks, and a line that says the gait. So that the shank's
    statistics are compared at one speed: the real walker is slower than the preset's."""
    from pipeline.sim import simulate_trial
    from pipeline.sim.params import TrialConfig
    from pipeline.sim.presets import paper_devices

    K = sibling("shank_kinematics")
    stride_m, stride_s, _ = K.real_gait(K.real_legs(data))
    subject = replace(K.matched_subject(stride_m, stride_s), subject=MATCHED)
    devices = paper_devices()
    trials = [
        simulate_trial(
            subject,
            devices,
            TrialConfig(
                trial=f"T{k + 1:02d}", mount="shank", leading_side="right" if k % 2 == 0 else "left"
            ),
            rng,
        ).trial
        for k, rng in enumerate(np.random.default_rng(seed).spawn(n_trials))
    ]
    gait = f"{MATCHED}: {stride_m:.2f} m strides at {stride_s:.2f} s"
    return _median_over_trials(trials, "shank"), gait


def ranges_by_mount(real: pd.DataFrame) -> dict[str, dict[str, RealRange]]:
    """Per mount, per statistic, the real range (device statistics over every recording)."""
    every = real_ranges(real.to_dict("records"))
    out = {}
    for mount, part in real.groupby("mount"):
        r = real_ranges(part.to_dict("records"))
        for key in DEVICE_STATISTICS:
            if key in every:
                r[key] = every[key]
        out[str(mount)] = r
    return out


def verdict_table(sim: pd.DataFrame, ranges: dict[str, dict[str, RealRange]]) -> pd.DataFrame:
    """Long table: one row per simulated leg and statistic, its real range, ``ok`` inside it."""
    rows = []
    for rec in sim.to_dict("records"):
        for key in STATISTICS:
            rr = ranges.get(rec["mount"], {}).get(key)
            v = float(rec[key])
            rows.append(
                {
                    "mount": rec["mount"],
                    "subject": rec["subject"],
                    "side": rec["side"],
                    "statistic": key,
                    "sim": v,
                    "real_low": np.nan if rr is None else rr.low,
                    "real_high": np.nan if rr is None else rr.high,
                    "n_real": 0 if rr is None else rr.n,
                    "ok": rr is not None and rr.contains(v),
                }
            )
    return pd.DataFrame(rows)


def format_report(real: pd.DataFrame | None, table: pd.DataFrame) -> str:
    lines = [] if real is None else ["Real recordings:", real.round(3).to_string(index=False), ""]
    for mount, part in table.groupby("mount", sort=False):
        lines.append(f"Simulated {mount} against the real {mount} range:")
        wide = []
        for key, g in part.groupby("statistic", sort=False):
            row = {
                "statistic": f"{key} ({STATISTICS[key][0]})",
                "real": f"{g.real_low.iloc[0]:.3g}-{g.real_high.iloc[0]:.3g} (n={g.n_real.iloc[0]})",
            }
            for r in g.itertuples():
                row[f"{r.subject} {r.side[0]}"] = f"{r.sim:.3g} {'ok' if r.ok else 'FAIL'}"
            wide.append(row)
        lines.append(pd.DataFrame(wide).to_string(index=False))
        n_fail = int((~part["ok"]).sum())
        lines.append(f"  {len(part) - n_fail} of {len(part)} inside the real range")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper", choices=("paper", "cohort"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--subjects", type=int, default=None)
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    real, missing = real_statistics(args.data)
    for m in missing:
        print(f"missing: {m}")
    if real.empty:
        print("no real recordings: nothing to compare with")
        return 0
    sim = sim_statistics(args.preset, args.seed, args.subjects)
    ranges = ranges_by_mount(real)
    table = verdict_table(sim, ranges)
    print(format_report(real, table))
    if (real["mount"] == "shank").any():
        matched, gait = matched_statistics(args.data, args.seed)
        m_table = verdict_table(matched, ranges)
        print(f"At the real shank walker's gait ({gait}), the preset's healthy wearer otherwise:")
        print(format_report(None, m_table))
        table = pd.concat([table, m_table], ignore_index=True)
    if args.out is not None:
        table.to_csv(args.out, index=False)
        real.to_csv(args.out.with_name(args.out.stem + "_real.csv"), index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
