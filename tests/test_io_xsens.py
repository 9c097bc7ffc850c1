"""Xsens MT Manager exports and gaittoolbox CSVs: the real files of neura-sparse-sample,
synthetic files with known defects (hypothesis round trips), and bad input."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from pipeline.errors import InputError
from pipeline.io import FORMATS, detect_format, read_imu
from pipeline.io.xsens import gyro_unit_by_orientation
from tests.conftest import shared_file

SEGMENTS = ("L_Foot", "R_Foot", "L_LowLeg", "R_LowLeg", "L_LowLeg2", "R_LowLeg2")
PROPS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
XSENS_HEAD = (
    "// Start Time: Unknown\n// Update Rate: {rate}Hz\n// Filter Profile: human (46.1)\n"
    "// Option Flags: AHS Disabled ICC Disabled \n// Firmware Version: 4.3.4\n"
)
XSENS_COLS = [
    "PacketCounter",
    "SampleTimeFine",
    "Acc_X",
    "Acc_Y",
    "Acc_Z",
    "Gyr_X",
    "Gyr_Y",
    "Gyr_Z",
    "Mag_X",
    "Mag_Y",
    "Mag_Z",
    "Quat_q0",
    "Quat_q1",
    "Quat_q2",
    "Quat_q3",
]


def _serials():
    return pd.read_csv(shared_file("neura-sparse-sample/rawimu/serials.csv")).set_index("segment")


def _walk(n: int, rng: np.random.Generator, fs: float = 100.0):
    """A sensor resting then turning: gravity-consistent acc, gyr (rad/s), quaternions."""
    t = np.arange(n) / fs
    rate = np.zeros((n, 3))
    rate[n // 4 :, 1] = 2.0 * np.sin(2 * np.pi * 1.0 * t[n // 4 :])
    rate[n // 4 :, 2] = 0.8
    rot = [Rotation.identity()]
    for k in range(1, n):
        rot.append(rot[-1] * Rotation.from_rotvec(rate[k] / fs))
    rot = Rotation.concatenate(rot)
    acc = rot.inv().apply([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.02, (n, 3))
    q = rot.as_quat()[:, [3, 0, 1, 2]]  # scalar first, as Xsens writes it
    return acc, rate, q


def _xsens_text(acc, gyr, quat, counter, *, rate="100.0", sep=",", times=None) -> str:
    lines = [XSENS_HEAD.format(rate=rate).rstrip("\n"), sep.join(XSENS_COLS)]
    for k in range(acc.shape[0]):
        cells = [
            str(int(counter[k])),
            "" if times is None else str(int(times[k])),
            *(repr(float(v)) for v in acc[k]),
            *(repr(float(v)) for v in gyr[k]),
            "0.98",
            "-0.33",
            "-0.15",
            *(repr(float(v)) for v in quat[k]),
        ]
        lines.append(sep.join(cells))
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- real files


@pytest.mark.parametrize("segment", SEGMENTS)
def test_real_xsens_exports_read_with_rate_units_and_no_gap(segment):
    row = _serials().loc[segment]
    path = shared_file(f"neura-sparse-sample/rawimu/{row['raw_file']}")
    assert detect_format(path) == "xsens"
    rec = read_imu(path)
    raw = pd.read_csv(path, comment="/")
    assert rec.n_samples == rec.report.n_rows == len(raw) == 2503
    assert rec.fs_nominal_hz == 100.0  # from '// Update Rate: 100.0Hz'
    assert rec.time_s is None  # SampleTimeFine is empty in these exports
    assert rec.report.gaps == () and rec.report.n_duplicates_removed == 0
    assert (np.diff(raw["PacketCounter"]) == 1).all()
    units = dict(rec.report.units)
    assert units["acc"] == "m_s2" and units["gyr"] == "rad_s"
    notes = " ".join(rec.report.notes)
    assert "gravity check" in notes and "(ok)" in notes
    assert "orientation quaternions: rad/s" in notes
    # m/s^2 and rad/s are taken as they stand: values are the file's
    np.testing.assert_array_equal(rec.acc_m_s2, raw[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy())
    np.testing.assert_array_equal(rec.gyr_rad_s, raw[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy())
    # gravity: the quietest samples read about 9.8 m/s^2 (standing at the start)
    still = np.linalg.norm(rec.acc_m_s2[:500], axis=1)
    assert 9.6 < np.median(still) < 10.1


@pytest.mark.parametrize("segment", SEGMENTS)
def test_real_gaittoolbox_csv_is_the_cut_of_its_raw_export(segment):
    row = _serials().loc[segment]
    cut_path = shared_file(f"neura-sparse-sample/imu/S02-Trial-Walk-1-{segment}.csv")
    assert detect_format(cut_path) == "gaittoolbox"
    cut = read_imu(cut_path)
    raw = read_imu(shared_file(f"neura-sparse-sample/rawimu/{row['raw_file']}"))
    first = int(row["first_raw_row"])
    assert cut.n_samples == 955 and cut.fs_nominal_hz == 100.0
    np.testing.assert_array_equal(cut.acc_m_s2, raw.acc_m_s2[first : first + 955])
    np.testing.assert_array_equal(cut.gyr_rad_s, raw.gyr_rad_s[first : first + 955])
    notes = " ".join(cut.report.notes)
    assert "1120,2074" in notes and "gaps cannot be detected" in notes


def test_real_export_refuses_another_nominal_rate():
    row = _serials().loc["L_Foot"]
    path = shared_file(f"neura-sparse-sample/rawimu/{row['raw_file']}")
    assert read_imu(path, fs_nominal_hz=100.0).fs_nominal_hz == 100.0
    with pytest.raises(InputError, match=r"Update Rate.*says 100 Hz.*120 Hz"):
        read_imu(path, fs_nominal_hz=120.0)


def test_formats_are_listed_for_the_manifest():
    assert {"xsens", "gaittoolbox"} <= set(FORMATS)


# --------------------------------------------------------------------------- round trips


@PROPS
@given(
    n=st.integers(60, 160),
    start=st.integers(0, 65535),
    drops=st.sets(st.integers(5, 35), max_size=4),
    dups=st.sets(st.integers(1, 39), max_size=3),
    sep=st.sampled_from([",", "\t", ";"]),
    seed=st.integers(0, 2**16),
)
def test_xsens_round_trip_with_gaps_duplicates_and_counter_wrap(
    tmp_path, n, start, drops, dups, sep, seed
):
    rng = np.random.default_rng(seed)
    acc, gyr, quat = _walk(n, rng)
    counter = (start + np.arange(n)) % 65536  # wraps from 65535 to 0 somewhere, or not
    keep = np.ones(n, bool)
    keep[sorted(drops)] = False  # lost samples: the counter skips
    order = np.flatnonzero(keep)
    rows = []
    for i in order:
        rows.append(i)
        if i in dups:
            rows.append(i)  # a repeated write: same counter and values
    rows = np.array(rows)
    path = tmp_path / "export.txt"
    path.write_text(
        _xsens_text(acc[rows], gyr[rows], quat[rows], counter[rows], sep=sep), encoding="utf-8"
    )
    rec = read_imu(path, side="right")
    assert detect_format(path) == "xsens"
    assert rec.fs_nominal_hz == 100.0 and rec.side == "right"
    assert rec.report.n_rows == rows.size
    assert rec.report.n_duplicates_removed == sum(1 for i in order if i in dups)
    # every lost sample is put back: the recording is on the uniform grid again
    assert rec.n_samples == order[-1] - order[0] + 1
    assert rec.report.n_missing == int((~keep[order[0] : order[-1] + 1]).sum())
    real = rec.rows() >= 0
    np.testing.assert_array_equal(rec.acc_m_s2[real], acc[order])
    np.testing.assert_array_equal(rec.gyr_rad_s[real], gyr[order])
    # file rows: the first kept copy of each sample
    file_rows = [k for k, i in enumerate(rows) if k == 0 or rows[k - 1] != i]
    np.testing.assert_array_equal(rec.rows()[real], file_rows)


@PROPS
@given(
    n=st.integers(60, 150),
    fs=st.sampled_from([50.0, 100.0, 120.0]),
    seed=st.integers(0, 2**16),
)
def test_gaittoolbox_round_trip(tmp_path, n, fs, seed):
    rng = np.random.default_rng(seed)
    acc, gyr, quat = _walk(n, rng, fs)
    head = f"// fs={fs:g} nSamples={n}\n// frame=world\n// origFName=x\n// idx=11,{10 + n}\n"
    cols = "ori_1,ori_2,ori_3,ori_4,acc_1,acc_2,acc_3,gyr_1,gyr_2,gyr_3,mag_1,mag_2,mag_3\n"
    body = "".join(
        ",".join(repr(float(v)) for v in (*quat[k], *acc[k], *gyr[k], 0.6, -0.2, 0.7)) + "\n"
        for k in range(n)
    )
    path = tmp_path / "seg.csv"
    path.write_text(head + cols + body, encoding="utf-8")
    rec = read_imu(path)
    assert detect_format(path) == "gaittoolbox"
    assert rec.fs_nominal_hz == fs and rec.n_samples == n
    np.testing.assert_array_equal(rec.acc_m_s2, acc)
    np.testing.assert_array_equal(rec.gyr_rad_s, gyr)


@PROPS
@given(seed=st.integers(0, 2**16), fs=st.sampled_from([60.0, 100.0, 400.0]))
def test_gyro_unit_by_orientation_tells_rad_from_deg(seed, fs):
    rng = np.random.default_rng(seed)
    _, gyr, quat = _walk(300, rng, fs)
    assert gyro_unit_by_orientation(quat, gyr, fs)[0] == "rad_s"
    assert gyro_unit_by_orientation(quat, np.rad2deg(gyr), fs)[0] == "deg_s"
    # scalar-last quaternions give the same angles
    assert gyro_unit_by_orientation(quat[:, [1, 2, 3, 0]], gyr, fs)[0] == "rad_s"
    still = np.tile(quat[:1], (300, 1))
    assert gyro_unit_by_orientation(still, gyr * 0, fs)[0] is None


def test_xsens_in_deg_s_is_refused_naming_the_option_and_read_with_it(tmp_path, rng):
    acc, gyr, quat = _walk(200, rng)
    path = tmp_path / "deg.txt"
    path.write_text(_xsens_text(acc, np.rad2deg(gyr), quat, np.arange(200)), encoding="utf-8")
    with pytest.raises(InputError, match=r"deg.txt.*as if they were in deg_s.*gyr_unit='deg_s'"):
        read_imu(path)
    rec = read_imu(path, gyr_unit="deg_s")
    np.testing.assert_allclose(rec.gyr_rad_s, gyr, rtol=1e-12, atol=1e-15)


def test_xsens_in_g_is_refused_by_gravity(tmp_path, rng):
    acc, gyr, quat = _walk(400, rng)
    path = tmp_path / "g.txt"
    path.write_text(_xsens_text(acc / 9.81, gyr, quat, np.arange(400)), encoding="utf-8")
    with pytest.raises(InputError, match=r"g.txt.*accelerometer unit.*looks like g.*acc_unit"):
        read_imu(path)
    assert dict(read_imu(path, acc_unit="g").report.units)["acc"] == "g"


def test_xsens_sample_time_fine_gives_time_stamps_across_its_wrap(tmp_path, rng):
    n = 150
    acc, gyr, quat = _walk(n, rng)
    ticks = (2**32 - 50 * 100 + np.arange(n) * 100) % 2**32  # 10 ms steps, wraps at 50
    path = tmp_path / "stf.txt"
    path.write_text(_xsens_text(acc, gyr, quat, np.arange(n), times=ticks), encoding="utf-8")
    rec = read_imu(path)
    np.testing.assert_allclose(rec.time_s, np.arange(n) * 0.01, atol=1e-12)
    assert any("SampleTimeFine" in x and "wraps" in x for x in rec.report.notes)


# --------------------------------------------------------------------------- bad input


def _good(rng, n=60) -> str:
    acc, gyr, quat = _walk(n, rng)
    return _xsens_text(acc, gyr, quat, np.arange(n))


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def _set_cell(text: str, line: int, cell: int, value: str) -> str:
    lines = text.split("\n")
    cells = lines[line - 1].split(",")
    cells[cell] = value
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines)


def _one_line(exc: pytest.ExceptionInfo, name: str) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and name in msg
    return msg


@pytest.mark.parametrize(
    "edit, pattern",
    [
        (
            lambda t: t.replace("Acc_Y", "FreeAcc_Y"),
            r"line 6, column 'Acc_Y'.*export the calibrated",
        ),
        (lambda t: t.replace("100.0Hz", "fastHz"), r"line 2: the update rate"),
        (lambda t: t.replace("100.0Hz", "0Hz"), r"line 2: the update rate '0'"),
        (lambda t: t.replace("\n12,,", "\n12,,x", 1), r"line 19, column 'Acc_X': cannot read 'x"),
        (lambda t: t.replace("\n12,,", "\n12.5,,", 1), r"line 19, column 'PacketCounter'.*integer"),
        (lambda t: t.replace("\n13,", "\n12,", 1), r"line 20.*PacketCounter.*repeats"),
        (lambda t: t.replace("\n12,,", "\n12,77,", 1), r"line 7, column 'SampleTimeFine': empty"),
        (lambda t: t.replace("Gyr_Z", "Gyr_Y"), r"line 6, column 'Gyr_Y': column appears twice"),
    ],
)
def test_xsens_bad_input_is_one_line_naming_file_line_and_fix(tmp_path, rng, edit, pattern):
    path = tmp_path / "bad.txt"
    path.write_text(edit(_good(rng)), encoding="utf-8")
    with pytest.raises(InputError) as exc:
        read_imu(path, fmt="xsens")
    assert re.search(pattern, _one_line(exc, "bad.txt")), str(exc.value)


def test_xsens_comments_only_and_decimal_commas(tmp_path, rng):
    path = tmp_path / "c.txt"
    path.write_text(XSENS_HEAD.format(rate="100.0"), encoding="utf-8")
    with pytest.raises(InputError, match=r"c.txt.*only '//' comment lines"):
        read_imu(path, fmt="xsens")
    text = _good(rng).replace(",", "\t")
    lines = text.split("\n")
    lines[8] = lines[8].replace(".", ",", 1)
    path.write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(InputError, match=r"c.txt', line 9: a comma in a tab-separated export"):
        read_imu(path)


@pytest.mark.parametrize(
    "edit, pattern",
    [
        (
            lambda t: t.replace("nSamples=60", "nSamples=61"),
            r"line 1: nSamples=61 but the file holds 60",
        ),
        (lambda t: t.replace("fs=100", "fs=-1"), r"line 1: fs='-1' is not a positive number"),
        (lambda t: t.replace("acc_2", "acc_two"), r"line 5, column 'acc_2': column missing"),
        (lambda t: _set_cell(t, 6, 4, "nan"), r"line 6, column 'acc_1': value nan is not finite"),
    ],
)
def test_gaittoolbox_bad_input(tmp_path, rng, edit, pattern):
    acc, gyr, quat = _walk(60, rng)
    head = "// fs=100 nSamples=60\n// frame=world\n// origFName=x\n// idx=1,60\n"
    cols = "ori_1,ori_2,ori_3,ori_4,acc_1,acc_2,acc_3,gyr_1,gyr_2,gyr_3\n"
    body = "".join(
        ",".join(repr(float(v)) for v in (*quat[k], *acc[k], *gyr[k])) + "\n" for k in range(60)
    )
    read_imu(_write(tmp_path / "good.csv", head + cols + body))  # the unedited file reads
    path = _write(tmp_path / "bad.csv", edit(head + cols + body))
    with pytest.raises(InputError) as exc:
        read_imu(path, fmt="gaittoolbox")
    assert re.search(pattern, _one_line(exc, "bad.csv")), str(exc.value)
