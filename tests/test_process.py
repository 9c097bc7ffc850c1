"""The runtime as a whole: gaitcal process on real files, bouts, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import device_calibration, shared_file

from calib.cli import main
from pipeline.calibration import FittedValue, write_calibration
from pipeline.constants import GRAVITY_M_S2
from pipeline.io import read_imu, write_canonical_imu
from pipeline.params import LegParams
from pipeline.process import process_leg
from pipeline.study import STRIDE_COLUMNS, TRIAL_COLUMNS
from pipeline.types import LegRecording

FS = 256.0


def _walk(n_strides=6, rest_s=2.0, fs=FS, rng=None, amp=2.0):
    """A crude foot-like walk: rest, then cycles of 0.4 s stance (still) and 0.6 s swing
    (a forward acceleration pulse pair and a rotation), then rest. At ``amp=2`` the
    strides are 0.7 m long; at 1 the stance detector takes most of each swing for stance
    and the strides are 5 cm, too short for a walk (flagged ``implausible``)."""
    rng = np.random.default_rng(0) if rng is None else rng
    rest = int(rest_s * fs)
    st, sw = int(0.4 * fs), int(0.6 * fs)
    t = np.arange(sw) / fs
    fwd = amp * 6.0 * np.sin(2 * np.pi * t / (sw / fs))  # accelerate then decelerate
    acc, gyr = [np.tile([0, 0, GRAVITY_M_S2], (rest, 1))], [np.zeros((rest, 3))]
    for _ in range(n_strides):
        a = np.tile([0, 0, GRAVITY_M_S2], (sw, 1)).astype(float)
        a[:, 0] += fwd
        a[-3:, 2] += 25.0 * amp  # heel strike
        g = np.zeros((sw, 3))
        g[:, 1] = 0.5 * np.sin(2 * np.pi * t / (sw / fs))
        acc += [a, np.tile([0, 0, GRAVITY_M_S2], (st, 1))]
        gyr += [g, np.zeros((st, 3))]
    acc.append(np.tile([0, 0, GRAVITY_M_S2], (rest, 1)))
    gyr.append(np.zeros((rest, 3)))
    acc, gyr = np.vstack(acc), np.vstack(gyr)
    return acc + rng.normal(0, 0.02, acc.shape), gyr + rng.normal(0, 0.002, gyr.shape)


def _write(tmp_path, acc, gyr, name="walk.csv", fs=FS, device=""):
    rec = LegRecording(acc, gyr, fs, "left", device=device)
    path = tmp_path / name
    write_canonical_imu(rec, path)
    return path


def test_synthetic_walk_strides(tmp_path):
    acc, gyr = _walk()
    res = process_leg(acc, gyr, FS)
    assert res.strides.n == 5  # six heel strikes
    # the strike is a 3-sample step: jerkage peaks at its rise or its fall (noise picks)
    np.testing.assert_allclose(res.strides.duration_s, 1.0, atol=4 / FS)
    # from standing to standing: gait initiation and termination are flagged, and only
    # they (the issue calls unflagged start and end strides wrong)
    assert res.strides.flags == ("start", "", "", "", "end")


def test_process_cli_tables(tmp_path, capsys):
    path = _write(tmp_path, *_walk())
    out, summary = tmp_path / "s.csv", tmp_path / "t.csv"
    assert (
        main(
            [
                "process",
                str(path),
                "--fs",
                "256",
                "--out",
                str(out),
                "--summary",
                str(summary),
                "--plots",
                str(tmp_path / "plots"),
            ]
        )
        == 0
    )
    s = pd.read_csv(out, keep_default_na=False)
    assert list(s.columns) == STRIDE_COLUMNS
    assert list(pd.read_csv(summary).columns) == TRIAL_COLUMNS
    assert (s.stride == np.arange(len(s))).all()
    assert pd.read_csv(summary).fs_source.iloc[0] == "option"
    # per leg the trajectory and the jerkage, per trial the strides over time
    assert {f.name for f in (tmp_path / "plots").glob("*.png")} == {
        "walk_1_left_trajectory.png",
        "walk_1_left_jerkage.png",
        "walk_1_strides.png",
    }
    # exists without --force: refused, nothing changed
    before = out.read_bytes()
    assert main(["process", str(path), "--fs", "256", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_bytes() == before


def test_row_indices_refer_to_the_file_before_repair():
    """On the NGIMU file (duplicates dropped, gaps filled) i_start indexes the file's rows:
    the file's time stamp at that row equals the stride's start on the time-stamp clock."""
    path = shared_file("xio-gait-tracking/short_walk.csv")
    rec = read_imu(path)
    res = process_leg(rec.acc_m_s2, rec.gyr_rad_s, 398.313)
    rows = rec.rows()[res.strides.i_start]
    assert (rows >= 0).all()
    file_t = pd.read_csv(path).iloc[:, 0].to_numpy()
    np.testing.assert_allclose(file_t[rows], rec.time_s[res.strides.i_start], atol=1e-9)


def test_real_ngimu_loop_with_rate_from_timestamps(tmp_path):
    path = shared_file("xio-gait-tracking/short_walk.csv")
    out, summary = tmp_path / "s.csv", tmp_path / "t.csv"
    assert main(["process", str(path), "--out", str(out), "--summary", str(summary)]) == 0
    t = pd.read_csv(summary)
    assert t.fs_source.iloc[0] == "timestamps"
    assert t.fs_used_hz.iloc[0] == pytest.approx(398.31, abs=0.01)
    s = pd.read_csv(out, keep_default_na=False)
    assert len(s) >= 14  # a ~25 m loop of about 1.45 m strides
    trusted = s[s["stride_flags"] == ""]
    assert trusted.length_m.between(1.2, 1.8).all()


def test_real_ximu_straight_line():
    path = shared_file("ximu-gait-tracking/straightLine_CalInertialAndMag.csv")
    rec = read_imu(path, fs_nominal_hz=256)
    sl = slice(int(6 * FS), int(26 * FS))
    res = process_leg(rec.acc_m_s2[sl], rec.gyr_rad_s[sl], FS)
    assert res.strides.n == 12
    # the window opens and closes standing: the first and last stride are gait
    # initiation and termination, the others trusted
    assert res.strides.flags[0] == "start" and res.strides.flags[-1] == "end"
    assert res.strides.trusted[1:-1].all()
    # a straight line: every stride heads the same way
    d = np.diff(res.position_m[res.contacts, :2], axis=0)
    ang = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    assert np.ptp(ang) < 15


def test_bouts_are_processed_separately():
    a1, g1 = _walk(n_strides=5, rest_s=2.0)
    a2, g2 = _walk(n_strides=5, rest_s=6.0, rng=np.random.default_rng(1))
    acc, gyr = np.vstack([a1, a2]), np.vstack([g1, g2])
    res = process_leg(acc, gyr, FS, bout_rest_s=5.0)
    assert res.bouts.shape[0] == 2
    single = process_leg(a1, g1, FS)
    # the same strides as walk 1 alone, up to the rest level of |a|, which is estimated
    # over the whole recording and so moves a stance boundary by a sample here and there
    np.testing.assert_allclose(res.strides.length_m[:4], single.strides.length_m, atol=1e-3)
    # cut in the middle of the still period between the walks: the last stance of walk 1
    # (0.4 s) and its 2 s rest, then the 6 s rest of walk 2
    still = (len(a1) - int(2.4 * FS), len(a1) + int(6.0 * FS))
    assert abs(res.bouts[0, 1] - sum(still) / 2) < 0.2 * FS
    # the stride from the last contact of walk 1 to the first of walk 2 spans the rest
    assert res.strides.n == 9 and "edge" in res.strides.flags[4]


def test_bad_input_too_short_and_no_stance(tmp_path, capsys):
    acc, gyr = _walk()
    short = _write(tmp_path, acc[:200], gyr[:200], "short.csv")
    assert main(["process", str(short), "--fs", "256", "--out", str(tmp_path / "o.csv")]) == 2
    assert "too short" in capsys.readouterr().err
    rng = np.random.default_rng(3)
    shaking = _write(tmp_path, acc + rng.normal(0, 8.0, acc.shape), gyr, "shake.csv")
    assert main(["process", str(shaking), "--fs", "256", "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "no stance" in err and "stationary_threshold" in err
    assert not (tmp_path / "o.csv").exists()


def test_saturated_strides_are_flagged():
    acc, gyr = _walk()
    res = process_leg(acc, gyr, FS)
    i = res.strides.i_start[2] + int(0.5 * FS)  # mid-swing, away from any contact gate
    acc = acc.copy()
    acc[i, 2] = 16 * 9.80665
    res2 = process_leg(acc, gyr, FS)
    assert res2.strides.flags[2] == "saturated"
    assert res2.strides.flags[1] == ""


def test_calibration_for_other_devices(tmp_path, capsys):
    acc, gyr = _walk()
    path = _write(tmp_path, acc, gyr, device="")
    cal = device_calibration(
        "BR07-L",
        "left",
        257.0,
        1.02,
        defaults={"left": {"stationary_threshold_m_s2": FittedValue(0.6, None, "assumed")}},
    )
    cal_path = tmp_path / "cal.json"
    write_calibration(cal, cal_path)
    out = tmp_path / "o.csv"
    assert (
        main(
            ["process", str(path), "--fs", "256", "--calibration", str(cal_path), "--out", str(out)]
        )
        == 2
    )
    assert "--allow-other-devices" in capsys.readouterr().err
    assert (
        main(
            [
                "process",
                str(path),
                "--fs",
                "256",
                "--calibration",
                str(cal_path),
                "--allow-other-devices",
                "--out",
                str(out),
                "--summary",
                str(tmp_path / "t.csv"),
            ]
        )
        == 0
    )
    t = pd.read_csv(tmp_path / "t.csv")
    assert t.stationary_threshold_m_s2.iloc[0] == 0.6
    # a single recording named as the device the file knows gets that device's values
    args = ["process", str(path), "--calibration", str(cal_path), "--device", "BR07-L"]
    assert (
        main([*args, "--out", str(tmp_path / "d.csv"), "--summary", str(tmp_path / "dt.csv")]) == 0
    )
    t = pd.read_csv(tmp_path / "dt.csv")
    assert t.fs_used_hz.iloc[0] == 257.0 and t.fs_source.iloc[0] == "calibration"
    assert t.scale.iloc[0] == 1.02
    # a manifest names each leg's device: --device is refused there
    manifest = tmp_path / "manifest.csv"
    manifest.write_text(f"subject,trial,side,imu_path,fs_nominal_hz\nS,1,left,{path.name},256\n")
    assert main(["process", str(manifest), "--device", "X", "--out", str(tmp_path / "m.csv")]) == 2
    assert "device column" in capsys.readouterr().err
    assert not (tmp_path / "m.csv").exists()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "other/2"}))
    assert (
        main(
            [
                "process",
                str(path),
                "--fs",
                "256",
                "--calibration",
                str(bad),
                "--out",
                str(tmp_path / "o2.csv"),
            ]
        )
        == 2
    )
    assert "unknown calibration schema" in capsys.readouterr().err


def test_nan_run_is_refused_with_its_line(tmp_path):
    acc, gyr = _walk()
    path = _write(tmp_path, acc, gyr)
    lines = path.read_text().splitlines()
    for k in range(100, 105):
        cells = lines[k].split(",")
        cells[0] = "nan"
        lines[k] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    exe = Path(sys.executable).with_name("gaitcal")
    res = subprocess.run(
        [str(exe), "process", str(path), "--fs", "256", "--out", str(tmp_path / "o.csv")],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    assert "line 101" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_pipeline_defaults_follow_the_seed():
    p = LegParams()
    assert p.ahrs == "mahony" and p.zupt == "plain"
