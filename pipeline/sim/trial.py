"""One simulated trial: a bracelet pair's recordings, the mocap, and the truth."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.types import LegRecording, MocapLink, MocapRecording, ReadReport, Trial

from ._rotation import matrix_to_quat
from .device import DeviceOutput, apply_device, misalignment_matrix, sample_times_s
from .gait import TOE_CLEARANCE_WINDOW_START, build_leg_model, plan_walk
from .kinematics import SensorState, evaluate_leg, toe_tip_height
from .leg import LegModel
from .mocap import capture_box, marker_names, record_mocap
from .params import DeviceParams, SubjectParams, TrialConfig

__all__ = ["LegTruth", "TrialTruth", "SimTrial", "simulate_trial", "TOE_CLEARANCE_WINDOW"]

#: Swing fractions over which minimum toe clearance is taken (the model's rigid toe dips
#: below the floor while rolling off, where a real toe would bend).
TOE_CLEARANCE_WINDOW = (TOE_CLEARANCE_WINDOW_START, 0.85)


@dataclass(frozen=True)
class LegTruth:
    """What really happened to one leg's IMU in one trial.

    Times are true seconds from the IMU's first sample; ``*_sample`` are fractional device
    sample numbers ``t * fs_effective_hz``; ``ic_row`` the nearest row of the written file.
    Stride ``i`` runs from initial contact ``i`` to ``i + 1``.

    Attributes
    ----------
    side, mount, device_id:
        Leg, placement and the IMU's id.
    device:
        The device parameters in effect (after the error/noise switches).
    n_samples:
        Samples the device took.
    row_sample_index:
        ``(rows,)`` the device sample each file row holds.
    ic_time_s, ic_sample, ic_row:
        ``(n_ic,)`` initial contacts.
    to_time_s, ho_time_s, ff_time_s:
        ``(n_ic,)`` toe off before, heel off before, foot flat after each initial contact.
    ic_position_m:
        ``(n_ic, 3)`` sensor centre at each initial contact (earth frame).
    stride_length_m, stride_length_horizontal_m:
        ``(n_ic - 1,)`` distance of the sensor centre between successive initial contacts
        (3D and in the horizontal plane): what mocap of the plate at the IMU's contacts
        measures.
    foot_stride_length_m, foot_stride_length_horizontal_m:
        The same for the foot (ankle in foot flat, i.e. successive footprints).
    stride_time_s, stance_time_s, swing_time_s:
        ``(n_ic - 1,)`` per stride.
    stride_in_capture:
        ``(n_ic - 1,)`` the plate inside the capture volume and at least three of its
        markers not occluded in every mocap frame of the stride.
    min_toe_clearance_m:
        ``(n_ic,)`` lowest toe-tip height in mid-swing before each contact.
    model:
        The leg's motion model (``None`` when read back from a truth file).
    """

    side: str
    mount: str
    device_id: str
    device: DeviceParams
    n_samples: int
    row_sample_index: np.ndarray
    ic_time_s: np.ndarray
    ic_sample: np.ndarray
    ic_row: np.ndarray
    to_time_s: np.ndarray
    ho_time_s: np.ndarray
    ff_time_s: np.ndarray
    ic_position_m: np.ndarray
    stride_length_m: np.ndarray
    stride_length_horizontal_m: np.ndarray
    foot_stride_length_m: np.ndarray
    foot_stride_length_horizontal_m: np.ndarray
    stride_time_s: np.ndarray
    stance_time_s: np.ndarray
    swing_time_s: np.ndarray
    stride_in_capture: np.ndarray
    min_toe_clearance_m: np.ndarray
    model: LegModel | None = field(default=None, repr=False, compare=False)

    @property
    def fs_effective_hz(self) -> float:
        return self.device.fs_effective_hz

    @property
    def n_strides(self) -> int:
        return int(self.stride_length_m.size)

    def sample_times_s(self) -> np.ndarray:
        """``(n_samples,)`` true time of every device sample."""
        return sample_times_s(self.n_samples, self.fs_effective_hz)

    def row_times_s(self) -> np.ndarray:
        """``(rows,)`` true time of every written row."""
        return self.row_sample_index / self.fs_effective_hz

    def _need_model(self) -> LegModel:
        if self.model is None:
            raise ValueError(
                "this truth was read from a file and holds events and strides only; "
                "simulate again with the same seed for trajectories"
            )
        return self.model

    def state(self, t_s: np.ndarray | None = None) -> SensorState:
        """True kinematics of the *device* at true times ``t_s`` (default: its samples).

        Rotation, angular rate and specific force are those of the device's own frame
        (the nominal mounting frame turned by the device's misalignment); position,
        velocity and acceleration are the sensor centre's, earth frame.
        """
        t = self.sample_times_s() if t_s is None else np.asarray(t_s, dtype=np.float64)
        st = evaluate_leg(self._need_model(), t)
        r_mis = misalignment_matrix(self.device)
        return SensorState(
            t_s=st.t_s,
            position_m=st.position_m,
            velocity_m_s=st.velocity_m_s,
            acceleration_m_s2=st.acceleration_m_s2,
            rotation=st.rotation @ r_mis,
            angular_rate_rad_s=st.angular_rate_rad_s @ r_mis,
            specific_force_m_s2=st.specific_force_m_s2 @ r_mis,
        )

    def orientation_quat(self, t_s: np.ndarray | None = None) -> np.ndarray:
        """``(n, 4)`` scalar-first device orientation (device to earth) at ``t_s``."""
        return matrix_to_quat(self.state(t_s).rotation)

    def plate_state(self, t_s: np.ndarray) -> SensorState:
        """Kinematics of the plate (nominal sensor frame, no misalignment)."""
        return evaluate_leg(self._need_model(), np.asarray(t_s, dtype=np.float64))


@dataclass(frozen=True)
class TrialTruth:
    """The truth of one trial (both legs, mocap timing, the walk)."""

    subject: str
    trial: str
    group: str
    paretic_side: str
    mount: str
    floor: str
    leading_side: str
    walk_length_m: float
    step_scale: float
    stand_start_s: float
    stand_end_s: float
    duration_s: float
    mocap_offset_s: float
    mocap_fs_hz: float
    capture_box_m: np.ndarray
    legs: Mapping[str, LegTruth]


@dataclass(frozen=True)
class SimTrial:
    """A simulated trial: what the files hold (``trial``), the truth, and the raw rows.

    ``raw[side]`` is exactly what the IMU file holds, duplicated rows included;
    ``trial``'s legs are those rows with exact duplicates removed (as a reader repairs
    them; ``row_index`` names the file row of every sample).
    """

    trial: Trial
    truth: TrialTruth
    raw: Mapping[str, DeviceOutput]


def _leg_recording(
    out: DeviceOutput, side: str, subject: str, trial: str, device: DeviceParams, mount: str
) -> LegRecording:
    first = np.concatenate([[True], np.diff(out.sample_index) != 0])
    rows = np.flatnonzero(first)
    n_dup = int(out.sample_index.size - rows.size)
    gaps = []
    kept = out.sample_index[rows]
    jumps = np.flatnonzero(np.diff(kept) > 1)
    for i in jumps:
        gaps.append((int(rows[i + 1]), int(kept[i + 1] - kept[i] - 1)))
    report = ReadReport(
        n_rows=int(out.sample_index.size),
        n_duplicates_removed=n_dup,
        gaps=tuple(gaps),
        units={"acc": "m_s2", "gyr": "rad_s"},
        notes=("simulated",),
    )
    plain = n_dup == 0
    return LegRecording(
        acc_m_s2=out.acc_m_s2 if plain else out.acc_m_s2[rows],
        gyr_rad_s=out.gyr_rad_s if plain else out.gyr_rad_s[rows],
        fs_nominal_hz=device.fs_nominal_hz,
        side=side,
        time_s=None if out.time_s is None else (out.time_s if plain else out.time_s[rows]),
        row_index=None if plain else rows,
        subject=subject,
        trial=trial,
        device=device.device_id,
        report=report,
        mount=mount,
    )


def _with_marker_gaps(
    mocap: MocapRecording, config: TrialConfig, rng: np.random.Generator
) -> MocapRecording:
    """Occlude single markers now and then (:attr:`TrialConfig.marker_gap_rate_hz`)."""
    if config.marker_gap_rate_hz <= 0.0:
        return mocap
    pos = mocap.positions_m.copy()
    n_frames, n_markers = pos.shape[:2]
    dur_s = n_frames / mocap.fs_hz
    for m in range(n_markers):
        for _ in range(int(rng.poisson(config.marker_gap_rate_hz * dur_s))):
            start = int(rng.integers(0, n_frames))
            length = int(round(rng.uniform(0.02, config.marker_gap_max_s) * mocap.fs_hz))
            pos[start : start + max(1, length), m] = np.nan
    return replace(mocap, positions_m=pos)


def simulate_trial(
    subject: SubjectParams,
    devices: Mapping[str, DeviceParams],
    config: TrialConfig,
    rng: np.random.Generator,
) -> SimTrial:
    """Simulate one straight walk of a bracelet pair with mocap.

    Parameters
    ----------
    subject:
        The wearer.
    devices:
        ``{"left": DeviceParams, "right": DeviceParams}``.
    config:
        The trial's recording set-up (mount, floor, noise and error switches, mocap).
    rng:
        Generator; independent streams for the gait, each device and the mocap are
        spawned from it, so switching noise or device errors off leaves the walk itself
        unchanged.

    Returns
    -------
    SimTrial
    """
    rng_plan, rng_left, rng_right, rng_mocap = rng.spawn(4)
    plan = plan_walk(subject, config, rng_plan)
    models = {side: build_leg_model(plan, side, subject, config) for side in ("left", "right")}
    legs = {}
    raw = {}
    truths = {}
    t_last = 0.0
    applied = {
        side: devices[side].applied(device_errors=config.device_errors, noise=config.noise)
        for side in ("left", "right")
    }
    for side, r in (("left", rng_left), ("right", rng_right)):
        dev = applied[side]
        n = int(np.floor(plan.t_end_s * dev.fs_effective_hz)) + 1
        t = sample_times_s(n, dev.fs_effective_hz)
        st = evaluate_leg(models[side], t)
        out = apply_device(st.specific_force_m_s2, st.angular_rate_rad_s, dev, r)
        raw[side] = out
        legs[side] = _leg_recording(out, side, subject.subject, config.trial, dev, config.mount)
        t_last = max(t_last, t[-1])
    mocap, tracks = record_mocap(models, t_last, config, rng_mocap, noise=config.noise)
    # the lab's imperfections, from their own stream (the draws above keep theirs)
    (rng_lab,) = rng.spawn(1)
    offset_stated = config.mocap_offset_s
    if config.noise:
        offset_stated += float(
            np.clip(config.mocap_sync_sd_s * rng_lab.standard_normal(), -0.05, 0.05)
        )
        mocap = _with_marker_gaps(mocap, config, rng_lab)
    mfs = config.mocap_fs_hz
    for side in ("left", "right"):
        lp = plan.legs[side]
        dev = applied[side]
        model = models[side]
        out = raw[side]
        ic = lp.ic_s
        ic_pos = evaluate_leg(model, ic).position_m
        d = np.diff(ic_pos, axis=0)
        fp = lp.footprint_m[1:]
        dfp = np.diff(fp, axis=0)
        row_t = out.sample_index / dev.fs_effective_hz
        pos = np.clip(np.searchsorted(row_t, ic), 1, row_t.size - 1)
        ic_row = np.where(np.abs(row_t[pos - 1] - ic) <= np.abs(row_t[pos] - ic), pos - 1, pos)
        names = marker_names(side)
        cols = [mocap.marker_names.index(m) for m in names]
        seen = tracks[side].visible & np.isfinite(mocap.positions_m[:, cols]).all(axis=2)
        # the plate's pose needs three markers (a fourth occluded one is rebuilt)
        vis = tracks[side].visible.all(axis=1) & (seen.sum(axis=1) >= 3)
        j0 = np.floor((ic[:-1] + config.mocap_offset_s) * mfs).astype(int)
        j1 = np.ceil((ic[1:] + config.mocap_offset_s) * mfs).astype(int)
        inside = np.array(
            [
                bool(a >= 0 and b < vis.size and vis[a : b + 1].all())
                for a, b in zip(j0, j1, strict=True)
            ],
            dtype=bool,
        )
        sw = lp.ic_s - lp.to_s
        u = np.linspace(*TOE_CLEARANCE_WINDOW, 41)
        tt = lp.to_s[:, None] + u[None, :] * sw[:, None]
        mtc = toe_tip_height(model, tt.ravel()).reshape(tt.shape).min(axis=1)
        truths[side] = LegTruth(
            side=side,
            mount=config.mount,
            device_id=dev.device_id,
            device=dev,
            n_samples=out.n_samples,
            row_sample_index=out.sample_index,
            ic_time_s=ic,
            ic_sample=ic * dev.fs_effective_hz,
            ic_row=ic_row.astype(np.int64),
            to_time_s=lp.to_s,
            ho_time_s=lp.ho_s,
            ff_time_s=lp.ff_s,
            ic_position_m=ic_pos,
            stride_length_m=np.linalg.norm(d, axis=1),
            stride_length_horizontal_m=np.linalg.norm(d[:, :2], axis=1),
            foot_stride_length_m=np.linalg.norm(dfp, axis=1),
            foot_stride_length_horizontal_m=np.linalg.norm(dfp, axis=1),
            stride_time_s=np.diff(ic),
            stance_time_s=lp.to_s[1:] - ic[:-1],
            swing_time_s=ic[1:] - lp.to_s[1:],
            stride_in_capture=inside,
            min_toe_clearance_m=mtc,
            model=model,
        )
    links = {
        side: MocapLink(markers=marker_names(side), offset_s=offset_stated)
        for side in ("left", "right")
    }
    trial = Trial(
        subject=subject.subject,
        trial=config.trial,
        left=legs["left"],
        right=legs["right"],
        mocap=mocap,
        mocap_links=links,
        group=subject.group,
        paretic_side=subject.paretic_side,
        walkway_length_m=config.walk_length_m,
        loop=False,
    )
    truth = TrialTruth(
        subject=subject.subject,
        trial=config.trial,
        group=subject.group,
        paretic_side=subject.paretic_side,
        mount=config.mount,
        floor=config.floor,
        leading_side=plan.leading_side,
        walk_length_m=plan.walk_length_m,
        step_scale=plan.step_scale,
        stand_start_s=config.stand_start_s,
        stand_end_s=config.stand_end_s,
        duration_s=plan.t_end_s,
        mocap_offset_s=config.mocap_offset_s,
        mocap_fs_hz=config.mocap_fs_hz,
        capture_box_m=capture_box(config),
        legs=truths,
    )
    return SimTrial(trial=trial, truth=truth, raw=raw)
