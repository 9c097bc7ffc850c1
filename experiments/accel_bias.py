"""Is the foot's short reading on pyshoe-vicon (and the x-io loop's climb) an accelerometer
bias? What a constant bias does to stride length, and the bias each recording's own
strides call for if the floor is level.

    python experiments/accel_bias.py [--data ../shared/data] [--inject 0.1]

A constant accelerometer bias ``b`` (sensor frame) is taken for gravity where the foot
rests: the attitude filter tilts the stance attitude by about ``b / g``. Through the swing
that tilt turns with the foot, so the removed gravity is wrong by an amount that grows with
the swing's duration, and the stride is misread, more so for a slow, short stride than for
a fast one (the shortfall on pyshoe grows as the walks slow down: README). On a level
floor the same tilt makes every stride climb by about its length times the tilt along it,
so a level walk says what bias it would take, with no reference.

Part 1, sensitivity: ``+-inject`` m/s^2 added to one sensor axis of every recording (the
runtime's defaults for its mount otherwise): the pyshoe pooled mean, its slowest and fastest
walks (by the median stride speed of the runtime's strides), the neura sample's straight foot and shank strides, the x-io loop closure.

Part 2, the level-floor bias: per recording on a level floor (the pyshoe loops, the neura
sample's feet and shanks, the x-io loop, the x-IMU straight walk), the bias on the two
sensor axes most horizontal at rest (the third one reads gravity: a bias there is a scale
of it) that makes the strides' climbs least in the least-squares sense
(:func:`level_bias`, finite differences through the runtime). A device's bias is the same on
every walk of that device and, subtracted, would flatten the climbs.

Part 3: the real-recordings table with each recording's level-floor bias subtracted
beside the runtime as it is.

It is a probe: the runtime subtracts no accelerometer bias. Measured on 2026-12-25 (README):
the pyshoe walks, one device, call for biases from -0.7 to +0.3 m/s^2, the climbs hardly
flatten, and subtracting them makes the stride errors worse: not a bias.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from experiments._sibling import sibling  # noqa: E402
from pipeline import study as _study  # noqa: E402
from pipeline.mounts import mount_params  # noqa: E402
from pipeline.process import process_leg, still_samples  # noqa: E402
from pipeline.study import process_trial  # noqa: E402
from pipeline.types import Trial  # noqa: E402

RR = sibling("real_recordings")
DEFAULT_DATA = RR.DEFAULT_DATA
#: The recordings on a level floor (part 2): dataset -> names (None: all of them).
LEVEL = {
    "pyshoe-vicon": None,
    "neura-sparse-sample": None,
    "xio-short-walk": None,
    "ximu": ("straightLine",),
}
#: Finite-difference step of the level fit (m/s^2) and its scale.
FIT_STEP_M_S2 = 1e-3
FIT_SCALE_M_S2 = 0.05


def horizontal_axes(acc_m_s2: np.ndarray, still: np.ndarray) -> tuple[int, int]:
    """The two sensor axes most horizontal at rest: all but the one gravity reads most
    (the mean specific force over ``still``, or over every sample when nothing is still)."""
    a = acc_m_s2[still] if still.any() else acc_m_s2
    up = int(np.argmax(np.abs(a.mean(axis=0))))
    ax = [k for k in range(3) if k != up]
    return ax[0], ax[1]


def _key(acc_m_s2: np.ndarray) -> str:
    head = np.ascontiguousarray(acc_m_s2[:200], dtype=np.float64)
    return f"{acc_m_s2.shape[0]}:{hashlib.sha1(head.tobytes()).hexdigest()}"


@contextlib.contextmanager
def biased(biases: dict[str, np.ndarray]):
    """The runtime (``pipeline.study``'s legs) with ``biases[_key(acc)]`` subtracted from a
    recording's accelerometer, keyed by the recording (:func:`_key`)."""
    original = _study.process_leg

    def leg(acc_m_s2, gyr_rad_s, fs_hz, params, **kw):
        b = biases.get(_key(acc_m_s2))
        if b is not None:
            acc_m_s2 = acc_m_s2 - b
        return original(acc_m_s2, gyr_rad_s, fs_hz, params, **kw)

    _study.process_leg = leg
    try:
        yield
    finally:
        _study.process_leg = original


def climbs_m(acc_m_s2, gyr_rad_s, fs_hz, mount: str, bias=None) -> np.ndarray:
    """Each stride's climb (m) from the runtime's defaults for ``mount``, the accelerometer
    less ``bias`` (sensor frame, m/s^2)."""
    acc = acc_m_s2 if bias is None else acc_m_s2 - np.asarray(bias)
    st = process_leg(acc, gyr_rad_s, fs_hz, mount_params(mount)).strides
    c = st.climb_m
    return c[np.isfinite(c)]


def level_bias(acc_m_s2, gyr_rad_s, fs_hz, mount: str) -> tuple[np.ndarray, np.ndarray]:
    """``(bias (3,), climbs before, climbs after)``: the bias on the two sensor axes most
    horizontal at rest (:func:`horizontal_axes`) that makes the runtime's strides climb
    least (least squares of the climbs, finite differences), the third axis left at 0."""
    still = still_samples(acc_m_s2, gyr_rad_s, fs_hz, mount_params(mount))
    ax = list(horizontal_axes(acc_m_s2, still))
    before = climbs_m(acc_m_s2, gyr_rad_s, fs_hz, mount)
    n = before.size

    def bias_of(x):
        b = np.zeros(3)
        b[ax] = x
        return b

    def resid(x):
        c = climbs_m(acc_m_s2, gyr_rad_s, fs_hz, mount, bias_of(x))
        out = np.zeros(n)
        out[: min(n, c.size)] = c[:n]  # a stride gained or lost keeps the length fixed
        return out

    sol = least_squares(
        resid, np.zeros(2), diff_step=FIT_STEP_M_S2 / FIT_SCALE_M_S2, x_scale=FIT_SCALE_M_S2
    )
    b = bias_of(sol.x)
    return b, before, climbs_m(acc_m_s2, gyr_rad_s, fs_hz, mount, b)


def _cases(data: Path) -> list:
    cases, _ = RR.load_cases(data, log=lambda *a: None)
    return cases


def _table(data: Path) -> pd.DataFrame:
    args = argparse.Namespace(
        data=str(data), neura="raw", variants=False, no_gaitmap=True, peers_python=""
    )
    table, _, _, _ = RR.build(args, log=lambda *a: None)
    rt = table[table.method == RR.RUNTIME_DEFAULT]
    return rt[["dataset", "recording", "mean_pct", "sd_pct", "loop_mm"]].reset_index(drop=True)


def _figures(t: pd.DataFrame, slowest: str, fastest: str) -> dict:
    def pct(ds, rec="ALL"):
        r = t[(t.dataset == ds) & (t.recording == rec)]
        return float(r.mean_pct.iloc[0]) if len(r) else np.nan

    loop = t[t.dataset == "xio-short-walk"]
    return {
        "pyshoe %": pct("pyshoe-vicon"),
        f"slowest {slowest[-8:]} %": pct("pyshoe-vicon", slowest),
        f"fastest {fastest[-8:]} %": pct("pyshoe-vicon", fastest),
        "neura feet straight %": pct("neura-sparse-sample (foot) straight"),
        "neura shanks straight %": pct("neura-sparse-sample (shank) straight"),
        "x-io loop mm": float(loop.loop_mm.iloc[0]) if len(loop) else np.nan,
    }


def pyshoe_speeds(data: Path) -> pd.Series:
    """Each pyshoe walk's median stride speed (m/s, the runtime's defaults), by walk."""
    out = {}
    for c in _cases(data):
        if c.dataset != "pyshoe-vicon":
            continue
        trial = Trial(subject="speed", trial=c.name, **{c.rec.side: c.rec})
        st = process_trial(trial, base=RR.default_params(c.mount)).legs[c.rec.side].result.strides
        out[c.name] = float(np.nanmedian(st.speed_m_s))
    return pd.Series(out).sort_values()


def part1(data: Path, inject: float) -> pd.DataFrame:
    cases = _cases(data)
    speeds = pyshoe_speeds(data)
    slowest, fastest = speeds.index[0], speeds.index[-1]
    rows = [{"bias": "none", **_figures(_table(data), slowest, fastest)}]
    for axis in range(3):
        for sign in (1.0, -1.0):
            b = np.zeros(3)
            b[axis] = -sign * inject  # subtracted by ``biased``: +inject added
            with biased({_key(c.rec.acc_m_s2): b for c in cases}):
                t = _table(data)
            rows.append(
                {"bias": f"{'xyz'[axis]} {sign * inject:+g}", **_figures(t, slowest, fastest)}
            )
    return pd.DataFrame(rows)


def part2(data: Path) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    rows, biases = [], {}
    for c in _cases(data):
        names = LEVEL.get(c.dataset, ())
        if names is not None and c.name not in names:
            continue
        trial = Trial(subject="level", trial=c.name, **{c.rec.side: c.rec})
        fs = process_trial(trial, base=RR.default_params(c.mount)).legs[c.rec.side].fs_hz
        b, before, after = level_bias(c.rec.acc_m_s2, c.rec.gyr_rad_s, fs, c.mount)
        biases[_key(c.rec.acc_m_s2)] = b
        rows.append(
            {
                "dataset": c.dataset,
                "recording": c.name,
                "mount": c.mount,
                "strides": before.size,
                "climb_mean_mm": 1e3 * before.mean(),
                "climb_rms_mm": 1e3 * np.sqrt(np.mean(before**2)),
                "bias_x": b[0],
                "bias_y": b[1],
                "bias_z": b[2],
                "climb_rms_after_mm": 1e3 * np.sqrt(np.mean(after**2)),
            }
        )
    return pd.DataFrame(rows), biases


def part3(data: Path, biases: dict[str, np.ndarray]) -> pd.DataFrame:
    base = _table(data)
    with biased(biases):
        new = _table(data)
    m = base.merge(new, on=["dataset", "recording"], suffixes=("", "_less_bias"))
    return m.dropna(how="all", subset=["mean_pct", "loop_mm"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="the shared data folder")
    ap.add_argument("--inject", type=float, default=0.1, help="part 1's bias, m/s^2")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not (data / "pyshoe-vicon" / "manifest.csv").exists():
        print(f"accel_bias: {data / 'pyshoe-vicon'} not found; pass --data", file=sys.stderr)
        return 2
    pd.set_option("display.width", 220)
    fmt = lambda v: f"{v:.2f}"  # noqa: E731
    print(f"1. a constant bias of +-{args.inject:g} m/s^2 on one sensor axis of every recording")
    print(part1(data, args.inject).to_string(index=False, float_format=fmt))
    print()
    print("2. the bias (m/s^2) that levels each level walk's strides, two horizontal axes")
    p2, biases = part2(data)
    print(p2.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print()
    print("3. the real-recordings table with each recording's level-floor bias subtracted")
    print(part3(data, biases).to_string(index=False, float_format=fmt))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
