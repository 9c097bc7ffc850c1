"""Stride lengths on every real recording with a reference in ../shared/data, beside the peers.

Runs the runtime (``pipeline``, through its Python API: :func:`pipeline.io.read_imu`,
:func:`pipeline.study.process_trial`) with the defaults a new user gets for each
recording's mount, and in the same run on the same strides the peers: x-io's gait-tracking
algorithm (imufusion AHRS, as in x-io's ``Gait-Tracking`` script) and gaitmap 2.6 (its
RTS-Kalman trajectory, and its default pipeline where the sensor is on the foot). Prints
one table and writes it as CSV (``--out``), with a second table of per-recording
diagnostics (``<out>_diagnostics.csv``)::

    python experiments/real_recordings.py [--out real_recordings.csv] [--variants]
        [--data ../shared/data] [--no-gaitmap] [--peers-python .venv-peers/bin/python]
        [--neura raw|cut|both]

Data sets and their references (computed from the reference data only, never from the
IMU's events; the README of ../shared/data describes each):

``pyshoe-vicon``
    10 foot walks, Vicon ``FOOT`` per IMU row. Reference stride: between two successive
    annotated stance ends; its length is the horizontal distance of ``FOOT`` (the median
    over the last 50 ms of each stance, over all of it where those are occluded) between
    them. For matching, each reference
    stride's ends are moved to the middle of its stance (at most 0.25 s from the swing),
    the stance starting at the first 100 ms after the previous stance end in which the
    Vicon foot speed (over 20 ms) stays under 0.15 m/s. Loop:
    the IMU's final displacement (3D), beside the Vicon's own.
``neura-sparse-sample``
    Xsens on both feet (``Foot``), shanks (``LowLeg``) and low shanks (``LowLeg2``). The
    runtime reads the whole MT Manager export (``--neura raw``, 25 s, standing before and
    after) or the toolbox's cut CSV (``cut``, the 9.55 s the reference covers). Reference
    stride: between the middles of successive stance periods of the reviewed flags
    (``stepL``/``stepR``), length = horizontal distance of that leg's ankle joint centre
    (``LTIO``/``RTIO``) at those middles: 7 left, 6 right.
``gaitmap-healthy``
    Hand-labelled stride borders, no lengths: stride count and segmentation (matched
    strides, mean |start offset|), and the vertical drift of a level walk.
``xio-short-walk``
    A closed loop: the final displacement (3D) is the error; x-io report 82 mm.
``ximu``
    No reference: the shape of ``straightLine`` (6 to 26 s, as the original script: lateral
    deviation from the straight line, vertical drift) and the climb of the stair walks.
``gaitmap-ms``
    No reference: plausibility (stride lengths, final displacement, vertical travel).

Matching: each IMU stride (from initial contact to initial contact) goes to the
reference stride it overlaps most in time, when the overlap is at least half the
shorter of the two; a reference stride takes one IMU stride (the one that overlaps it
most). An IMU stride left without one is counted as ``unmatched``, never dropped
silently. Statistics are over every matched stride with a reference length and an IMU
length (``no_stance`` and ``no_contact`` strides have none: ``n_no_length``), flagged or
not (``flag`` counts the flagged ones), and again over the ``valid`` ones: those without
a flag of :data:`INVALID_FLAGS`, which say the length itself is wrong (``turn`` is kept,
as most pyshoe strides turn; so are ``start``, ``end`` and ``pause``, real strides with a
reference); ``eps`` = IMU minus reference, horizontal stride length.

Peers on the same strides: the x-io algorithm's and the RTS-Kalman's trajectories are read
at the runtime's own stride points (``i_length_start``, ``i_length_end``: the same
samples, in the stances after the contacts by default), and get no length where the
runtime gives none, so their rows differ from the runtime's by the trajectory only. gaitmap's default pipeline finds its own strides (from
``min_vel`` to ``min_vel``); it is matched to the reference the same way and its row
says how many. gaitmap 2.6 needs numpy<2.1 and pandas<2.4, so it runs in its own
environment (the ``peers`` extra), by default ``.venv-peers``, through
``experiments/_gaitmap_peer.py``; when there is none its rows say why.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pipeline.constants import STANDARD_GRAVITY_M_S2  # noqa: E402
from pipeline.io import read_imu, read_mocap  # noqa: E402
from pipeline.mounts import mount_params  # noqa: E402
from pipeline.orientation import gyro_bias, initial_rest  # noqa: E402
from pipeline.params import LegParams  # noqa: E402
from pipeline.process import still_samples  # noqa: E402
from pipeline.stance import runs  # noqa: E402
from pipeline.study import process_trial  # noqa: E402
from pipeline.types import LegRecording, Trial  # noqa: E402

DEFAULT_DATA = Path(os.environ.get("GAITCAL_SHARED_DATA", ROOT.parent / "shared" / "data"))
DEFAULT_PEERS_PYTHON = ROOT / ".venv-peers" / "bin" / "python"

#: How good (issue 15): per data set, |mean| <= 1 % and SD <= 3 % of stride length.
GOAL_MEAN_PCT, GOAL_SD_PCT, GOAL_LOOP_MM = 1.0, 3.0, 82.0

RUNTIME_DEFAULT = "gaitcal default"
XIO = "x-io imufusion"
RTS = "gaitmap RTS-Kalman"
PIPE = "gaitmap pipeline"

NEURA_SEGMENTS = ("L_Foot", "R_Foot", "L_LowLeg", "R_LowLeg", "L_LowLeg2", "R_LowLeg2")
NEURA_FIRST_RAW_ROW = 1119
XIMU_WINDOWS = {
    "straightLine": (6.0, 26.0),
    "stairsAndCorridor": (5.0, 53.0),
    "spiralStairs": (4.0, 47.0),
}


# --------------------------------------------------------------------------- defaults


def default_params(mount: str) -> LegParams:
    """The settings a new user gets for ``mount``: ``gaitcal process`` with no options,
    the runtime's per-mount defaults (:func:`pipeline.mounts.mount_params`)."""
    return mount_params(mount)


def variant_params(mount: str) -> dict[str, LegParams]:
    base = default_params(mount)
    out = {}
    for zupt in ("plain", "pivot"):
        for ahrs in ("mahony", "vqf"):
            out[f"gaitcal {zupt}/{ahrs}"] = base.replace(zupt=zupt, ahrs=ahrs)
    return out


# --------------------------------------------------------------------------- references


@dataclass
class Reference:
    """Reference strides of one leg, in the leg file's 0-based data rows.

    ``start``/``end`` bound each stride for matching (middles of stance); ``length_m`` is
    its horizontal length (NaN where the reference cannot give one, as for stride
    borders without positions).
    """

    start: np.ndarray
    end: np.ndarray
    length_m: np.ndarray
    what: str
    #: the foot's change of heading over each stride (deg, from the toe-minus-ankle
    #: direction at its two ends), where the reference data give it
    turn_deg: np.ndarray | None = None
    #: the same strides measured at the toe marker instead (m): on a turning stride a
    #: point on the foot ahead of the ankle travels a different distance
    toe_length_m: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.start.size)


#: A stride's ends for matching sit at most this far (s) into its stances from the swing.
ANCHOR_S = 0.25


def _anchors(start: np.ndarray, end: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Matching bounds of the strides between successive stances ``[start, end]`` (rows,
    inclusive): the middle of each stance, but no more than :data:`ANCHOR_S` from the
    swing, so that a long stand at the start or end of a walk does not stretch the first
    or last stride over the IMU's neighbouring ones."""
    mid = (start + end) / 2.0
    h = ANCHOR_S * fs
    return np.maximum(mid, end - h)[:-1], np.minimum(mid, start + h)[1:]


def neura_reference(data: Path, side: str) -> Reference:
    """Strides between the middles of successive stance periods of the reviewed flags,
    length = horizontal distance of the ankle joint centre there (rows of the cut CSV)."""
    base = data / "neura-sparse-sample"
    flags = pd.read_csv(base / "step-detect" / "S02-Trial-Walk-1-revStepDetect.csv")
    vicon = pd.read_csv(base / "vicon" / "S02-Trial-Walk-1.csv", comment="/")
    col = {"left": "stepL", "right": "stepR"}[side]
    r = runs(flags[col].to_numpy().astype(bool))
    mid = (r[:, 0] + r[:, 1] - 1) / 2.0
    a0, a1 = _anchors(r[:, 0].astype(np.float64), r[:, 1] - 1.0, 100.0)
    key = {"left": "LTIO", "right": "RTIO"}[side]

    def at_middles(name: str) -> np.ndarray:
        pos = vicon[[f"{name}_1", f"{name}_2", f"{name}_3"]].to_numpy(dtype=np.float64)
        t = np.arange(pos.shape[0])
        return np.stack([np.interp(mid, t, pos[:, k]) for k in range(3)], axis=1)

    ankle, toe = at_middles(key), at_middles(key[0] + "TOE")
    length = np.linalg.norm(np.diff(ankle[:, :2], axis=0), axis=1)
    toe_length = np.linalg.norm(np.diff(toe[:, :2], axis=0), axis=1)
    foot = toe - ankle
    heading = np.unwrap(np.arctan2(foot[:, 1], foot[:, 0]))
    return Reference(
        a0,
        a1,
        length,
        f"{key} at stance middles ({col})",
        turn_deg=np.rad2deg(np.diff(heading)),
        toe_length_m=toe_length,
    )


def _speed(pos_m: np.ndarray, fs: float, half: int = 2) -> np.ndarray:
    sp = np.full(pos_m.shape[0], np.nan)
    sp[half:-half] = (
        np.linalg.norm(pos_m[2 * half :] - pos_m[: -2 * half], axis=1) * fs / (2 * half)
    )
    return sp


def pyshoe_reference(data: Path, trial: str, fs: float = 200.0) -> tuple[Reference, float]:
    """Strides between successive annotated stance ends (Vicon FOOT), and the Vicon's own
    start-to-end distance (3D, m); see the module docstring."""
    base = data / "pyshoe-vicon"
    ends = pd.read_csv(base / f"{trial}_stance_ends.csv")["i_stance_end"].to_numpy(np.int64)
    m = read_mocap(base / f"{trial}_vicon.csv", fs_hz=fs)
    foot = m.marker("FOOT")
    sp = _speed(foot, fs)
    n = foot.shape[0]
    hold = max(1, int(round(0.05 * fs)))
    still, first_row = [], []
    moving = sp > 0.15  # NaN (a gap) counts as still
    settle = max(1, int(round(0.1 * fs)))
    c = np.concatenate([[0], np.cumsum(moving)])
    prev_end = -1
    for e in ends:
        e = int(min(e, n - 1))
        s = prev_end + 1  # the first 100 ms without motion after the swing starts the stance
        while s < e - settle and c[s + settle] - c[s] > 0:
            s += 1
        prev_end = e
        first_row.append(s)
        seg = foot[max(s, e - hold) : e + 1]
        seg = seg[np.isfinite(seg).all(axis=1)]
        if not seg.shape[0]:  # occluded at the end of stance: the whole stance, still too
            seg = foot[s : e + 1]
            seg = seg[np.isfinite(seg).all(axis=1)]
        still.append(np.median(seg, axis=0) if seg.shape[0] else np.full(3, np.nan))
    still = np.asarray(still)
    a0, a1 = _anchors(np.asarray(first_row, np.float64), np.minimum(ends, n - 1) * 1.0, fs)
    length = np.linalg.norm(np.diff(still[:, :2], axis=0), axis=1)
    ok = np.isfinite(foot).all(axis=1)
    first, last = foot[np.flatnonzero(ok)[0]], foot[np.flatnonzero(ok)[-1]]
    return (
        Reference(a0, a1, length, "Vicon FOOT between annotated stance ends"),
        float(np.linalg.norm(last - first)),
    )


def gaitmap_borders(data: Path, side: str) -> Reference:
    b = pd.read_csv(data / "gaitmap-healthy" / "stride_borders_sample_ic_stride.csv")
    b = b[b["foot"] == side]
    return Reference(
        b["start"].to_numpy(np.float64),
        b["end"].to_numpy(np.float64),
        np.full(len(b), np.nan),
        "hand-labelled stride borders (no lengths; 7 per foot, two per 10 m bout, of the walk's strides)",
    )


# --------------------------------------------------------------------------- matching


def match(imu_start, imu_end, ref: Reference) -> np.ndarray:
    """Index of the reference stride matched to each IMU stride, -1 when none.

    A pair is a candidate when its time overlap is at least half the shorter of the two
    strides; each IMU stride takes its best candidate, and each reference stride keeps
    only the IMU stride that overlaps it most.
    """
    s0 = np.asarray(imu_start, dtype=np.float64)[:, None]
    e0 = np.asarray(imu_end, dtype=np.float64)[:, None]
    s1, e1 = ref.start[None, :], ref.end[None, :]
    ov = np.minimum(e0, e1) - np.maximum(s0, s1)
    shorter = np.minimum(e0 - s0, e1 - s1)
    ok = ov >= 0.5 * shorter
    out = np.full(s0.shape[0], -1, dtype=np.int64)
    if ref.n == 0 or s0.shape[0] == 0:
        return out
    score = np.where(ok, ov, -np.inf)
    best = np.argmax(score, axis=1)
    has = np.isfinite(score[np.arange(best.size), best])
    for j in np.unique(best[has]):
        cand = np.flatnonzero(has & (best == j))
        out[cand[np.argmax(score[cand, j])]] = j
    return out


# --------------------------------------------------------------------------- peers


def xio_ahrs(fs_hz: float):
    """``(imufusion.Bias, imufusion.Ahrs)`` as x-io's Gait-Tracking script sets them: NWU,
    gain 0.5, gyroscope range 2000 deg/s, acceleration rejection 10 deg, no magnetometer,
    5 s rejection timeout, at ``fs_hz``."""
    import imufusion

    bias = imufusion.Bias()
    bias.set_settings(imufusion.BiasSettings(sample_rate=fs_hz))
    ahrs = imufusion.Ahrs()
    ahrs.set_settings(
        imufusion.AhrsSettings(
            sample_rate=fs_hz,
            convention=imufusion.CONVENTION_NWU,
            gain=0.5,
            gyroscope_range=2000.0,
            acceleration_rejection=10.0,
            magnetic_rejection=0.0,
            rejection_timeout=5.0,
        )
    )
    return bias, ahrs


def xio_gait_tracking(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    time_s: np.ndarray | None = None,
) -> np.ndarray:
    """Positions ``(n, 3)`` (m, earth frame NWU) by x-io's Gait-Tracking script.

    imufusion's gyroscope offset correction and AHRS (NWU, gain 0.5, gyroscope range
    2000 deg/s, acceleration rejection 10 deg, no magnetometer, 5 s rejection timeout) at
    the nominal rate ``fs_hz``; moving where the earth-frame acceleration exceeds 3 m/s^2,
    with 100 ms leading and trailing margins (as the script's two loops compute them);
    velocity integrated while moving, its drift over each moving period removed linearly;
    position integrated. Time steps are the rows' own (``time_s``, as the script's
    ``delta_time``) when given, else ``1/fs_hz``. On the raw ``short_walk.csv`` (rows with
    a zero step skipped) this gives 81 mm, x-io's 82 mm.
    """
    n = acc_m_s2.shape[0]
    if time_s is not None:
        dt = np.diff(np.asarray(time_s, dtype=np.float64), prepend=time_s[0])
        dt[0] = 1.0 / fs_hz
    else:
        dt = np.full(n, 1.0 / fs_hz)
    g = STANDARD_GRAVITY_M_S2
    gyr = np.rad2deg(gyr_rad_s)
    acc = acc_m_s2 / g
    bias, ahrs = xio_ahrs(fs_hz)
    a_e = np.empty((n, 3))
    steady = bool(np.all(dt == dt[0]))
    for k in range(n):
        if not steady:
            ahrs.set_sample_period(float(dt[k]))
        ahrs.update_no_magnetometer(bias.update(gyr[k]), acc[k])
        a_e[k] = ahrs.get_earth_acceleration()
    a_e *= g
    moving = np.linalg.norm(a_e, axis=1) > 3.0
    margin = int(0.1 * fs_hz)
    c = np.concatenate([[0], np.cumsum(moving)])
    lead = moving.copy()
    i = np.arange(n - margin)
    lead[i] = (c[i + margin] - c[i]) > 0  # any(moving[i:i+margin])
    c2 = np.concatenate([[0], np.cumsum(lead)])
    trail = lead.copy()
    j = np.arange(margin + 1, n)
    trail[j] = (c2[j] - c2[j - margin]) > 0  # any(lead[j-margin:j])
    moving = trail
    vel = np.zeros((n, 3))
    for k in range(n):
        if moving[k]:
            vel[k] = vel[k - 1] + dt[k] * a_e[k]
    diff = np.diff(moving.astype(np.int8), append=moving[-1])
    starts = np.flatnonzero(diff == 1)
    stops = np.flatnonzero(diff == -1)
    drift = np.zeros((n, 3))
    for s in starts:
        later = stops[stops > s]
        if not later.size:
            break
        e = int(later[0])
        t = np.cumsum(dt[s : e + 1]) - dt[s]
        w = t / t[-1] if t[-1] > 0 else np.zeros_like(t)
        drift[s : e + 1] = vel[s] + w[:, None] * (vel[e] - vel[s])
    vel = vel - drift
    return np.cumsum(vel * dt[:, None], axis=0)


def xio_raw_rows_loop_mm(path: Path, fs_hz: float = 400.0) -> float:
    """x-io's algorithm on the NGIMU file's own rows, as the script reads it (rows with a
    repeated time stamp skipped, no gap filled): the final displacement in mm."""
    df = pd.read_csv(path)
    t = df.iloc[:, 0].to_numpy(np.float64)
    keep = np.concatenate([[True], np.diff(t) > 0])
    gyr = np.deg2rad(df.filter(like="Gyroscope").to_numpy(np.float64)[keep])
    acc = df.filter(like="Accelerometer").to_numpy(np.float64)[keep] * STANDARD_GRAVITY_M_S2
    pos = xio_gait_tracking(acc, gyr, fs_hz, t[keep])
    return float(np.linalg.norm(pos[-1] - pos[0]) * 1e3)


def _cross(v: np.ndarray) -> np.ndarray:
    """``(k, 3, 3)`` matrices of ``v x .``."""
    z = np.zeros(v.shape[0])
    return np.stack(
        [
            np.stack([z, -v[:, 2], v[:, 1]], axis=1),
            np.stack([v[:, 2], z, -v[:, 0]], axis=1),
            np.stack([-v[:, 1], v[:, 0], z], axis=1),
        ],
        axis=1,
    )


def pivot_radius_fit(
    path: Path, stance_rows: np.ndarray, fs_hz: float = 100.0
) -> tuple[float, float]:
    """How far the sensor sits from the point it pivots about in stance, from its own data.

    In stance the shank turns about the ankle, so a sensor at ``r`` from it feels
    ``alpha x r + omega x (omega x r)`` besides gravity. With gravity taken out by the Xsens
    export's own orientation (``Quat_*``) and ``omega``, ``alpha`` from the gyroscope
    (Savitzky-Golay, 7 samples), ``r`` is the least-squares solution over the stance rows
    where the shank turns faster than 0.3 rad/s. Returns ``(|r| in m, fraction of the
    stance acceleration power it explains)``; NaN where there are under 10 such rows.
    """
    from scipy.signal import savgol_filter
    from scipy.spatial.transform import Rotation

    raw = pd.read_csv(path, comment="/")
    acc = raw[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy(np.float64)
    gyr = raw[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy(np.float64)
    q = raw[["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"]].to_numpy(np.float64)
    lin = acc - Rotation.from_quat(q[:, [1, 2, 3, 0]]).inv().apply(
        [0.0, 0.0, STANDARD_GRAVITY_M_S2]
    )
    w = savgol_filter(gyr, 7, 2, axis=0)
    alpha = savgol_filter(gyr, 7, 2, deriv=1, axis=0) * fs_hz
    rows = stance_rows[np.linalg.norm(w[stance_rows], axis=1) > 0.3]
    if rows.size < 10:
        return float("nan"), float("nan")
    cw = _cross(w[rows])
    a = (_cross(alpha[rows]) + cw @ cw).reshape(-1, 3)
    b = lin[rows].reshape(-1)
    r, *_ = np.linalg.lstsq(a, b, rcond=None)
    return float(np.linalg.norm(r)), float(1.0 - np.sum((a @ r - b) ** 2) / np.sum(b**2))


def run_gaitmap(legs: dict[str, dict], python: Path) -> tuple[dict[str, dict], str]:
    """Run ``_gaitmap_peer.py`` on ``legs`` in the interpreter ``python``; ``(results,
    reason)`` with ``reason`` empty on success, else why gaitmap did not run."""
    if not legs:
        return {}, ""
    if not Path(python).exists():
        return {}, (
            f"gaitmap not run: no peer environment at {python} (gaitmap 2.6 pins numpy<2.1 and"
            " pandas<2.4, so it needs its own: python -m venv .venv-peers &&"
            " .venv-peers/bin/pip install -e '.[peers]' or pip install gaitmap==2.6.0 gaitmap-mad==2.6.0)"
        )
    with tempfile.TemporaryDirectory(prefix="gaitcal-peers-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        flat = {}
        for key, leg in legs.items():
            for name, value in leg.items():
                flat[f"{key}/{name}"] = value
        np.savez(src, **flat)
        try:
            proc = subprocess.run(
                [
                    str(python),
                    str(Path(__file__).with_name("_gaitmap_peer.py")),
                    str(src),
                    str(dst),
                ],
                capture_output=True,
                text=True,
                timeout=900,
            )
        except subprocess.TimeoutExpired:
            return {}, "gaitmap not run: the peer process took over 900 s"
        if proc.returncode != 0 or not dst.exists():
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            return {}, f"gaitmap failed (exit {proc.returncode}): {last}"
        out: dict[str, dict] = {}
        with np.load(dst, allow_pickle=False) as z:
            for name in z.files:
                key, what = name.split("/", 1)
                out.setdefault(key, {})[what] = z[name]
    return out, ""


# --------------------------------------------------------------------------- recordings


@dataclass
class Case:
    """One leg recording to evaluate."""

    dataset: str
    name: str
    mount: str
    rec: LegRecording
    kind: str  # "strides", "borders", "loop", "shape", "plausibility"
    ref: Reference | None = None
    ref_row_offset: int = 0  # reference rows + offset = this file's rows
    ref_loop_m: float = float("nan")
    window_s: tuple[float, float] | None = None
    group: str = ""  # summary group (the data set, split by mount where it mixes them)
    gaitmap_mode: str = "align"  # "fsf" (already in gaitmap's frame), "align" or "rts"
    level: bool = False

    @property
    def key(self) -> str:
        return f"{self.dataset}:{self.name}".replace("/", "_").replace(" ", "_")


def load_cases(data: Path, neura: str = "raw", log=print) -> tuple[list[Case], list[str]]:
    cases: list[Case] = []
    missing: list[str] = []

    def have(rel: str) -> bool:
        ok = (data / rel).exists()
        if not ok:
            missing.append(f"{rel}: not found under {data}")
        return ok

    if have("pyshoe-vicon/manifest.csv"):
        man = pd.read_csv(data / "pyshoe-vicon" / "manifest.csv")
        for _, row in man.iterrows():
            trial = str(row["trial"])
            rec = read_imu(
                data / "pyshoe-vicon" / row["imu_path"],
                side=row["side"],
                fs_nominal_hz=float(row["fs_nominal_hz"]),
                subject=str(row["subject"]),
                trial=trial,
                device=str(row["device"]),
            )
            ref, ref_loop = pyshoe_reference(data, trial, float(row["mocap_fs_hz"]))
            cases.append(
                Case(
                    "pyshoe-vicon",
                    trial,
                    "foot",
                    rec,
                    "strides",
                    ref,
                    0,
                    ref_loop,
                    group="pyshoe-vicon",
                )
            )
        log(f"  pyshoe-vicon: {len(man)} walks")
    if have("neura-sparse-sample/rawimu/serials.csv"):
        base = data / "neura-sparse-sample"
        serials = pd.read_csv(base / "rawimu" / "serials.csv").set_index("segment")
        for seg in NEURA_SEGMENTS:
            side = "left" if seg.startswith("L_") else "right"
            mount = "foot" if seg.endswith("Foot") else "shank"
            ref = neura_reference(data, side)
            sources = []
            if neura in ("raw", "both"):
                raw = base / "rawimu" / serials.loc[seg, "raw_file"]
                sources.append((raw, int(serials.loc[seg, "first_raw_row"]), seg))
            if neura in ("cut", "both"):
                sources.append((base / "imu" / f"S02-Trial-Walk-1-{seg}.csv", 0, f"{seg} (cut)"))
            for path, offset, name in sources:
                rec = read_imu(path, side=side, subject="S02", trial="Walk-1", device=seg)
                cases.append(
                    Case(
                        "neura-sparse-sample",
                        name,
                        mount,
                        rec,
                        "strides",
                        ref,
                        offset,
                        group=f"neura-sparse-sample ({mount})",
                        gaitmap_mode="align" if mount == "foot" else "rts",
                    )
                )
        log("  neura-sparse-sample: 6 sensors")
    if have("gaitmap-healthy/imu_sample_ic_stride.csv"):
        for side in ("left", "right"):
            rec = read_imu(
                data / "gaitmap-healthy" / "imu_sample_ic_stride.csv",
                side=side,
                fs_nominal_hz=102.4,
                subject="healthy",
                trial="4x10m",
            )
            cases.append(
                Case(
                    "gaitmap-healthy",
                    side,
                    "foot",
                    rec,
                    "borders",
                    gaitmap_borders(data, side),
                    group="gaitmap-healthy",
                    gaitmap_mode="fsf",
                    level=True,
                )
            )
    if have("xio-gait-tracking/short_walk.csv"):
        rec = read_imu(data / "xio-gait-tracking" / "short_walk.csv", fs_nominal_hz=400.0)
        cases.append(
            Case(
                "xio-short-walk",
                "short_walk",
                "foot",
                rec,
                "loop",
                ref_loop_m=0.0,
                group="xio-short-walk",
            )
        )
    for name, window in XIMU_WINDOWS.items():
        rel = f"ximu-gait-tracking/{name}_CalInertialAndMag.csv"
        if have(rel):
            rec = read_imu(data / rel, fs_nominal_hz=256.0)
            cases.append(
                Case(
                    "ximu",
                    name,
                    "foot",
                    rec,
                    "shape",
                    window_s=window,
                    group="ximu",
                    level=name == "straightLine",
                )
            )
    for side in ("left", "right"):
        rel = f"gaitmap-ms/imu_sample_ms_{side}.csv"
        if have(rel):
            rec = read_imu(data / rel, side=side, fs_nominal_hz=102.4)
            cases.append(
                Case(
                    "gaitmap-ms",
                    side,
                    "foot",
                    rec,
                    "plausibility",
                    group="gaitmap-ms",
                    gaitmap_mode="fsf",
                )
            )
    return cases, missing


# --------------------------------------------------------------------------- evaluation


@dataclass
class Strides:
    """One method's strides on one case, in sample indices of the repaired recording.

    ``i_start``/``i_end`` bound the stride in time (matched to the reference);
    ``i_length_start``/``i_length_end`` are the samples its length is read at (the
    runtime's stride points; ``i_start``/``i_end`` when ``None``).
    """

    i_start: np.ndarray
    i_end: np.ndarray
    length_m: np.ndarray
    flags: tuple[str, ...]
    position_m: np.ndarray | None = None
    note: str = ""
    i_length_start: np.ndarray | None = None
    i_length_end: np.ndarray | None = None


@dataclass
class Run:
    case: Case
    fs_hz: float
    fs_source: str
    methods: dict[str, Strides] = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)


def _rows(rec: LegRecording, idx: np.ndarray) -> np.ndarray:
    """File rows of samples ``idx``; an inserted sample takes the row before it."""
    rows = rec.rows().astype(np.float64)
    real = rows >= 0
    filled = np.maximum.accumulate(np.where(real, np.arange(rows.size), 0))
    return rows[filled[np.asarray(idx, dtype=np.int64)]]


def _on_same_strides(pos: np.ndarray, base: Strides, note: str = "") -> Strides:
    """A peer's trajectory read at the runtime's own stride points; no length where the
    runtime gives none (``no_stance``, ``no_contact``), so that both rows hold the same
    strides."""
    a = base.i_start if base.i_length_start is None else base.i_length_start
    b = base.i_end if base.i_length_end is None else base.i_length_end
    length = np.linalg.norm(pos[b, :2] - pos[a, :2], axis=1)
    length = np.where(np.isfinite(base.length_m), length, np.nan)
    return Strides(base.i_start, base.i_end, length, base.flags, pos, note, a, b)


def _diagnostics(rec: LegRecording, fs: float, stance: np.ndarray, p: LegParams) -> dict:
    """Where the runtime takes its gyroscope bias and initial attitude (the still samples,
    :func:`pipeline.stance.detect_still`), and what the seed's rule (the first stance run,
    at most ``init_rest_max_s``) would have taken instead."""
    g = np.rad2deg(rec.gyr_rad_s)
    still = still_samples(rec.acc_m_s2, rec.gyr_rad_s, fs, p)
    s, e = initial_rest(stance, fs, p.init_rest_max_s, still)
    bias = np.rad2deg(gyro_bias(rec.gyr_rad_s, still))
    r = runs(stance)
    s0, e0 = initial_rest(stance, fs, p.init_rest_max_s)  # the seed's rule
    return {
        "still_s": float(still.sum() / fs),
        "first_rest_at_s": s / fs,
        "first_rest_s": (e - s) / fs,
        "first_rest_gyr_sd_deg_s": float(np.linalg.norm(g[s:e].std(axis=0))),
        "bias_deg_s": float(np.linalg.norm(bias)) if still.any() else np.nan,
        "seed_rule_bias_off_deg_s": float(np.linalg.norm(g[s0:e0].mean(axis=0) - bias))
        if still.any()
        else np.nan,
        "acc_rest_m_s2": float(np.median(np.linalg.norm(rec.acc_m_s2[s:e], axis=1))),
        "n_stance_runs": int(r.shape[0]),
    }


def run_case(case: Case, variants: bool, warnings_out: list[str]) -> Run:
    rec = case.rec
    trial = Trial(subject=rec.subject or case.dataset, trial=case.name, **{rec.side: rec})
    params = {RUNTIME_DEFAULT: default_params(case.mount)}
    if variants:
        base = params[RUNTIME_DEFAULT]
        params.update({k: v for k, v in variant_params(case.mount).items() if v != base})
    run = None
    for label, p in params.items():
        tr = process_trial(trial, base=p)
        leg = tr.legs[rec.side]
        if run is None:
            run = Run(case, leg.fs_hz, leg.fs_source)
            run.diagnostics = _diagnostics(rec, leg.fs_hz, leg.result.stance, p)
            run.diagnostics["warnings"] = "; ".join(leg.notes)
            if leg.result.pivot_r_m:  # the pivot-aware update's radius (first bout)
                run.diagnostics["pivot_radius_used_m"] = float(
                    np.linalg.norm(leg.result.pivot_r_m[0])
                )
            for w in leg.notes:
                warnings_out.append(f"{case.dataset}/{case.name}: {w}")
        s = leg.result.strides
        run.methods[label] = Strides(
            s.i_start,
            s.i_end,
            s.length_horizontal_m,
            s.flags,
            leg.result.position_m,
            "",
            s.i_length_start,
            s.i_length_end,
        )
    if case.dataset == "neura-sparse-sample" and case.mount == "shank" and case.ref_row_offset:
        flags = pd.read_csv(
            Path(rec.source).parents[1] / "step-detect" / "S02-Trial-Walk-1-revStepDetect.csv"
        )["stepL" if rec.side == "left" else "stepR"].to_numpy()
        r, share = pivot_radius_fit(Path(rec.source), np.flatnonzero(flags) + case.ref_row_offset)
        run.diagnostics["pivot_radius_fit_m"] = r
        run.diagnostics["pivot_fit_explains"] = share
    base = run.methods[RUNTIME_DEFAULT]
    try:
        pos = xio_gait_tracking(
            rec.acc_m_s2, rec.gyr_rad_s, rec.fs_nominal_hz or run.fs_hz, rec.time_s
        )
        note = ""
        if case.kind == "loop" and rec.report is not None and "ngimu" in rec.report.notes[0]:
            note = f"raw rows, no gap filled: {xio_raw_rows_loop_mm(Path(rec.source)):.0f} mm"
        run.methods[XIO] = _on_same_strides(pos, base, note)
    except ImportError:
        run.methods[XIO] = Strides(
            *([np.zeros(0, np.int64)] * 3), (), None, "imufusion not installed"
        )
    return run


def attach_gaitmap(runs_: list[Run], python: Path | None) -> str:
    if python is None:
        return "gaitmap not run (--no-gaitmap)"
    legs = {
        r.case.key: {
            "acc": r.case.rec.acc_m_s2,
            "gyr": r.case.rec.gyr_rad_s,
            "fs": np.float64(r.fs_hz),
            "side": np.array(r.case.rec.side),
            "mode": np.array(r.case.gaitmap_mode),
        }
        for r in runs_
    }
    res, reason = run_gaitmap(legs, python)
    for r in runs_:
        got = res.get(r.case.key, {})
        base = r.methods[RUNTIME_DEFAULT]
        if "rts_pos" in got:
            r.methods[RTS] = _on_same_strides(got["rts_pos"], base)
        else:
            why = str(got.get("rts_error", reason))
            r.methods[RTS] = Strides(*([np.zeros(0, np.int64)] * 3), (), None, why)
        if r.case.gaitmap_mode == "rts":
            r.methods[PIPE] = Strides(
                *([np.zeros(0, np.int64)] * 3),
                (),
                None,
                "n/a: gaitmap's pipeline is for foot sensors",
            )
        elif "pipe" in got:
            p = got["pipe"]
            n = r.case.rec.n_samples
            i0 = np.clip(p[:, 0].astype(np.int64), 0, n - 1)
            i1 = np.clip(p[:, 1].astype(np.int64), 0, n - 1)
            r.methods[PIPE] = Strides(i0, i1, p[:, 2], ("",) * p.shape[0], None)
        else:
            why = str(got.get("pipe_error", reason))
            r.methods[PIPE] = Strides(*([np.zeros(0, np.int64)] * 3), (), None, why)
    return reason


# --------------------------------------------------------------------------- rows


#: Flags that say a stride's length itself is not to be trusted (``turn``, ``start``,
#: ``end``, ``pause`` and ``saturated``, an accelerometer clipped at a heel strike, only
#: describe it: see :data:`pipeline.strides.KEPT_IN_MEANS`). ``no_stance`` and
#: ``no_contact`` strides have no length at all and are counted as ``n_no_length``.
INVALID_FLAGS = frozenset(
    {"no_stance", "no_contact", "edge", "gap", "gyro_saturated", "implausible"}
)


def _valid(flags) -> np.ndarray:
    """True for strides without a flag of :data:`INVALID_FLAGS`."""
    return np.array([not (set(str(f).split(";")) & INVALID_FLAGS) for f in flags], dtype=bool)


def _stats(imu_m: np.ndarray, ref_m: np.ndarray) -> dict:
    eps = (imu_m - ref_m) * 1e3
    pct = eps / (ref_m * 1e3) * 100.0
    n = eps.size

    def sd(x):
        return float(np.std(x, ddof=1)) if n > 1 else float("nan")

    return {
        "mean_mm": float(np.mean(eps)) if n else np.nan,
        "sd_mm": sd(eps),
        "mean_pct": float(np.mean(pct)) if n else np.nan,
        "sd_pct": sd(pct),
        "mae_mm": float(np.mean(np.abs(eps))) if n else np.nan,
    }


def _window(case: Case, fs: float, n: int) -> tuple[int, int]:
    if case.window_s is None:
        return 0, n - 1
    a, b = case.window_s
    return int(min(n - 1, round(a * fs))), int(min(n - 1, round(b * fs)))


def method_rows(run: Run) -> tuple[list[dict], list[dict]]:
    """Table rows for one case, and its matched strides (for pooling)."""
    case = run.case
    rows, strides = [], []
    n = case.rec.n_samples
    for label, st in run.methods.items():
        row = {
            "dataset": case.dataset,
            "recording": case.name,
            "mount": case.mount,
            "method": label,
            "n_imu": int(st.i_start.size),
            "note": st.note,
            "reference": case.ref.what if case.ref is not None else case.kind,
        }
        if st.note and st.i_start.size == 0 and st.position_m is None:
            rows.append(row)
            continue
        flagged = np.array([f != "" for f in st.flags], dtype=bool)
        if case.ref is not None:
            r0 = _rows(case.rec, st.i_start) - case.ref_row_offset
            r1 = _rows(case.rec, st.i_end) - case.ref_row_offset
            j = match(r0, r1, case.ref)
            m = j >= 0
            row.update(
                n_ref=case.ref.n,
                n_matched=int(m.sum()),
                n_unmatched=int((~m).sum()),
                n_flagged=int((flagged & m).sum()),
            )
            if case.kind == "strides":
                ref_len = case.ref.length_m[j[m]]
                has = np.isfinite(st.length_m[m])
                ok = np.isfinite(ref_len) & has
                row["n_no_ref_length"] = int((~np.isfinite(ref_len)).sum())
                row["n_no_length"] = int((~has).sum())
                row.update(_stats(st.length_m[m][ok], ref_len[ok]))
                fl = np.asarray(st.flags if st.flags else [""] * st.i_start.size, dtype=object)
                keep = _valid(fl[m][ok])
                unfl = _stats(st.length_m[m][ok][keep], ref_len[ok][keep])
                row.update({f"valid_{k}": v for k, v in unfl.items()})
                row["n_valid"] = int(keep.sum())
                for k_imu, k_ref in zip(np.flatnonzero(m)[ok], j[m][ok], strict=True):
                    strides.append(
                        {
                            "group": case.group,
                            "dataset": case.dataset,
                            "recording": case.name,
                            "mount": case.mount,
                            "method": label,
                            "imu_m": float(st.length_m[k_imu]),
                            "ref_m": float(case.ref.length_m[k_ref]),
                            "stride_flags": st.flags[k_imu] if st.flags else "",
                            "ref_id": f"{case.name}#{int(k_ref)}",
                            "ref_turn_deg": _at(case.ref.turn_deg, k_ref),
                            "ref_toe_m": _at(case.ref.toe_length_m, k_ref),
                        }
                    )
            else:  # borders: segmentation agreement
                dt = (r0[m] - case.ref.start[j[m]]) / run.fs_hz * 1e3
                row["seg_start_offset_ms"] = float(np.mean(np.abs(dt))) if dt.size else np.nan
        if st.position_m is not None:
            p = st.position_m
            a, b = _window(case, run.fs_hz, n)
            if case.kind in ("loop", "strides") and case.dataset != "neura-sparse-sample":
                row["loop_mm"] = float(np.linalg.norm(p[-1] - p[0]) * 1e3)
                row["ref_loop_mm"] = case.ref_loop_m * 1e3
            if case.level or case.kind in ("shape", "plausibility"):
                row["vdrift_mm"] = float((p[b, 2] - p[a, 2]) * 1e3)
            if case.kind in ("shape", "plausibility"):
                d = p[b, :2] - p[a, :2]
                row["disp_m"] = float(np.linalg.norm(d))
                if case.kind == "shape" and case.level and np.linalg.norm(d) > 0:
                    u = d / np.linalg.norm(d)
                    rel = p[a : b + 1, :2] - p[a, :2]
                    lateral = rel[:, 0] * u[1] - rel[:, 1] * u[0]
                    row["lateral_mm"] = float(np.max(np.abs(lateral)) * 1e3)
        if case.kind in ("shape", "plausibility") and st.length_m.size:
            row["median_stride_m"] = float(np.nanmedian(st.length_m))
            row["max_stride_m"] = float(np.nanmax(st.length_m))
        rows.append(row)
    return rows, strides


def _at(values: np.ndarray | None, k: int) -> float:
    return float(values[k]) if values is not None else float("nan")


#: a reference stride whose foot turns by more than this (deg) is a turning stride in the
#: ``straight`` rows: there the ankle marker and a sensor on the foot or above the ankle
#: travel different distances (see :func:`neura_reference`)
TURN_DEG = 30.0


def with_straight(strides: pd.DataFrame) -> pd.DataFrame:
    """``strides`` and, where the reference gives each stride's turn, its straight strides
    (the foot turns by at most :data:`TURN_DEG`) again as group ``<group> straight``."""
    if "ref_turn_deg" not in strides:
        return strides
    turn = strides["ref_turn_deg"].abs()
    straight = strides[turn.notna() & (turn <= TURN_DEG)]
    straight = straight.assign(group=straight["group"] + " straight")
    return pd.concat([strides, straight], ignore_index=True)


def pooled_rows(strides: pd.DataFrame) -> list[dict]:
    """One row per group and method over all its matched strides; where the reference
    gives each stride's turn, a second row (``<group> straight``) over the strides whose
    foot turns by at most :data:`TURN_DEG`."""
    out = []
    if strides.empty:
        return out
    for (group, method), g in with_straight(strides).groupby(["group", "method"], sort=False):
        row = {
            "dataset": group,
            "recording": "ALL",
            "mount": g["mount"].iloc[0],
            "method": method,
            "n_matched": len(g),
            "n_flagged": int((g["stride_flags"] != "").sum()),
        }
        row.update(_stats(g["imu_m"].to_numpy(), g["ref_m"].to_numpy()))
        keep = _valid(g["stride_flags"].fillna(""))
        unfl = _stats(g["imu_m"].to_numpy()[keep], g["ref_m"].to_numpy()[keep])
        row.update({f"valid_{k}": v for k, v in unfl.items()})
        row["n_valid"] = int(keep.sum())
        out.append(row)
    return out


# --------------------------------------------------------------------------- printing


def _f(v, fmt="{:.0f}", empty=""):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return empty
    return fmt.format(v)


def format_table(table: pd.DataFrame) -> str:
    head = (
        f"{'data set':<36} {'recording':<20} {'mount':<5} {'method':<21} {'N imu/ref/match/unm':>19}"
        f" {'flag':>4} {'mean+-SD mm':>13} {'mean+-SD %':>12} {'MAE':>5} {'valid % (N)':>17}"
        f" {'loop':>6}  other"
    )
    lines = [head, "-" * len(head)]
    prev = None
    for _, r in table.iterrows():
        key = (r["dataset"], r["recording"])
        if prev is not None and key != prev and r["recording"] == "ALL" and prev[1] != "ALL":
            lines.append("")
        prev = key
        counts = "/".join(
            _f(r.get(c), "{:.0f}", "-") for c in ("n_imu", "n_ref", "n_matched", "n_unmatched")
        )
        mm = (
            f"{_f(r.get('mean_mm'), '{:+.0f}')}+-{_f(r.get('sd_mm'))}"
            if np.isfinite(r.get("mean_mm", np.nan))
            else ""
        )
        pct = (
            f"{_f(r.get('mean_pct'), '{:+.1f}')}+-{_f(r.get('sd_pct'), '{:.1f}')}"
            if np.isfinite(r.get("mean_pct", np.nan))
            else ""
        )
        upct = (
            f"{_f(r.get('valid_mean_pct'), '{:+.1f}')}+-{_f(r.get('valid_sd_pct'), '{:.1f}', '?')}"
            f" ({_f(r.get('n_valid'))})"
            if np.isfinite(r.get("valid_mean_pct", np.nan))
            else ""
        )
        other = []
        for col, lab, fmt in (
            ("ref_loop_mm", "ref loop", "{:.0f} mm"),
            ("seg_start_offset_ms", "|start dt|", "{:.0f} ms"),
            ("vdrift_mm", "vdrift", "{:+.0f} mm"),
            ("disp_m", "disp", "{:.1f} m"),
            ("lateral_mm", "lateral", "{:.0f} mm"),
            ("median_stride_m", "median", "{:.2f} m"),
            ("max_stride_m", "max", "{:.2f} m"),
        ):
            v = r.get(col)
            if v is not None and isinstance(v, float) and np.isfinite(v):
                other.append(f"{lab} {fmt.format(v)}")
        note = r.get("note")
        if isinstance(note, str) and note:
            other.append(note)
        lines.append(
            f"{str(r['dataset'])[:36]:<36} {str(r['recording'])[:20]:<20} {str(r['mount']):<5}"
            f" {str(r['method'])[:21]:<21} {counts:>19} {_f(r.get('n_flagged'), '{:.0f}'):>4}"
            f" {mm:>13} {pct:>12} {_f(r.get('mae_mm')):>5} {upct:>17}"
            f" {_f(r.get('loop_mm')):>6}  {', '.join(other)}"
        )
    return "\n".join(lines)


def verdicts(table: pd.DataFrame, strides: pd.DataFrame, valid_only: bool = False) -> list[str]:
    """Issue 15's "how good", per summary group, for the runtime's default.

    The default is compared with each peer on the strides both have: the x-io and
    RTS-Kalman rows are on the default's own strides; gaitmap's pipeline, which finds its
    own, is compared on the reference strides it matched. A peer is better when its
    |mean| + SD (in %) is smaller.
    """
    out = []
    if strides.empty:
        return out
    s = strides.copy()
    s["pct"] = (s["imu_m"] - s["ref_m"]) / s["ref_m"] * 100.0
    if valid_only:
        s = s[_valid(s["stride_flags"].fillna(""))]
    s = with_straight(s)

    def score(x: pd.Series) -> tuple[float, float, float]:
        sd = float(x.std(ddof=1)) if x.size > 1 else float("nan")
        return float(x.mean()), sd, abs(float(x.mean())) + sd

    for group, g in s.groupby("group", sort=False):
        d = g[g["method"] == RUNTIME_DEFAULT].set_index("ref_id")["pct"]
        if d.size < 2:
            continue
        mean, sd, own = score(d)
        best = None
        for peer in (XIO, RTS, PIPE):
            p = g[g["method"] == peer].set_index("ref_id")["pct"]
            both = d.index.intersection(p.index)
            if both.size < 2:
                continue
            pm, psd, ps = score(p.loc[both])
            dm, dsd, ds = score(d.loc[both])
            if best is None or ps < best[3]:
                best = (peer, pm, psd, ps, dm, dsd, ds, both.size)
        ok_mean = abs(mean) <= GOAL_MEAN_PCT
        ok_sd = sd <= GOAL_SD_PCT
        line = (
            f"{group}: default {mean:+.1f} +- {sd:.1f} % (N={d.size}) -> mean"
            f" {'ok' if ok_mean else 'FAIL'}, SD {'ok' if ok_sd else 'FAIL'}"
        )
        if best is not None:
            peer, pm, psd, ps, dm, dsd, ds, nb = best
            line += (
                f"; best peer {peer} {pm:+.1f} +- {psd:.1f} % vs default {dm:+.1f} +- {dsd:.1f} %"
                f" on the same {nb} -> {'ok' if ds <= ps else 'FAIL'}"
            )
        out.append(line)
    if not valid_only:
        loops = table[(table["dataset"] == "xio-short-walk") & (table["method"] == RUNTIME_DEFAULT)]
        for _, r in loops.iterrows():
            ok = r["loop_mm"] <= GOAL_LOOP_MM
            out.append(
                f"xio-short-walk: default loop closure {r['loop_mm']:.0f} mm (goal <= {GOAL_LOOP_MM:.0f})"
                f" -> {'ok' if ok else 'FAIL'}"
            )
    return out


# --------------------------------------------------------------------------- main


def build(args, log=print) -> tuple[pd.DataFrame, pd.DataFrame, list[str], pd.DataFrame]:
    t0 = time.perf_counter()
    log(f"reading recordings under {args.data} ...")
    cases, missing = load_cases(Path(args.data), args.neura, log)
    for m in missing:
        log(f"  skipped: {m}")
    warnings_out: list[str] = []
    all_runs = []
    for k, case in enumerate(cases, 1):
        t = time.perf_counter()
        all_runs.append(run_case(case, args.variants, warnings_out))
        log(
            f"  [{k}/{len(cases)}] {case.dataset}/{case.name}: runtime and x-io done"
            f" ({time.perf_counter() - t:.1f} s)"
        )
    log("gaitmap peers (one process, numba compiles first) ...")
    t = time.perf_counter()
    reason = attach_gaitmap(all_runs, None if args.no_gaitmap else Path(args.peers_python))
    log(f"  {reason or 'done'} ({time.perf_counter() - t:.1f} s)")
    rows, strides = [], []
    for r in all_runs:
        a, b = method_rows(r)
        rows.extend(a)
        strides.extend(b)
    stride_df = pd.DataFrame(strides)
    table = pd.DataFrame(rows)
    pooled = pd.DataFrame(pooled_rows(stride_df))
    parts = []
    for group in dict.fromkeys(c.group for c in cases):
        parts.append(table[[c.group == group for c in _case_of(table, cases)]])
        if not pooled.empty:
            parts.append(pooled[pooled["dataset"].isin([group, f"{group} straight"])])
    table = pd.concat([p for p in parts if not p.empty], ignore_index=True)
    diag = pd.DataFrame(
        [
            {
                "dataset": r.case.dataset,
                "recording": r.case.name,
                "mount": r.case.mount,
                "fs_used_hz": r.fs_hz,
                "fs_source": r.fs_source,
                **r.diagnostics,
            }
            for r in all_runs
        ]
    )
    log(f"done in {time.perf_counter() - t0:.0f} s")
    return table, stride_df, warnings_out, diag


def _case_of(table: pd.DataFrame, cases: list[Case]) -> list[Case]:
    by = {(c.dataset, c.name): c for c in cases}
    return [by[(d, n)] for d, n in zip(table["dataset"], table["recording"], strict=True)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="the shared data folder")
    ap.add_argument("--out", default="real_recordings.csv", help="the table as CSV")
    ap.add_argument(
        "--variants", action="store_true", help="also zupt plain/pivot x ahrs mahony/vqf"
    )
    ap.add_argument("--no-gaitmap", action="store_true", help="leave gaitmap out")
    ap.add_argument(
        "--peers-python", default=str(DEFAULT_PEERS_PYTHON), help="interpreter with gaitmap 2.6"
    )
    ap.add_argument("--neura", choices=["raw", "cut", "both"], default="raw")
    args = ap.parse_args(argv)
    table, strides, warnings_out, diag = build(args)
    print()
    print(format_table(table))
    print()
    print(
        "How good (issue 15: |mean| <= 1 %, SD <= 3 % per data set, no worse than the best peer):"
    )
    for line in verdicts(table, strides):
        print("  " + line)
    print(f"  valid strides only (no {'/'.join(sorted(INVALID_FLAGS))} flag):")
    for line in verdicts(table, strides, valid_only=True):
        print("    " + line)
    print()
    print(
        "Diagnostics of the default run (still = where the runtime takes its gyroscope bias;"
        " first rest = its initial attitude; seed rule = the first stance run's bias):"
    )
    cols = [
        "dataset",
        "recording",
        "fs_used_hz",
        "fs_source",
        "still_s",
        "first_rest_at_s",
        "first_rest_s",
        "first_rest_gyr_sd_deg_s",
        "bias_deg_s",
        "seed_rule_bias_off_deg_s",
        "acc_rest_m_s2",
        "pivot_radius_fit_m",
    ]
    cols = [c for c in cols if c in diag.columns]
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(diag[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    if warnings_out:
        print()
        print(f"Runtime warnings ({len(warnings_out)}):")
        for w in warnings_out:
            print("  " + w)
    out = Path(args.out)
    table.to_csv(out, index=False)
    diag.to_csv(out.with_name(out.stem + "_diagnostics.csv"), index=False)
    strides.to_csv(out.with_name(out.stem + "_strides.csv"), index=False)
    print(f"\nwrote {out}, {out.stem}_diagnostics.csv and {out.stem}_strides.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
