"""Why the foot reads short on pyshoe-vicon: the foot's own travel inside the runtime's
zero-velocity periods, and what shortening those periods does on every real foot
recording.

    python experiments/foot_stance_motion.py [--data ../shared/data] [--trim-ms 0,10,20,30,50]

Part 1, pyshoe-vicon with the foot's defaults, per stride with a length (flagged or not,
as ``real_recordings.py`` pools them):

``ref``
    the reference of ``real_recordings.py`` (Vicon ``FOOT`` between annotated stance ends);
``vicon``
    the Vicon ``FOOT``'s horizontal distance between the runtime's own stride points
    (``i_length_start``, ``i_length_end``): the same samples the IMU's length is read at;
``in_stance``
    the Vicon's travel along the stride (its horizontal increments projected on the
    stride's direction) over the stride's samples that the runtime holds at zero
    velocity: what a zero-velocity update cannot see. The Vicon is read 2 rows later
    (it lags the IMU by 1 to 3 rows, ../shared/data/README.md); increments across a gap
    are left out.

IMU minus ``vicon`` splits into ``-in_stance`` and the rest, the error over the moving
samples (the swing and the drift removal's assumption that the foot is still at both of
its ends).

Part 2: every interior zero-velocity run of the integration shortened by ``t`` ms at each
end (at least 30 ms of it kept; the opening and closing rests untouched), orientation and
everything else unchanged, on every foot recording with a reference: pyshoe-vicon (all
strides), the neura sample's feet (straight strides) and the x-io loop (final
displacement). It is a probe (the runtime has no such option), run through
:func:`trimmed_zupt`.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from experiments._sibling import sibling  # noqa: E402
from pipeline import process as _process  # noqa: E402
from pipeline.io import read_mocap  # noqa: E402
from pipeline.stance import runs  # noqa: E402
from pipeline.study import process_trial  # noqa: E402
from pipeline.types import Trial  # noqa: E402

RR = sibling("real_recordings")
DEFAULT_DATA = RR.DEFAULT_DATA
VICON_LAG_ROWS = 2
MIN_KEEP_S = 0.03


def trim_runs(stance: np.ndarray, trim: int, keep: int) -> np.ndarray:
    """``stance`` with every run that neither starts nor ends the recording shortened by
    ``trim`` samples at each end; a run too short for that keeps its middle ``keep``
    samples (all of it when shorter)."""
    out = np.zeros_like(stance, dtype=bool)
    n = stance.size
    for s, e in runs(stance):
        if s == 0 or e == n or trim <= 0:
            out[s:e] = True
            continue
        if e - s - 2 * trim >= keep:
            out[s + trim : e - trim] = True
        else:
            k = min(keep, e - s)
            a = s + (e - s - k) // 2
            out[a : a + k] = True
    return out


@contextlib.contextmanager
def trimmed_zupt(trim_s: float):
    """The runtime with its integration's zero-velocity runs trimmed (:func:`trim_runs`)."""
    original = _process.integrate

    def integrate(acc_earth, stance, fs_hz, **kw):
        st = trim_runs(stance, int(round(trim_s * fs_hz)), int(round(MIN_KEEP_S * fs_hz)))
        return original(acc_earth, st, fs_hz, **kw)

    _process.integrate = integrate
    try:
        yield
    finally:
        _process.integrate = original


def pyshoe_cases(data: Path) -> list:
    cases, _ = RR.load_cases(data, log=lambda *a: None)
    return [c for c in cases if c.dataset == "pyshoe-vicon"]


def stance_travel(case, data: Path) -> pd.DataFrame:
    """Part 1 for one pyshoe walk: one row per IMU stride with a length and a reference."""
    rec = case.rec
    trial = Trial(subject="pyshoe", trial=case.name, **{rec.side: rec})
    res = process_trial(trial, base=RR.default_params("foot")).legs[rec.side].result
    st = res.strides
    foot = read_mocap(data / "pyshoe-vicon" / f"{case.name}_vicon.csv", fs_hz=200.0).marker("FOOT")
    rows = RR._rows(rec, np.arange(rec.n_samples)).astype(np.int64)
    v = foot[np.clip(rows + VICON_LAG_ROWS, 0, foot.shape[0] - 1), :2]
    dv = np.vstack([np.zeros((1, 2)), np.diff(v, axis=0)])
    j = RR.match(RR._rows(rec, st.i_start), RR._rows(rec, st.i_end), case.ref)
    out = []
    for k in np.flatnonzero(j >= 0):
        a, b = int(st.i_length_start[k]), int(st.i_length_end[k])
        if not (np.isfinite(st.length_horizontal_m[k]) and np.isfinite(v[[a, b]]).all()):
            continue
        d = v[b] - v[a]
        u = d / np.linalg.norm(d)
        inc = dv[a + 1 : b + 1]
        ok = np.isfinite(inc).all(axis=1) & res.stance[a + 1 : b + 1]
        out.append(
            {
                "walk": case.name,
                "imu_m": float(st.length_horizontal_m[k]),
                "ref_m": float(case.ref.length_m[j[k]]),
                "vicon_m": float(np.linalg.norm(d)),
                "in_stance_m": float((inc[ok] @ u).sum()),
                "flags": st.flags[k],
            }
        )
    return pd.DataFrame(out)


def part1(data: Path, walks: int | None = None) -> pd.DataFrame:
    cases = pyshoe_cases(data)[:walks]
    return pd.concat([stance_travel(c, data) for c in cases], ignore_index=True)


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    d = df.assign(
        imu_minus_vicon_mm=1e3 * (df.imu_m - df.vicon_m),
        in_stance_mm=1e3 * df.in_stance_m,
        imu_minus_vicon_pct=100 * (df.imu_m / df.vicon_m - 1),
        vicon_minus_ref_pct=100 * (df.vicon_m / df.ref_m - 1),
    )
    d["moving_mm"] = d.imu_minus_vicon_mm + d.in_stance_mm
    cols = [
        "imu_minus_vicon_pct",
        "vicon_minus_ref_pct",
        "imu_minus_vicon_mm",
        "in_stance_mm",
        "moving_mm",
    ]
    per = d.groupby("walk")[cols].mean()
    per.insert(0, "n", d.groupby("walk").size())
    per.loc["ALL (mean)"] = [len(d), *d[cols].mean()]
    per.loc["ALL (median)"] = [len(d), *d[cols].median()]
    return per


def part2(data: Path, trims_ms: list[float]) -> pd.DataFrame:
    args = argparse.Namespace(
        data=str(data), neura="raw", variants=False, no_gaitmap=True, peers_python=""
    )
    out = []
    for t in trims_ms:
        with trimmed_zupt(t / 1e3):
            table, _, _, _ = RR.build(args, log=lambda *a: None)
        rt = table[(table.method == RR.RUNTIME_DEFAULT) & (table.mount == "foot")]
        row = {"trim_ms": t}
        for name, ds in (
            ("pyshoe %", "pyshoe-vicon"),
            ("neura feet straight %", "neura-sparse-sample (foot) straight"),
        ):
            r = rt[(rt.dataset == ds) & (rt.recording == "ALL")]
            row[name] = (
                f"{r.mean_pct.iloc[0]:+.2f} +- {r.sd_pct.iloc[0]:.2f}" if len(r) else "absent"
            )
        loop = rt[rt.dataset == "xio-short-walk"]
        row["x-io loop mm"] = f"{loop.loop_mm.iloc[0]:.0f}" if len(loop) else "absent"
        out.append(row)
    return pd.DataFrame(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="the shared data folder")
    ap.add_argument("--trim-ms", default="0,10,20,30,50", help="part 2's trims, ms")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not (data / "pyshoe-vicon" / "manifest.csv").exists():
        print(
            f"foot_stance_motion: {data / 'pyshoe-vicon'} not found; pass --data", file=sys.stderr
        )
        return 2
    per = summarise(part1(data))
    pd.set_option("display.width", 200)
    print("1. pyshoe-vicon, foot defaults: IMU against the Vicon at the runtime's own stride")
    print("   points, and the Vicon's travel inside the runtime's zero-velocity samples")
    print(per.to_string(float_format=lambda v: f"{v:.2f}"))
    a = per.loc["ALL (mean)"]
    print(
        f"   the IMU reads {a.imu_minus_vicon_mm:+.1f} mm against the Vicon at the same samples"
        f" ({a.imu_minus_vicon_pct:+.2f} %; the reference's own definition adds"
        f" {a.vicon_minus_ref_pct:+.2f} %): {-a.in_stance_mm:+.1f} mm of it the foot's travel"
        f" while held at zero velocity, {a.moving_mm:+.1f} mm over the moving samples"
    )
    print()
    trims = [float(t) for t in args.trim_ms.split(",") if t.strip()]
    print("2. every interior zero-velocity run trimmed at both ends (a probe):")
    print(part2(data, trims).to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
