"""IMU readers: the real recordings of ../shared/data, synthetic files with known defects,
the robust rate fit, the repairs, and every kind of bad input."""

from __future__ import annotations

import csv
import gzip

import numpy as np
import pandas as pd
import pytest

from pipeline.constants import DEG2RAD, STANDARD_GRAVITY_M_S2
from pipeline.errors import InputError
from pipeline.io import (
    analyse_packet_numbers,
    detect_format,
    drop_exact_duplicates,
    estimate_rate,
    fill_gaps,
    find_gaps,
    gravity_check,
    read_imu,
    write_canonical_imu,
)
from pipeline.types import LegRecording
from tests.conftest import shared_file

G = STANDARD_GRAVITY_M_S2
CANON_HEADER = "time_s,acc_x_g,acc_y_g,acc_z_g,gyr_x_deg_s,gyr_y_deg_s,gyr_z_deg_s"


def _write(path, text: str):
    path.write_text(text, encoding="utf-8")
    return path


def _consecutive_exact_repeats(values: np.ndarray) -> np.ndarray:
    """Rows equal in every column to the row before (computed here, independently of the reader)."""
    return np.concatenate(([False], (values[1:] == values[:-1]).all(axis=1)))


# --------------------------------------------------------------------------- NGIMU


def test_ngimu_real_file_duplicates_gaps_units_and_rate():
    path = shared_file("xio-gait-tracking/short_walk.csv")
    df = pd.read_csv(path)
    raw = df.to_numpy()
    rec = read_imu(path, fs_nominal_hz=400.0)
    rep = rec.report
    assert detect_format(path) == "ngimu"
    assert rep.n_rows == len(df) == 16539
    repeats = _consecutive_exact_repeats(raw)
    assert rep.n_duplicates_removed == int(repeats.sum()) > 0
    assert dict(rep.units)["acc"] == "g" and dict(rep.units)["gyr"] == "deg_s"

    # Gaps from the kept stamps, counted here from first principles.
    t_kept = raw[~repeats, 0]
    dt = np.diff(t_kept)
    med = np.median(dt)
    long = dt > 1.5 * med
    assert len(rep.gaps) == int(long.sum()) > 0
    assert rep.n_missing == int((np.rint(dt[long] / med) - 1).sum())
    assert rec.n_samples == len(t_kept) + rep.n_missing

    # Every kept sample is the file row it says, converted to SI.
    rows = rec.rows()
    kept = rows >= 0
    assert int((~kept).sum()) == rep.n_missing
    np.testing.assert_array_equal(rec.time_s[kept], raw[rows[kept], 0])
    np.testing.assert_array_equal(rec.acc_m_s2[kept], raw[rows[kept], 4:7] * G)
    np.testing.assert_array_equal(rec.gyr_rad_s[kept], raw[rows[kept], 1:4] * DEG2RAD)
    assert np.all(np.diff(rec.time_s) > 0)
    assert not np.isin(rows[kept], np.flatnonzero(repeats)).any()

    # Gravity at rest after the g -> m/s^2 conversion.
    check = gravity_check(rec.acc_m_s2, 400.0)
    assert check.verdict == "ok"
    assert abs(check.rest_norm_m_s2 - G) < 0.05 * G

    # Effective rate: the robust fit agrees with the span of the filled uniform grid and
    # is below the nominal 400 Hz (median step 2.5105 ms).
    est = estimate_rate(t_kept)
    assert est.n_gaps == len(rep.gaps)
    assert est.median_dt_s == pytest.approx(med)
    grid_rate = (rec.n_samples - 1) / (rec.time_s[-1] - rec.time_s[0])
    assert est.fs_hz == pytest.approx(grid_rate, rel=1e-4)
    assert 395.0 < est.fs_hz < 400.0


def test_ngimu_duplicate_stamp_with_other_values_is_refused(tmp_path):
    head = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n"
    body = "0,0,0,0,0,0,1\n0.0025,0,0,0,0,0,1\n0.0025,0,0,0,0,0.1,1\n"
    path = _write(tmp_path / "ngimu.csv", head + body)
    with pytest.raises(
        InputError, match=r"line 4: .*0\.0025 repeats the row before \(line 3\) with other values"
    ):
        read_imu(path)


def test_ngimu_unknown_unit_names_column_and_option(tmp_path):
    head = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (mg),Accelerometer Y (mg),Accelerometer Z (mg)\n"
    path = _write(tmp_path / "ngimu.csv", head + "0,0,0,0,0,0,1\n")
    with pytest.raises(InputError, match=r"column 'Accelerometer X \(mg\)'.*acc_unit"):
        read_imu(path)


# --------------------------------------------------------------------------- x-IMU


XIMU = [
    "ximu-gait-tracking/straightLine_CalInertialAndMag.csv",
    "ximu-gait-tracking/stairsAndCorridor_CalInertialAndMag.csv",
    "ximu-gait-tracking/spiralStairs_CalInertialAndMag.csv",
]


@pytest.mark.parametrize("rel", XIMU)
def test_ximu_real_file_packet_counter_is_shared_and_no_sample_lost(rel):
    path = shared_file(rel)
    df = pd.read_csv(path)
    packets = df["Packet number"].to_numpy()
    steps = np.diff(packets)
    # The facts behind the reader's conclusion, computed from the file itself:
    # steps are 1, 2 or 3 only, and mostly alternate 2, 1 ...
    assert set(np.unique(steps)) == {1, 2, 3}
    alternating = np.mean((steps[:-1] + steps[1:]) == 3)
    assert alternating > 0.9
    # ... and the breaks of that alternation come at a 4 Hz beat of the 256 Hz inertial
    # stream: every 64 rows on average once the device has settled (second half).
    breaks = np.flatnonzero((steps[:-1] + steps[1:]) != 3)
    breaks = breaks[breaks > len(steps) // 2]
    starts = breaks[np.concatenate(([True], np.diff(breaks) > 2))]
    assert np.mean(np.diff(starts)) == pytest.approx(64.0, abs=0.5)

    rec = read_imu(path, fs_nominal_hz=256.0)
    analysis = analyse_packet_numbers(packets)
    assert analysis.mode == "interleaved"
    assert analysis.n_phase_flips == 0
    assert analysis.positions.size == 0
    assert rec.report.gaps == ()
    assert rec.n_samples == rec.report.n_rows == len(df)
    assert rec.time_s is None
    assert any("counts every packet" in n and "0 flips" in n for n in rec.report.notes)
    np.testing.assert_array_equal(rec.acc_m_s2, df.iloc[:, 4:7].to_numpy() * G)
    check = gravity_check(rec.acc_m_s2, 256.0)
    assert check.verdict == "ok"


def _ximu_packets(n_rows: int, lost: tuple[int, ...] = ()) -> np.ndarray:
    """Packet numbers of the inertial rows of a simulated x-IMU.

    Inertial packets at 256 Hz; a 128 Hz packet after every second one; one slow packet
    after every 64th inertial packet and a second one after every 256th. Inertial
    packets listed in ``lost`` are sent (numbered) but not logged.
    """
    numbers = []
    counter = 0
    for i in range(n_rows):
        numbers.append(counter)
        counter += 1
        if i % 2 == 1:
            counter += 1
        if i % 64 == 40:
            counter += 1
        if i % 256 == 100:
            counter += 1
    keep = np.ones(n_rows, bool)
    keep[list(lost)] = False
    return np.asarray(numbers, dtype=np.float64)[keep]


def test_packet_analysis_synthetic_stream_without_loss_has_no_gap():
    a = analyse_packet_numbers(_ximu_packets(3000))
    assert a.mode == "interleaved"
    assert a.n_phase_flips == 0 and a.positions.size == 0
    assert a.n_irregular > 0  # the slow packets do break the pattern


@pytest.mark.parametrize("lost", range(1000, 1008))
def test_packet_analysis_finds_one_lost_inertial_sample_in_any_phase(lost):
    a = analyse_packet_numbers(_ximu_packets(3000, lost=(lost,)))
    assert a.n_phase_flips == 1
    assert a.n_missing.tolist() == [1]
    # the row after the loss is the original row lost + 1, now at index lost
    assert a.positions.tolist() == [lost]


def test_packet_analysis_long_dropout_and_per_sample_counter():
    packets = _ximu_packets(3000, lost=tuple(range(1500, 1540)))
    a = analyse_packet_numbers(packets)
    assert a.positions.tolist() == [1500]
    assert abs(int(a.n_missing[0]) - 40) <= 1
    counter = np.delete(np.arange(500.0), [100, 101, 300])
    b = analyse_packet_numbers(counter)
    assert b.mode == "per-sample"
    assert b.positions.tolist() == [100, 298] and b.n_missing.tolist() == [2, 1]


def test_ximu_file_with_lost_sample_is_filled(tmp_path):
    packets = _ximu_packets(2000, lost=(777,))
    n = packets.size
    rng = np.random.default_rng(3)
    vals = rng.normal(size=(n, 9))
    head = (
        "Packet number,Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),"
        "Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g),"
        "Magnetometer X (G),Magnetometer Y (G),Magnetometer Z (G)\n"
    )
    body = "".join(
        f"{int(p)}," + ",".join(repr(v) for v in row) + "\n"
        for p, row in zip(packets, vals.tolist(), strict=True)
    )
    path = _write(tmp_path / "walk_CalInertialAndMag.csv", head + body)
    rec = read_imu(path)
    assert len(rec.report.gaps) == 1 and rec.report.n_missing == 1
    assert rec.n_samples == n + 1
    i = int(np.flatnonzero(rec.rows() < 0)[0])
    np.testing.assert_allclose(
        rec.gyr_rad_s[i], 0.5 * (vals[i - 1, 0:3] + vals[i, 0:3]) * DEG2RAD, rtol=1e-12
    )


# --------------------------------------------------------------------------- gaitmap


@pytest.mark.parametrize("leg", ["left", "right"])
def test_gaitmap_single_sensor_real_file(leg):
    path = shared_file(f"gaitmap-ms/imu_sample_ms_{leg}.csv")
    df = pd.read_csv(path, index_col=0)
    rec = read_imu(path, side=leg, fs_nominal_hz=102.4)
    assert detect_format(path) == "gaitmap"
    assert rec.n_samples == rec.report.n_rows == len(df) == 7000
    assert rec.report.gaps == () and rec.report.n_duplicates_removed == 0
    assert rec.subject == path.stem and rec.side == leg
    np.testing.assert_array_equal(rec.acc_m_s2, df[["acc_x", "acc_y", "acc_z"]].to_numpy())
    np.testing.assert_array_equal(
        rec.gyr_rad_s, df[["gyr_x", "gyr_y", "gyr_z"]].to_numpy() * DEG2RAD
    )
    # Walking throughout: the file's median |acc| is far from gravity, the quiet samples are not.
    assert np.median(np.linalg.norm(rec.acc_m_s2, axis=1)) > 1.5 * G
    check = gravity_check(rec.acc_m_s2, 102.4)
    assert check.verdict == "ok"
    assert abs(check.rest_norm_m_s2 - G) < 0.10 * G


def test_gaitmap_file_in_g_is_refused_naming_the_option(tmp_path):
    df = pd.read_csv(shared_file("gaitmap-ms/imu_sample_ms_left.csv"), index_col=0)
    df[["acc_x", "acc_y", "acc_z"]] /= G
    path = tmp_path / "in_g.csv"
    df.to_csv(path, float_format="%.17g")
    with pytest.raises(InputError, match=r"in_g\.csv.*acc_unit='g'.*--acc-unit"):
        read_imu(path)
    rec = read_imu(path, acc_unit="g")
    check = gravity_check(rec.acc_m_s2, 102.4)
    assert check.verdict == "ok"


def test_gaitmap_two_sensor_real_file_side_picks_sensor():
    path = shared_file("gaitmap-healthy/imu_sample_ic_stride.csv")
    df = pd.read_csv(path, header=[0, 1], index_col=0)
    left = read_imu(path, side="left", fs_nominal_hz=102.4)
    right = read_imu(path, side="right", fs_nominal_hz=102.4)
    explicit = read_imu(path, side="left", sensor="right_sensor")
    for rec, name in ((left, "left_sensor"), (right, "right_sensor"), (explicit, "right_sensor")):
        assert rec.n_samples == len(df) == 4053
        np.testing.assert_array_equal(
            rec.acc_m_s2, df[name][["acc_x", "acc_y", "acc_z"]].to_numpy()
        )
        np.testing.assert_array_equal(
            rec.gyr_rad_s, df[name][["gyr_x", "gyr_y", "gyr_z"]].to_numpy() * DEG2RAD
        )
        assert gravity_check(rec.acc_m_s2, 102.4).verdict == "ok"
    assert not np.array_equal(left.acc_m_s2, right.acc_m_s2)
    # hand-labelled stride borders beside it lie inside the recording
    borders = pd.read_csv(shared_file("gaitmap-healthy/stride_borders_sample_ic_stride.csv"))
    assert borders["end"].max() < left.n_samples


def _two_sensor_text(names=("a_sensor", "b_sensor"), first="") -> str:
    axes = ["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]
    row1 = [first] + [n for _ in axes for n in names]
    row2 = ["" if first == "" else "axis"] + [a for a in axes for _ in names]
    rng = np.random.default_rng(0)
    lines = [",".join(row1), ",".join(row2)]
    for i in range(200):
        acc = [0.0, 0.0, G] * len(names)
        gyr = rng.normal(size=3 * len(names)).tolist()
        lines.append(",".join([str(i)] + [repr(v) for v in acc + gyr]))
    return "\n".join(lines) + "\n"


def test_gaitmap_two_sensor_ambiguous_side_is_refused(tmp_path):
    path = _write(tmp_path / "two.csv", _two_sensor_text(first="sensor"))
    with pytest.raises(InputError, match=r"a_sensor, b_sensor.*sensor='NAME' \(--sensor NAME\)"):
        read_imu(path)
    rec = read_imu(path, sensor="b_sensor")
    assert rec.n_samples == 200
    with pytest.raises(InputError, match=r"no sensor 'c_sensor'"):
        read_imu(path, sensor="c_sensor")


def test_gaitmap_sample_counter_gap_is_filled(tmp_path):
    n = 300
    idx = np.delete(np.arange(n), [150, 151])
    acc = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, G) + 0.01 * np.arange(n)])[idx]
    gyr = np.column_stack([np.arange(n), -np.arange(n), np.ones(n)]).astype(float)[idx]
    df = pd.DataFrame(
        np.column_stack([idx + 5000, acc, gyr]),
        columns=["index", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"],
    )
    df["index"] = df["index"].astype(int)
    path = tmp_path / "gm.csv"
    df.to_csv(path)
    rec = read_imu(path)
    assert rec.report.gaps == ((150, 2),)
    assert rec.n_samples == n
    # the signals are linear in the sample index, so the interpolation restores them exactly
    np.testing.assert_allclose(rec.gyr_rad_s[:, 0], np.arange(n) * DEG2RAD, rtol=0, atol=1e-12)
    assert rec.rows()[150:152].tolist() == [-1, -1]
    assert rec.rows()[152] == 150


# --------------------------------------------------------------------------- canonical


def _recording(rng, n=400, with_time=True, fs=256.0):
    t = 10.0 + np.arange(n) / fs if with_time else None
    return LegRecording(
        acc_m_s2=rng.normal(size=(n, 3)) + [0, 0, G],
        gyr_rad_s=rng.normal(size=(n, 3)),
        fs_nominal_hz=fs,
        time_s=t,
    )


@pytest.mark.parametrize("with_time", [True, False])
def test_canonical_round_trip_si_is_exact(tmp_path, rng, with_time):
    rec = _recording(rng, with_time=with_time)
    path = tmp_path / "rec.csv"
    write_canonical_imu(rec, path)
    back = read_imu(path, fs_nominal_hz=256.0, side="right")
    np.testing.assert_array_equal(back.acc_m_s2, rec.acc_m_s2)
    np.testing.assert_array_equal(back.gyr_rad_s, rec.gyr_rad_s)
    if with_time:
        np.testing.assert_array_equal(back.time_s, rec.time_s)
    else:
        assert back.time_s is None
    assert back.side == "right" and back.fs_nominal_hz == 256.0
    with pytest.raises(InputError, match="output exists"):
        write_canonical_imu(rec, path)
    write_canonical_imu(rec, path, force=True)
    assert list(tmp_path.iterdir()) == [path]  # atomic: no temporary file left behind


def test_canonical_g_deg_s_columns(tmp_path, rng):
    rec = _recording(rng)
    path = tmp_path / "g.csv"
    write_canonical_imu(rec, path, acc_unit="g", gyr_unit="deg_s")
    header = path.read_text().splitlines()[0]
    assert header == CANON_HEADER
    back = read_imu(path)
    np.testing.assert_allclose(back.acc_m_s2, rec.acc_m_s2, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(back.gyr_rad_s, rec.gyr_rad_s, rtol=1e-15, atol=1e-15)
    assert dict(back.report.units)["acc"] == "g"


def test_canonical_time_gap_filled_on_the_uniform_grid(tmp_path):
    fs = 100.0
    n = 200
    t = np.arange(n) / fs
    acc = np.column_stack([t, 2 * t, np.full(n, G)])
    gyr = np.column_stack([np.sin(t), np.cos(t), t])
    drop = [50, 51, 52, 120]
    keep = np.setdiff1d(np.arange(n), drop)
    lines = ["time_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s"]
    for i in keep:
        lines.append(",".join(repr(float(v)) for v in (t[i], *acc[i], *gyr[i])))
        if i == 10:  # one exact duplicate row
            lines.append(lines[-1])
    path = _write(tmp_path / "gappy.csv", "\n".join(lines) + "\n")
    rec = read_imu(path)
    rep = rec.report
    assert rep.n_rows == keep.size + 1
    assert rep.n_duplicates_removed == 1
    assert rep.gaps == ((50 + 1, 3), (117 + 1, 1))  # file rows (the duplicate shifts them by one)
    assert rec.n_samples == n
    np.testing.assert_allclose(rec.time_s, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.acc_m_s2, acc, rtol=0, atol=1e-12)  # linear: restored exactly
    assert (rec.rows() < 0).sum() == 4


def test_canonical_sample_counter_drives_gaps(tmp_path):
    lines = ["sample,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s"]
    for s in [0, 1, 2, 5, 6, 7]:
        lines.append(f"{s},{s},0,9.8,0,0,0")
    rec = read_imu(_write(tmp_path / "s.csv", "\n".join(lines) + "\n"))
    assert rec.report.gaps == ((3, 2),)
    np.testing.assert_allclose(rec.acc_m_s2[:, 0], np.arange(8.0))


# --------------------------------------------------------------------------- rate fit


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_estimate_rate_recovers_known_rate_with_jitter_gaps_duplicates(seed):
    rng = np.random.default_rng(seed)
    fs_true = 256.0 * (1 + rng.uniform(-0.005, 0.005))
    offset = rng.uniform(-5, 5)
    n = 20000
    k = np.arange(n)
    lost = np.zeros(n, bool)
    for start in rng.choice(n - 10, size=60, replace=False):
        lost[start : start + rng.integers(1, 5)] = True
    lost[[0, -1]] = False
    k = k[~lost]
    t = offset + k / fs_true + rng.uniform(-0.15, 0.15, k.size) / fs_true
    n_gaps_true = int((np.diff(k) > 1).sum())
    dup_at = np.sort(rng.choice(k.size, size=40, replace=False))
    t_dup = np.insert(t, dup_at, t[dup_at])
    est = estimate_rate(t_dup)
    assert abs(est.fs_hz / fs_true - 1) < 1e-5
    assert est.n_duplicates == 40
    assert est.n_gaps == n_gaps_true
    assert est.n_used == k.size
    assert est.offset_s == pytest.approx(offset, abs=0.05 / fs_true)
    assert est.residual_sd_s < 0.15 / fs_true


def test_estimate_rate_resists_outlier_stamps():
    fs = 400.0
    t = np.arange(5000) / fs
    t[::97] += 0.4 / fs  # late stamps (a busy host), less than half a period
    est = estimate_rate(t)
    assert abs(est.fs_hz / fs - 1) < 1e-6


def test_estimate_rate_no_index_drift_over_long_recording():
    # 0.4 % off the median step would misplace a cumulative index after ~125 samples
    fs = 398.3
    rng = np.random.default_rng(5)
    dt = np.where(rng.random(100000) < 0.5, 1 / 398.0, 1 / 398.6)
    t = np.concatenate(([0.0], np.cumsum(dt)))
    est = estimate_rate(t)
    assert est.n_gaps == 0
    assert abs(est.fs_hz / (t.size - 1) * t[-1] - 1) < 1e-5
    assert abs(est.fs_hz / fs - 1) < 2e-3


@pytest.mark.parametrize("stamps", [[0.0], [1.0, 1.0], [0.0, 0.1, 0.05], [0.0, np.nan, 0.2]])
def test_estimate_rate_refuses(stamps):
    with pytest.raises(InputError):
        estimate_rate(np.asarray(stamps))


# --------------------------------------------------------------------------- repairs


def test_drop_exact_duplicates_and_conflict():
    key = np.array([0.0, 1.0, 1.0, 2.0, 2.0, 3.0])
    vals = np.array([[0], [1], [1], [2], [2], [3]], dtype=float)
    keep = drop_exact_duplicates(key, vals)
    assert keep.tolist() == [True, True, False, True, False, True]
    vals[4] = 9
    with pytest.raises(InputError, match=r"line 11: .*2\.0 repeats the row before \(line 10\)"):
        drop_exact_duplicates(key, vals, source="f.csv", lines=np.arange(7, 13))


def test_fill_gaps_keeps_input_bit_for_bit_and_interpolates_linearly():
    t = np.array([0.0, 0.1, 0.2, 0.5, 0.6, 0.8])
    v = np.array([[1.0, 3.3], [2.0, 1.1], [3.0, np.pi], [6.0, 0.0], [7.0, -1.0], [9.0, 2.0]])
    pos, miss = find_gaps(t)
    assert pos.tolist() == [3, 5] and miss.tolist() == [2, 1]
    f = fill_gaps(v, pos, miss, time_s=t)
    assert f.origin.tolist() == [0, 1, 2, -1, -1, 3, 4, -1, 5]
    np.testing.assert_array_equal(f.values[f.origin >= 0], v)
    np.testing.assert_allclose(f.time_s, np.arange(9) / 10, atol=1e-15)
    np.testing.assert_allclose(f.values[:, 0], np.arange(1.0, 10.0), atol=1e-15)


# --------------------------------------------------------------------------- bad input

GOOD_ROW = "0,0,0,1,0,0,0"


def _bad_cases():
    n = "\n"
    return {
        "empty": ("", r"file is empty"),
        "blank": ("\n\n  \n", r"file is empty"),
        "header only": (CANON_HEADER + n, r"has a header but no data rows"),
        "unknown layout": ("a,b,c\n1,2,3\n", r"line 1: cannot tell the recording format.*--format"),
        "missing axis": (
            CANON_HEADER.rsplit(",", 1)[0] + n + "0,0,0,1,0,0\n",
            r"column 'gyr_z_deg_s': column missing",
        ),
        "unknown column": (
            CANON_HEADER + ",temp_c\n" + GOOD_ROW + ",20\n",
            r"column 'temp_c': not a canonical IMU column",
        ),
        "unknown unit": (
            CANON_HEADER.replace("_g", "_mg") + n + GOOD_ROW + n,
            r"column 'acc_x_mg': unknown unit 'mg'",
        ),
        "mixed units": (
            CANON_HEADER.replace("acc_y_g", "acc_y_m_s2") + n + GOOD_ROW + n,
            r"column 'acc_y_m_s2': mixed units",
        ),
        "duplicate column": (
            CANON_HEADER + ",acc_x_g\n" + GOOD_ROW + ",0\n",
            r"column 'acc_x_g': column appears twice",
        ),
        "non-numeric": (
            CANON_HEADER + n + GOOD_ROW + n + "0.01,0,abc,1,0,0,0\n",
            r"line 3, column 'acc_y_g': cannot read 'abc'",
        ),
        "empty cell": (
            CANON_HEADER + n + "0,0,,1,0,0,0\n",
            r"line 2, column 'acc_y_g': cannot read an empty cell",
        ),
        "short row": (CANON_HEADER + n + "0,0,0,1\n", r"line 2: has 4 cells but the header has 7"),
        "nan run": (
            CANON_HEADER
            + n
            + GOOD_ROW
            + n
            + "0.01,nan,0,1,0,0,0\n0.02,nan,0,1,0,0,0\n0.03,0,0,1,0,0,0\n",
            r"line 3, column 'acc_x_g': value nan is not finite \(a run of 2 rows, to line 4\)",
        ),
        "inf": (
            CANON_HEADER + n + "0,0,0,1,0,0,inf\n",
            r"line 2, column 'gyr_z_deg_s': value inf is not finite",
        ),
        "time goes back": (
            CANON_HEADER + n + GOOD_ROW + n + "0.02,0,0,1,0,0,0\n0.01,0,0,1,0,0,0\n",
            r"line 4: time stamp .*0\.01 goes back from 0\.02 at line 3",
        ),
        "time repeats": (
            CANON_HEADER + n + GOOD_ROW + n + "0.01,0,0,1,0,0,0\n0.01,0,0,1,0,0,1\n",
            r"line 4: .*repeats the row before \(line 3\) with other values",
        ),
        "time repeats later": (
            CANON_HEADER
            + n
            + GOOD_ROW
            + n
            + "0.01,0,0,1,0,0,0\n0.02,0,0,1,0,0,0\n0.01,0,0,1,0,0,0\n",
            r"line 5: .*goes back",
        ),
        "fractional sample": (
            "sample" + CANON_HEADER[6:] + n + "0.5,0,0,1,0,0,0\n",
            r"line 2, column 'sample': sample counter 0\.5 is not an integer",
        ),
        "bad quoting": (
            CANON_HEADER + n + '"0,0,0,1,0,0,0\n',
            r"not a readable CSV row|has 1 cells",
        ),
        "semicolons": (
            CANON_HEADER.replace(",", ";") + n + GOOD_ROW.replace(",", ";") + n,
            r"line 1: the header is separated by semicolons",
        ),
        "control chars": (CANON_HEADER + n + "0,0,0,1,0,0,0\x07\n", r"line 2: control character"),
    }


@pytest.mark.parametrize("name", list(_bad_cases()))
def test_bad_input_is_one_line_naming_file_and_place(tmp_path, name):
    text, pattern = _bad_cases()[name]
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(InputError, match=pattern) as info:
        read_imu(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg


@pytest.mark.parametrize(
    "content, pattern",
    [
        (b"\x1f\x8b\x08\x00" + bytes(range(40)), r"gzip-compressed; decompress"),
        (bytes(range(256)) * 4, r"NUL bytes.*binary"),
        (b"time_s,acc_x_g\n\xff\xfe\x00", r"NUL bytes|not UTF-8"),
        (b"time_s,acc\xe9_x_g\n0,1\n", r"line 1: byte 0xe9 is not UTF-8"),
    ],
)
def test_binary_garbage_is_refused(tmp_path, content, pattern):
    path = tmp_path / "garbage.csv"
    path.write_bytes(content)
    with pytest.raises(InputError, match=pattern):
        read_imu(path)


def test_real_gzip_file_and_missing_paths(tmp_path):
    gz = tmp_path / "rec.csv.gz"
    gz.write_bytes(gzip.compress((CANON_HEADER + "\n" + GOOD_ROW + "\n").encode()))
    with pytest.raises(InputError, match="gzip"):
        read_imu(gz)
    with pytest.raises(InputError, match="no such file"):
        read_imu(tmp_path / "absent.csv")
    with pytest.raises(InputError, match="is a directory"):
        read_imu(tmp_path)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"side": "middle"}, r"side \(--side\) must be 'left' or 'right'"),
        ({"fmt": "xlsx"}, r"format \(--format\) must be one of"),
        ({"fs_nominal_hz": -1.0}, r"nominal rate \(--fs\) must be a positive"),
        ({"acc_unit": "mg"}, r"acc_unit \(--acc-unit\) must be one of g, m_s2"),
        ({"sensor": "left_sensor"}, r"applies to gaitmap files only"),
    ],
)
def test_bad_options_are_refused(tmp_path, kwargs, pattern):
    path = _write(tmp_path / "ok.csv", CANON_HEADER + "\n" + GOOD_ROW + "\n")
    with pytest.raises(InputError, match=pattern):
        read_imu(path, **kwargs)


def test_forced_wrong_format_is_refused(tmp_path):
    path = _write(tmp_path / "ok.csv", CANON_HEADER + "\n" + GOOD_ROW + "\n")
    for fmt, pattern in (
        ("ngimu", "'Time \\(s\\)'"),
        ("ximu", "'Packet number'"),
        ("gaitmap", "no gaitmap columns"),
    ):
        with pytest.raises(InputError, match=pattern):
            read_imu(path, fmt=fmt)


def test_mislabelled_units_are_flagged_in_the_report(tmp_path, rng):
    # values in g written under m_s2 column names: the names win, the report says why that looks wrong
    rec = _recording(rng)
    bad = LegRecording(
        acc_m_s2=rec.acc_m_s2 / G * 0 + [0, 0, 1.0], gyr_rad_s=rec.gyr_rad_s, fs_nominal_hz=256.0
    )
    path = tmp_path / "mislabelled.csv"
    write_canonical_imu(bad, path)
    back = read_imu(path)
    assert any("as if the values were in g" in n for n in back.report.notes)
    assert any("acc_unit='g'" in n for n in back.report.notes)


def test_csv_written_by_pandas_with_quotes_reads(tmp_path, rng):
    rec = _recording(rng, n=50)
    path = tmp_path / "quoted.csv"
    cols = ["time_s"] + [f"acc_{a}_m_s2" for a in "xyz"] + [f"gyr_{a}_rad_s" for a in "xyz"]
    pd.DataFrame(np.column_stack([rec.time_s, rec.acc_m_s2, rec.gyr_rad_s]), columns=cols).to_csv(
        path, index=False, quoting=csv.QUOTE_ALL, float_format="%.17g"
    )
    back = read_imu(path)
    np.testing.assert_array_equal(back.acc_m_s2, rec.acc_m_s2)


@pytest.mark.parametrize("first", range(1000, 1008))
def test_packet_analysis_finds_two_consecutive_lost_samples(first):
    a = analyse_packet_numbers(_ximu_packets(3000, lost=(first, first + 1)))
    assert a.n_missing.sum() == 2
    assert a.positions.tolist() == [first]


def test_gravity_check_of_a_long_recording_reads_blocks_spread_over_it():
    """Beyond ~17 minutes the check reads 64 blocks spread over the recording; the rest
    level it finds is the one of the whole recording, and wrong units still show."""
    from pipeline.io._common import _CHECK_MAX_SAMPLES

    rng = np.random.default_rng(0)
    fs = 256.0
    n = 4 * _CHECK_MAX_SAMPLES
    t = np.arange(n) / fs
    # walking with short stances: |a| varies by 3 m/s^2 except in 0.3 s of every 1.1 s
    moving = (t % 1.1) > 0.3
    acc = np.zeros((n, 3))
    acc[:, 2] = 9.81 + moving * 3.0 * np.sin(2 * np.pi * 2.0 * t) + rng.normal(0, 0.02, n)
    whole = gravity_check(acc[:_CHECK_MAX_SAMPLES], fs)
    long = gravity_check(acc, fs)
    assert long.verdict == whole.verdict == "ok"
    assert abs(long.rest_norm_m_s2 - 9.81) < 0.01
    assert gravity_check(acc / 9.81, fs).verdict == "as_if_g"
