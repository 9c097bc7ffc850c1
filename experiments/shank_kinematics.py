"""Why the simulated shank reads 3-5 g where real shanks read 2-2.5 g: the knee.

``experiments/realism.py`` finds the simulated shank's 99th percentile of ``|acc|``
2x the real one (``neura-sparse-sample``). The real walker is slower than the ``paper``
preset's healthy wearer, so this experiment compares like with like: the points of the
shank, from the ankle to the knee, in the Vicon joint centres of the real walker and in
the simulator, for a simulated healthy wearer walking at the real walker's own gait
(stride time and stride length measured from the Vicon reference) and for the preset's
H01. Both are sampled at 100 Hz and differenced the same way (a second difference), the
simulated points without the strap's oscillation (joint centres have none)::

    python experiments/shank_kinematics.py [--data ../shared/data] [--out shank_kinematics.csv]

It prints, per point (its height above the ankle as a share of the shank), the 99th
percentile of the point's acceleration over the walk and of its specific force, and the
shank's sagittal turning rate; and at toe off (a toe point's horizontal speed passing
0.5 m/s: the real toe marker, the simulated toe tip) the knee's and the ankle's vertical
velocity, the knee's speed and the shank's inclination. On a real leg the knee hangs from the hip by the thigh and
accelerates far less than the ankle; in the simulator the shank's pitch and the ankle's
path are designed apart, so the knee is thrown about as hard as the ankle. Exits 0 with a
message when the data folder is absent.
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
from pipeline.constants import STANDARD_GRAVITY_M_S2 as G  # noqa: E402
from pipeline.sim.gait import build_leg_model, plan_walk  # noqa: E402
from pipeline.sim.kinematics import evaluate_leg  # noqa: E402
from pipeline.sim.leg import foot_points  # noqa: E402
from pipeline.sim.params import SubjectParams, TrialConfig  # noqa: E402
from pipeline.sim.presets import paper_subjects  # noqa: E402

FS_HZ = 100.0
#: Points on the shank, as a share of the ankle-to-knee distance.
SHARES = (0.0, 0.25, 0.5, 0.75, 1.0)
NEURA = "neura-sparse-sample"
#: A toe marker faster than this (m/s, horizontal) has left the floor.
TOE_OFF_SPEED_M_S = 0.5


def _walk_rows(stance: np.ndarray) -> tuple[int, int, np.ndarray]:
    """First and last stance middle (rows) and every stance middle of one leg."""
    d = np.diff(np.r_[0, stance.astype(int), 0])
    on, off = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    mid = (on + off) // 2
    return int(mid[0]), int(mid[-1]), mid


def _stats(points: dict[float, np.ndarray], rows: slice) -> dict[str, float]:
    S = sibling("seed_on_real_shank")
    out = {}
    for share, p in points.items():
        a = S._second_difference(p, FS_HZ)[rows]
        f = a + np.array([0.0, 0.0, G])
        out[f"acc_p99_m_s2@{share:g}"] = float(np.percentile(np.linalg.norm(a, axis=1), 99))
        out[f"f_p99_g@{share:g}"] = float(np.percentile(np.linalg.norm(f, axis=1), 99) / G)
    axis = points[1.0] - points[0.0]
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    rate = np.degrees(np.linalg.norm(np.gradient(axis, 1.0 / FS_HZ, axis=0), axis=1))[rows]
    out["shank_rate_p99_dps"] = float(np.percentile(rate, 99))
    return out


def _at_toe_off(points: dict[float, np.ndarray], rows: np.ndarray) -> dict[str, float]:
    """Medians over the toe-offs at ``rows``: the knee's and the ankle's vertical
    velocity, the knee's horizontal speed and the shank's inclination."""
    knee_v = np.gradient(points[1.0], 1.0 / FS_HZ, axis=0)[rows]
    ankle_v = np.gradient(points[0.0], 1.0 / FS_HZ, axis=0)[rows]
    d = (points[1.0] - points[0.0])[rows]
    incl = np.degrees(np.arctan2(np.linalg.norm(d[:, :2], axis=1), d[:, 2]))
    return {
        "to_knee_vz_m_s": float(np.median(knee_v[:, 2])),
        "to_knee_speed_m_s": float(np.median(np.linalg.norm(knee_v[:, :2], axis=1))),
        "to_ankle_vz_m_s": float(np.median(ankle_v[:, 2])),
        "to_shank_incl_deg": float(np.median(incl)),
    }


def real_toe_offs(toe: np.ndarray, a: int, b: int) -> np.ndarray:
    """Rows in ``[a, b)`` where the toe marker's horizontal speed first exceeds
    :data:`TOE_OFF_SPEED_M_S` after a slower stretch (toe off, from the marker alone)."""
    speed = np.linalg.norm(np.gradient(toe[:, :2], 1.0 / FS_HZ, axis=0), axis=1)
    up = np.flatnonzero((speed[1:] > TOE_OFF_SPEED_M_S) & (speed[:-1] <= TOE_OFF_SPEED_M_S)) + 1
    return up[(up >= a) & (up < b)]


def real_legs(data: Path) -> list[dict]:
    """Per leg of the real walker: gait and the statistics of its shank points."""
    S = sibling("seed_on_real_shank")
    base = data / NEURA
    vicon = S._vicon(data)
    flags = pd.read_csv(base / "step-detect" / "S02-Trial-Walk-1-revStepDetect.csv")
    rows = []
    for side in ("left", "right"):
        s = side[0].upper()
        ankle, knee = S._joint(vicon, f"{s}TIO"), S._joint(vicon, f"{s}FEO")
        length = float(np.median(np.linalg.norm(knee - ankle, axis=1)))
        a, b, mid = _walk_rows(flags[f"step{s}"].to_numpy())
        strides = np.linalg.norm(np.diff(ankle[mid, :2], axis=0), axis=1)
        times = np.diff(mid) / FS_HZ
        full = strides > 0.8 * np.median(strides)  # not the half strides nor the turn
        points = {h: S.shank_point(vicon, side, h * length) for h in SHARES}
        toe_offs = real_toe_offs(S._joint(vicon, f"{s}TOE"), a, b)
        rows.append(
            {
                "source": f"real {NEURA} {side}",
                "stride_m": float(np.median(strides[full])),
                "stride_s": float(np.median(times[full])),
                "shank_m": length,
                **_stats(points, slice(a, b)),
                "n_toe_offs": int(toe_offs.size),
                **_at_toe_off(points, toe_offs),
            }
        )
    return rows


def sim_leg(subject: SubjectParams, shank_m: float, label: str, seed: int = 0) -> dict:
    """The statistics of a simulated leg's shank points (left leg, one 10 m walk)."""
    config = TrialConfig(trial="T01", mount="shank", walk_length_m=10.0)
    plan = plan_walk(subject, config, np.random.default_rng(seed))
    model = build_leg_model(plan, "left", subject, config)
    model = replace(model, wobble_acc_m_s2=np.zeros_like(model.wobble_acc_m_s2))
    lp = plan.legs["left"]
    t = np.arange(0.0, plan.t_end_s, 1.0 / FS_HZ)
    points = {}
    for h in SHARES:
        m = replace(model, sensor_offset_m=np.array([0.0, 0.0, h * shank_m]))
        points[h] = evaluate_leg(m, t).position_m
    # the walk: the second stance middle to the one before last (as for the real legs)
    mids = 0.5 * (lp.ic_s[:-1] + lp.to_s[1:])
    a, b = (int(round(x * FS_HZ)) for x in (mids[0], mids[-1]))
    # the toe tip (a point on the foot), for toe off by the real legs' rule
    tip = foot_points(subject.geometry)[2]
    toe = evaluate_leg(replace(model, mount="foot", sensor_offset_m=tip), t).position_m
    toe_offs = real_toe_offs(toe, a, b)
    return {
        "source": label,
        "stride_m": 2.0 * subject.left.step_length_m,
        "stride_s": subject.stride_time_s,
        "shank_m": shank_m,
        **_stats(points, slice(a, b)),
        "n_toe_offs": int(toe_offs.size),
        **_at_toe_off(points, toe_offs),
    }


def matched_subject(stride_m: float, stride_s: float) -> SubjectParams:
    """A healthy simulated wearer at the given gait (the preset's other values)."""
    healthy, _ = paper_subjects()
    return replace(
        healthy,
        subject="M01",
        stride_time_s=stride_s,
        left=replace(healthy.left, step_length_m=0.5 * stride_m),
        right=replace(healthy.right, step_length_m=0.5 * stride_m),
    )


def real_gait(real: list[dict]) -> tuple[float, float, float]:
    """The real walker's stride length (m), stride time (s) and shank length (m), the mean
    over its legs (rows of :func:`real_legs`)."""
    return tuple(float(np.mean([r[k] for r in real])) for k in ("stride_m", "stride_s", "shank_m"))


def table(data: Path) -> pd.DataFrame:
    real = real_legs(data)
    stride_m, stride_s, shank_m = real_gait(real)
    healthy, _ = paper_subjects()
    sim = [
        sim_leg(matched_subject(stride_m, stride_s), shank_m, "sim, the real walker's gait"),
        sim_leg(healthy, shank_m, "sim paper H01 (own gait)"),
    ]
    return pd.DataFrame(real + sim)


def _print(df: pd.DataFrame) -> None:
    show = df.set_index("source").T
    with pd.option_context("display.width", 200, "display.float_format", "{:.3g}".format):
        print(show.to_string())
    real = df[df.source.str.startswith("real")]
    matched = df[df.source.str.contains("real walker")].iloc[0]
    for share in (0.0, 1.0):
        key = f"acc_p99_m_s2@{share:g}"
        print(
            f"point at {share:g} of the shank (0 ankle, 1 knee): acceleration p99 "
            f"{matched[key]:.1f} m/s^2 simulated at the real walker's gait, "
            f"{real[key].min():.1f}-{real[key].max():.1f} m/s^2 real"
        )
    print(
        f"at toe off the real knee moves level (vertical {real.to_knee_vz_m_s.min():+.2f} to "
        f"{real.to_knee_vz_m_s.max():+.2f} m/s) while the ankle rises "
        f"({real.to_ankle_vz_m_s.min():+.2f} to {real.to_ankle_vz_m_s.max():+.2f} m/s); the "
        f"simulated knee drops at {matched.to_knee_vz_m_s:+.2f} m/s, its ankle rises at "
        f"{matched.to_ankle_vz_m_s:+.2f} m/s"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--out", type=Path, default=None, help="write the table as CSV")
    args = ap.parse_args(argv)
    if not (args.data / NEURA / "vicon" / "S02-Trial-Walk-1.csv").is_file():
        print(f"{args.data / NEURA} not found: nothing to compare (the real shank is needed)")
        return 0
    df = table(args.data)
    _print(df)
    if args.out is not None:
        df.to_csv(args.out, index=False)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
