"""Why the x-io short walk's loop closes at 159 mm with the runtime and at 99 mm with
x-io's script: the attitude filter and the gyroscope bias, one at a time.

    python experiments/xio_loop_attitude.py [--data ../shared/data]

The loop's error is nearly all vertical (the walk climbs about 1 cm per stride), the sign
of a tilt that the stride's forward acceleration leaks into the vertical. The runtime's
filter corrects the tilt in stance only (``kp_stance`` 0.5, ``kp_motion`` 0) with the
gyroscope bias of every still sample; x-io's script runs imufusion's AHRS (gain 0.5 all
the time, the accelerometer ignored while it points more than 10 degrees from the
estimated vertical) with imufusion's on-line bias. Each variant below swaps one of those
into the runtime (its stance, contacts, integration and drift removal unchanged) and is
run on every foot and shank recording of ``real_recordings.py`` (the shanks through the
same swapped filter), so that a variant that closes the loop is also seen on the strides
with a reference:

``runtime``
    the defaults;
``bias: first rest``
    the bias of the first still run only (the x-io walk's opening rest), not of every
    still sample (its closing rests' bias differs by up to 0.4 deg/s);
``bias: between rests``
    the bias interpolated in time between the still runs' own biases;
``gated kp K``
    the runtime's filter also corrected in motion, with gain ``K``, at the samples whose
    accelerometer points within 10 degrees of its estimated vertical (imufusion's
    acceleration rejection), :func:`gated_mahony`;
``imufusion, runtime bias``
    imufusion's AHRS (as x-io's script sets it) on the rate less the runtime's bias;
``imufusion``
    imufusion's AHRS with its own on-line bias: x-io's script's attitude;
``A + B``
    both.

Beside the strides, two checks that need no reference (:func:`reference_free`): the
pyshoe walks' loop closures (summed) and the vertical drift of the level foot walks
without a stride reference (gaitmap's healthy walk, the x-IMU straight line), so that a
variant that closes the x-io loop is also seen on walks that nobody tuned to.

It is a probe: no variant is an option of the runtime.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

import numba
import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from experiments._sibling import sibling  # noqa: E402
from pipeline import orientation as _orientation  # noqa: E402
from pipeline import process as _process  # noqa: E402
from pipeline.constants import STANDARD_GRAVITY_M_S2  # noqa: E402
from pipeline.io import read_imu  # noqa: E402
from pipeline.orientation import _mahony_step  # noqa: E402
from pipeline.stance import runs  # noqa: E402
from pipeline.study import process_trial  # noqa: E402
from pipeline.types import Trial  # noqa: E402

RR = sibling("real_recordings")
DEFAULT_DATA = RR.DEFAULT_DATA
REJECTION_DEG = 10.0
_GYRO_BIAS = _orientation.gyro_bias  # the runtime's, kept while a variant swaps it


@numba.njit(cache=True)
def _gated_run(gyr, acc, stance, dt, kp_stance, kp_motion, cos_max, q0):
    n = gyr.shape[0]
    out = np.empty((n, 4))
    w, x, y, z = q0[0], q0[1], q0[2], q0[3]
    for t in range(n):
        kp = kp_stance
        if not stance[t]:
            ax, ay, az = acc[t, 0], acc[t, 1], acc[t, 2]
            an = np.sqrt(ax * ax + ay * ay + az * az)
            # earth "up" in the sensor frame, as _mahony_step computes it
            vx = 2.0 * (x * z - w * y)
            vy = 2.0 * (y * z + w * x)
            vz = w * w - x * x - y * y + z * z
            c = (ax * vx + ay * vy + az * vz) / an if an > 0.0 else -1.0
            kp = kp_motion if c >= cos_max else 0.0
        w, x, y, z = _mahony_step(
            w, x, y, z, gyr[t, 0], gyr[t, 1], gyr[t, 2], acc[t, 0], acc[t, 1], acc[t, 2], kp, dt
        )
        out[t, 0], out[t, 1], out[t, 2], out[t, 3] = w, x, y, z
    return out


def gated_mahony(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    stance: np.ndarray,
    q_init: np.ndarray,
    kp_stance: float,
    kp_motion: float,
    max_angle_deg: float = REJECTION_DEG,
) -> np.ndarray:
    """The runtime's Mahony filter (:func:`pipeline.orientation.mahony`, bias-corrected
    rate), corrected in motion too with ``kp_motion`` where the accelerometer points
    within ``max_angle_deg`` of the estimated vertical; ``(n, 4)``. With ``kp_motion`` 0,
    or with the gate always open (180 degrees), it is the runtime's filter."""
    gyr, acc, q0 = (
        np.ascontiguousarray(a, dtype=np.float64) for a in (gyr_rad_s, acc_m_s2, q_init)
    )
    cos_max = float(np.cos(np.radians(max_angle_deg)))
    st = np.ascontiguousarray(stance, dtype=np.bool_)
    return _gated_run(gyr, acc, st, 1.0 / fs_hz, float(kp_stance), float(kp_motion), cos_max, q0)


def imufusion_attitude(
    acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, fs_hz: float, online_bias: bool
) -> np.ndarray:
    """imufusion's AHRS as x-io's Gait-Tracking script sets it (NWU, gain 0.5, 10 degree
    acceleration rejection, 5 s timeout), ``(n, 4)`` scalar first; with its on-line bias
    (``imufusion.Bias``) when ``online_bias``."""
    bias, ahrs = RR.xio_ahrs(fs_hz)
    gyr = np.rad2deg(gyr_rad_s)
    acc = acc_m_s2 / STANDARD_GRAVITY_M_S2
    q = np.empty((acc.shape[0], 4))
    for k in range(acc.shape[0]):
        ahrs.update_no_magnetometer(bias.update(gyr[k]) if online_bias else gyr[k], acc[k])
        q[k] = np.asarray(ahrs.get_quaternion()).ravel()[:4]
    return q


def first_rest_bias(gyr_rad_s: np.ndarray, still: np.ndarray) -> np.ndarray:
    """The mean rate of the first still run (the runtime's bias where none is still)."""
    r = runs(still)
    if r.shape[0] == 0:
        return np.zeros(3)
    s, e = r[0]
    return gyr_rad_s[s:e].mean(axis=0)


def between_rests_bias(gyr_rad_s: np.ndarray, still: np.ndarray) -> np.ndarray:
    """``(n, 3)``: each still run's mean rate at its middle, linear in between, held
    before the first and after the last (the runtime's bias with fewer than two runs)."""
    r = runs(still)
    if r.shape[0] < 2:
        return _GYRO_BIAS(gyr_rad_s, still)
    t = (r[:, 0] + r[:, 1] - 1) / 2.0
    b = np.array([gyr_rad_s[s:e].mean(axis=0) for s, e in r])
    k = np.arange(gyr_rad_s.shape[0])
    return np.stack([np.interp(k, t, b[:, j]) for j in range(3)], axis=1)


VARIANTS = (
    "runtime",
    "bias: first rest",
    "bias: between rests",
    "gated kp 0.5",
    "gated kp 1",
    "imufusion, runtime bias",
    "imufusion",
    "bias: first rest + gated kp 0.5",
    "bias: first rest + gated kp 1",
)


@contextlib.contextmanager
def attitude(variant: str):
    """The runtime with its bias or attitude filter swapped (module docstring); ``A + B``
    swaps both."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
    if " + " in variant:
        with contextlib.ExitStack() as stack:
            for part in variant.split(" + "):
                stack.enter_context(attitude(part))
            yield
        return
    saved = (_process.estimate_orientation, _process.gyro_bias, _orientation.gyro_bias)
    original = _process.estimate_orientation
    if variant.startswith("bias"):
        fn = first_rest_bias if variant == "bias: first rest" else between_rests_bias
        _process.gyro_bias = _orientation.gyro_bias = fn
    elif variant != "runtime":

        def estimate(acc, gyr, fs, stance, **kw):
            q, info = original(acc, gyr, fs, stance, **kw)
            if kw.get("method", "mahony") != "mahony":
                return q, info
            if variant.startswith("gated"):
                kp = float(variant.split()[-1])
                gyr_c = gyr - info.gyr_bias_rad_s
                q = gated_mahony(acc, gyr_c, fs, stance, info.q_start, kw.get("kp_stance", 0.5), kp)
            elif variant == "imufusion":
                q = imufusion_attitude(acc, gyr, fs, online_bias=True)
            else:
                q = imufusion_attitude(acc, gyr - info.gyr_bias_rad_s, fs, online_bias=False)
            return q, info

        _process.estimate_orientation = estimate
    try:
        yield
    finally:
        _process.estimate_orientation, _process.gyro_bias, _orientation.gyro_bias = saved


def xio_loop_mm(data: Path) -> tuple[float, float, float]:
    """The x-io short walk's final displacement with the foot's defaults, mm: (3D,
    horizontal, vertical)."""
    rec = read_imu(data / "xio-gait-tracking" / "short_walk.csv", fs_nominal_hz=400.0)
    trial = Trial(subject="xio", trial="short_walk", **{rec.side: rec})
    pos = process_trial(trial, base=RR.default_params("foot")).legs[rec.side].result.position_m
    d = 1e3 * (pos[-1] - pos[0])
    return float(np.linalg.norm(d)), float(np.linalg.norm(d[:2])), float(d[2])


def _pooled(table: pd.DataFrame, dataset: str) -> str:
    r = table[
        (table.method == RR.RUNTIME_DEFAULT)
        & (table.dataset == dataset)
        & (table.recording == "ALL")
    ]
    return f"{r.mean_pct.iloc[0]:+.2f} +- {r.sd_pct.iloc[0]:.2f}" if len(r) else "absent"


def run(data: Path, variants=VARIANTS) -> pd.DataFrame:
    args = argparse.Namespace(
        data=str(data), neura="raw", variants=False, no_gaitmap=True, peers_python=""
    )
    out = []
    for v in variants:
        with attitude(v):
            total, horizontal, vertical = xio_loop_mm(data)
            table, _, _, _ = RR.build(args, log=lambda *a: None)
        out.append(
            {
                "variant": v,
                "x-io loop mm": round(total),
                "horizontal": round(horizontal),
                "vertical": round(vertical),
                "pyshoe %": _pooled(table, "pyshoe-vicon"),
                "neura feet straight %": _pooled(table, "neura-sparse-sample (foot) straight"),
                "neura shanks straight %": _pooled(table, "neura-sparse-sample (shank) straight"),
                **reference_free(table),
            }
        )
    return pd.DataFrame(out)


#: The foot recordings without a stride reference that are level walks (their vertical
#: drift should be 0): ``(dataset, recording)``.
LEVEL_WALKS = (("gaitmap-healthy", "left"), ("gaitmap-healthy", "right"), ("ximu", "straightLine"))


def reference_free(table: pd.DataFrame) -> dict:
    """Two checks that need no reference: the ten pyshoe walks' loop closures summed (each
    walk ends within 0.1 m of where it started) and the level walks' vertical drift
    (:data:`LEVEL_WALKS`, absolute values summed), mm."""
    rt = table[table.method == RR.RUNTIME_DEFAULT]
    loops = rt[(rt.dataset == "pyshoe-vicon") & (rt.recording != "ALL")].loop_mm
    level = [rt[(rt.dataset == d) & (rt.recording == r)].vdrift_mm for d, r in LEVEL_WALKS]
    drift = [abs(float(v.iloc[0])) for v in level if len(v)]
    return {
        "pyshoe loops mm": round(float(loops.sum())) if len(loops) else np.nan,
        "level drift mm": round(sum(drift)) if drift else np.nan,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="the shared data folder")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not (data / "xio-gait-tracking" / "short_walk.csv").exists():
        print(
            f"xio_loop_attitude: {data / 'xio-gait-tracking' / 'short_walk.csv'} not found;"
            " pass --data",
            file=sys.stderr,
        )
        return 2
    pd.set_option("display.width", 200)
    print(run(data).to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
