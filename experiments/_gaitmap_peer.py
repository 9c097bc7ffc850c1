"""gaitmap 2.6 as a peer of ``real_recordings.py``: run in the interpreter that has gaitmap.

gaitmap 2.6 pins ``numpy<2.1`` and ``pandas<2.4``, which the project's own environment
does not keep (it has numpy 2.4 and pandas 3; the dev extra's pingouin needs
numpy>=2.2.2), so it lives in a separate environment (``.venv-peers``, the ``peers``
extra) and ``real_recordings.py`` calls this script there, with the recordings in an
``.npz`` file and the results back in another. It imports numpy, pandas and gaitmap only.

Usage: ``python _gaitmap_peer.py IN.npz OUT.npz``. ``IN`` holds, per leg key ``k``:
``k/acc`` (n, 3) m/s^2 and ``k/gyr`` (n, 3) rad/s in the sensor frame, ``k/fs`` (Hz),
``k/side`` (``left``/``right``) and ``k/mode``: ``rts`` (RTS-Kalman only), ``fsf`` (the
default pipeline too, data already in gaitmap's foot sensor frame) or ``align`` (the
default pipeline after gaitmap's own alignment to its sensor frame: gravity, PCA of the
gyroscope, forward sign). ``OUT`` holds ``k/rts_pos`` (n, 3) m, and for the pipeline
``k/pipe`` (m, 3): start, end (min_vel samples) and stride length (m); a failure is
``k/rts_error`` or ``k/pipe_error`` (text).

The methods, as gaitmap's documentation and its ``mad_gait_pipeline`` example use them:

- RTS-Kalman: :class:`gaitmap.trajectory_reconstruction.RtsKalman` with its defaults
  (ZUPTs where the gyroscope norm stays under 34 deg/s over 50 ms, level-walking update
  on) over the whole recording, initial orientation from gravity over the first 8
  samples (as ``RegionLevelTrajectory`` does).
- Default pipeline: ``align_dataset_to_gravity`` -> foot body frame -> ``BarthDtw`` ->
  ``RamppEventDetection`` -> ``StrideLevelTrajectory`` (per stride, from ``min_vel``) ->
  ``SpatialParameterCalculation``'s stride length.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pandas as pd

SF_ACC = ["acc_x", "acc_y", "acc_z"]
SF_GYR = ["gyr_x", "gyr_y", "gyr_z"]


def _frame(acc: np.ndarray, gyr_rad_s: np.ndarray) -> pd.DataFrame:
    d = np.hstack([acc, np.rad2deg(gyr_rad_s)])
    return pd.DataFrame(d, columns=SF_ACC + SF_GYR)


def rts(data: pd.DataFrame, fs: float) -> np.ndarray:
    from gaitmap.trajectory_reconstruction import RtsKalman
    from gaitmap.utils.rotations import get_gravity_rotation

    init = get_gravity_rotation(data[SF_ACC].iloc[:8].mean().to_numpy())
    k = RtsKalman(initial_orientation=init).estimate(data, sampling_rate_hz=fs)
    pos = k.position_[["pos_x", "pos_y", "pos_z"]].to_numpy()
    return pos[1:] if pos.shape[0] == data.shape[0] + 1 else pos


def pipeline(data: pd.DataFrame, fs: float, side: str, mode: str) -> np.ndarray:
    from gaitmap.event_detection import RamppEventDetection
    from gaitmap.parameters import SpatialParameterCalculation
    from gaitmap.preprocessing import sensor_alignment
    from gaitmap.stride_segmentation import BarthDtw
    from gaitmap.trajectory_reconstruction import StrideLevelTrajectory
    from gaitmap.utils.coordinate_conversion import (
        convert_left_foot_to_fbf,
        convert_right_foot_to_fbf,
    )

    sf = sensor_alignment.align_dataset_to_gravity(data, fs)
    if mode == "align":
        sf = sensor_alignment.PcaAlignment().align(sf).aligned_data_
        sf = (
            sensor_alignment.ForwardDirectionSignAlignment()
            .align(sf, sampling_rate_hz=fs)
            .aligned_data_
        )
    bf = convert_left_foot_to_fbf(sf) if side == "left" else convert_right_foot_to_fbf(sf)
    dtw = BarthDtw().segment(data=bf, sampling_rate_hz=fs)
    ed = RamppEventDetection().detect(data=bf, stride_list=dtw.stride_list_, sampling_rate_hz=fs)
    events = ed.min_vel_event_list_
    if len(events) == 0:
        return np.zeros((0, 3))
    traj = StrideLevelTrajectory().estimate(data=sf, stride_event_list=events, sampling_rate_hz=fs)
    spatial = SpatialParameterCalculation().calculate(
        stride_event_list=events,
        positions=traj.position_,
        orientations=traj.orientation_,
        sampling_rate_hz=fs,
    )
    par = spatial.parameters_
    joined = events.join(par[["stride_length"]], how="inner")
    return joined[["start", "end", "stride_length"]].to_numpy(dtype=np.float64)


def main(src: str, dst: str) -> int:
    warnings.simplefilter("ignore")
    inp = np.load(src, allow_pickle=False)
    keys = sorted({k.split("/")[0] for k in inp.files})
    out: dict[str, np.ndarray] = {}
    for key in keys:
        acc, gyr = inp[f"{key}/acc"], inp[f"{key}/gyr"]
        fs = float(inp[f"{key}/fs"])
        side, mode = str(inp[f"{key}/side"]), str(inp[f"{key}/mode"])
        data = _frame(acc, gyr)
        try:
            out[f"{key}/rts_pos"] = rts(data, fs)
        except Exception as exc:  # noqa: BLE001 - a peer's failure is reported, not fatal
            out[f"{key}/rts_error"] = np.array(f"{type(exc).__name__}: {exc}")
        if mode in ("fsf", "align"):
            try:
                out[f"{key}/pipe"] = pipeline(data, fs, side, mode)
            except Exception as exc:  # noqa: BLE001
                out[f"{key}/pipe_error"] = np.array(f"{type(exc).__name__}: {exc}")
        print(f"  gaitmap peer: {key} done", file=sys.stderr, flush=True)
    np.savez(dst, **out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
