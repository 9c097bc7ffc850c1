"""The C3D reader on a file written by another program (gaittoolbox's btk exporter), and
the rule that tells markers from the other things C3D stores as points."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from pipeline.io import read_mocap
from pipeline.io.mocap import mocap_file_rate
from pipeline.io.mocap_c3d import classify_points
from tests.conftest import shared_file

C3D = "neura-sparse-sample/S02-Trial-Walk-1-vicon.c3d"
JOINTS = ("MIDPEL", "LFEP", "LFEO", "LTIO", "LTOE", "RFEP", "RFEO", "RTIO", "RTOE")
ANGLES = ("PelvisAngles", "LHipAngles", "RHipAngles", "LKneeAngles", "RKneeAngles")
SEGMENTS = ("RPV", "LTH", "RTH", "LSK", "RSK", "LFT", "RFT")


def test_real_c3d_names_units_rate_and_frames():
    path = shared_file(C3D)
    m = read_mocap(path)
    assert m.marker_names == JOINTS
    assert m.fs_hz == 100.0 and mocap_file_rate(path) == 100.0
    assert m.n_frames == 2503
    np.testing.assert_allclose(m.time_s[:3], [0.0, 0.01, 0.02])
    # mm in the file, metres here: ankle joint centres 3 to 27 cm above the floor, the
    # pelvis near 0.8-0.9 m, the walk about 4.4 m long in y
    ankle_z = m.marker("LTIO")[:, 2]
    assert 0.02 < np.nanmin(ankle_z) < 0.05 and 0.2 < np.nanmax(ankle_z) < 0.3
    assert 0.75 < np.nanmedian(m.marker("MIDPEL")[:, 2]) < 0.95
    assert 4.0 < np.ptp(m.marker("MIDPEL")[:, 1]) < 5.0
    assert not np.isnan(m.positions_m).any()


def test_real_c3d_leaves_out_angles_and_segment_axes_and_names_them():
    m = read_mocap(shared_file(C3D))
    notes = " ".join(m.notes)
    for name in ANGLES:
        assert name not in m.marker_names and name in notes
    assert "ANGLES" in notes
    for seg in SEGMENTS:
        for axis in "XYZ":
            assert f"q{seg}{axis}" not in m.marker_names and f"q{seg}{axis}" in notes
    assert "11 points left out" in notes and "21 points left out" in notes
    with pytest.raises(Exception, match="no marker 'PelvisAngles'"):
        m.marker("PelvisAngles")


def test_real_c3d_agrees_with_the_toolbox_csv_cut_from_it():
    """CSV row k is C3D frame 1119 + k, m against mm, and the CSV's world frame is the
    C3D's turned by 1.18 deg (the toolbox's Vicon-to-world calibration)."""
    m = read_mocap(shared_file(C3D))
    csv = pd.read_csv(shared_file("neura-sparse-sample/vicon/S02-Trial-Walk-1.csv"), comment="/")
    names = ("LFEO", "LTIO", "LTOE", "RFEO", "RTIO", "RTOE")
    a = np.vstack([m.marker(k)[1119 : 1119 + len(csv)] for k in names])
    b = np.vstack([csv[[f"{k}_1", f"{k}_2", f"{k}_3"]].to_numpy() for k in names])
    rot, _ = Rotation.align_vectors(b, a)
    assert abs(np.degrees(rot.magnitude()) - 1.18) < 0.01
    assert np.abs(rot.apply(a) - b).max() < 1e-6  # float32 mm in the C3D


def test_classify_points_axis_triads_type_groups_and_markers(rng):
    n = 50
    origin = rng.normal(0, 1, (n, 3))
    rot = Rotation.random(n, random_state=3)
    tips = [origin + 0.0462 * rot.apply(np.eye(3)[k]) for k in range(3)]
    near = [origin + rng.normal(0, 0.05, 3) for _ in range(3)]  # rigid, not equidistant
    angles = rng.normal(0, 0.1, (n, 3))
    names = ("qSEGX", "qSEGY", "qSEGZ", "FOOTX", "FOOTY", "FOOTZ", "KneeAngles", "HEEL")
    pos = np.stack([*tips, *near, angles, origin], axis=1)
    kinds = classify_points(names, pos, {"ANGLES": {"value": ["KneeAngles"]}})
    assert [kinds[f"qSEG{a}"] for a in "XYZ"] == ["axis_triad"] * 3
    assert [kinds[f"FOOT{a}"] for a in "XYZ"] == ["marker"] * 3
    assert kinds["KneeAngles"] == "type_group:ANGLES" and kinds["HEEL"] == "marker"
    # a triad with a gap still classifies; a group named by TYPE_GROUPS counts too
    pos[5:9, 0] = np.nan
    kinds = classify_points(
        names, pos, {"TYPE_GROUPS": {"value": ["EMG"]}, "EMG": {"value": ["HEEL"]}}
    )
    assert kinds["qSEGX"] == "axis_triad" and kinds["HEEL"] == "type_group:EMG"
