"""Mocap readers and writers: canonical CSV, Qualisys QTM TSV, C3D.

No real C3D file is at hand: the C3D tests read files written by ezc3d itself (built here
with ezc3d's own API, not through gaitcal) and by :func:`write_mocap`. The QTM reader is
tested on the real export in ``../shared/data/qualisys-tsv`` (skipped when absent) and on
files written by :func:`write_mocap` and edited here.
"""

from __future__ import annotations

import string
import struct
import tempfile
from pathlib import Path

import ezc3d
import numpy as np
import pytest
from conftest import shared_file
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.errors import InputError
from pipeline.io.mocap import mocap_file_rate, read_mocap, write_mocap
from pipeline.io.mocap_tsv import POSITION_DECIMALS_MM, time_decimals
from pipeline.types import MocapRecording

EPS = np.finfo(np.float64).eps
FLOAT32_REL = 2.0**-24  # half an ulp of float32, relative
QTM = "qualisys-tsv/Measurement1.tsv"
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ROUND_TRIP = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- helpers


def _mocap(
    n_frames: int = 5, names: tuple[str, ...] = ("L_FCC", "R FCC"), fs_hz: float = 100.0, **kw
) -> MocapRecording:
    rng = np.random.default_rng(7)
    pos = rng.uniform(0.1, 2.0, size=(n_frames, len(names), 3))
    return MocapRecording(pos, names, fs_hz, **kw)


def _times(m: MocapRecording) -> np.ndarray:
    return m.time_s if m.time_s is not None else np.arange(m.n_frames) / m.fs_hz


def _write_text(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _ezc3d_file(
    path: Path, labels, points_m, rate_hz=200.0, units="m", residuals=None, first_frame=0
) -> Path:
    """A C3D file built with ezc3d's own API. ``points_m``: (frames, points, 3)."""
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate_hz]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    if units is not None:
        c.add_parameter("POINT", "UNITS", [units])
    n_frames, n_points, _ = points_m.shape
    pts = np.ones((4, n_points, n_frames))
    pts[:3] = np.transpose(points_m, (2, 1, 0))
    c["data"]["points"] = pts
    if residuals is not None:
        c["data"]["meta_points"] = {
            "residuals": np.asarray(residuals, dtype=float).T[None, :, :],
            "camera_masks": np.zeros((7, n_points, n_frames), dtype=bool),
        }
    c["header"]["points"]["first_frame"] = first_frame
    c.write(str(path))
    return path


# --------------------------------------------------------------------------- real QTM export


def test_real_qtm_export_reads_as_the_readme_and_the_file_say():
    path = shared_file(QTM)
    m = read_mocap(path)
    lines = path.read_text().splitlines()
    names = lines[[ln.split("\t")[0] for ln in lines].index("MARKER_NAMES")].split("\t")[1:]
    header_row = next(i for i, ln in enumerate(lines) if ln.startswith("Frame\t"))
    first = [float(c) for c in lines[header_row + 1].split("\t")]

    assert m.n_frames == 2000 and len(m.marker_names) == 15
    assert m.marker_names == tuple(names) and m.marker_names[0] == "New 0000"
    assert m.fs_hz == 100.0 and mocap_file_rate(path) == 100.0
    assert first[:2] == [1.0, 0.0] and m.time_s[0] == 0.0
    np.testing.assert_allclose(np.diff(m.time_s), 0.01, rtol=0, atol=1e-9)
    # positions are the file's millimetres, in metres
    np.testing.assert_allclose(m.positions_m[0].ravel() * 1e3, first[2:], rtol=0, atol=1e-9)
    assert m.up == "z" and m.source == str(path)


def test_real_qtm_export_refuses_a_disagreeing_manifest_rate():
    path = shared_file(QTM)
    read_mocap(path, fs_hz=100.0)  # agrees
    with pytest.raises(InputError, match=r"FREQUENCY.*100\.0 Hz.*mocap_fs_hz.*120\.0") as err:
        read_mocap(path, fs_hz=120.0)
    assert "Measurement1.tsv" in str(err.value)


# --------------------------------------------------------------------------- round trips

# Underscores and spaces everywhere, punctuation that CSV must quote; non-ASCII letters
# where the format allows them (C3D labels are ASCII).
_NAME_CHARS = string.ascii_letters + string.digits + "_ -.,'\"()"
_NON_ASCII = "éüßÅ"


@st.composite
def recordings(draw, fmt: str) -> MocapRecording:
    n_markers = draw(st.integers(1, 4))
    names = draw(
        st.lists(
            st.text(_NAME_CHARS + ("" if fmt == "c3d" else _NON_ASCII), min_size=1, max_size=12)
            .map(str.strip)
            .filter(bool),
            min_size=n_markers,
            max_size=n_markers,
            unique=True,
        )
    )
    n_frames = draw(st.integers(2, 12))
    shape = (n_frames, n_markers, 3)
    magnitude = np.array(
        draw(
            st.lists(
                st.floats(1e-3, 5.0), min_size=int(np.prod(shape)), max_size=int(np.prod(shape))
            )
        )
    )
    sign = np.array(
        draw(
            st.lists(st.sampled_from([-1.0, 1.0]), min_size=magnitude.size, max_size=magnitude.size)
        )
    )
    pos = (magnitude * sign).reshape(shape)
    gaps = np.array(
        draw(st.lists(st.booleans(), min_size=n_frames * n_markers, max_size=n_frames * n_markers))
    )
    pos[gaps.reshape(n_frames, n_markers)] = np.nan
    fs = draw(st.one_of(st.sampled_from([50.0, 100.0, 119.88, 200.0]), st.floats(1.0, 1000.0)))
    clock = draw(st.sampled_from(["none", "frames"] + ([] if fmt == "c3d" else ["offset"])))
    time_s = None
    if clock == "frames":
        time_s = (draw(st.integers(0, 5000)) + np.arange(n_frames)) / fs
    elif clock == "offset":
        time_s = draw(st.floats(-100.0, 100.0)) + np.arange(n_frames) / fs
    up = draw(st.sampled_from("xyz"))
    return MocapRecording(pos, tuple(names), fs, time_s=time_s, up=up)


def _round_trip(m: MocapRecording, suffix: str, **kw) -> MocapRecording:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"rec{suffix}"
        write_mocap(m, path, **kw)
        return read_mocap(path, up=m.up)


def _same_gaps_and_names(m: MocapRecording, r: MocapRecording) -> None:
    assert r.marker_names == m.marker_names and r.up == m.up
    assert r.positions_m.shape == m.positions_m.shape
    np.testing.assert_array_equal(np.isnan(r.positions_m), np.isnan(m.positions_m))


@ROUND_TRIP
@given(m=recordings("csv"), unit=st.sampled_from(["mm", "m"]))
def test_csv_round_trip(m, unit):
    r = _round_trip(m, ".csv", length_unit=unit)
    _same_gaps_and_names(m, r)
    ok = ~np.isnan(m.positions_m)
    if unit == "m":  # shortest repr: bit for bit
        np.testing.assert_array_equal(r.positions_m[ok], m.positions_m[ok])
    else:  # one divide and one multiply by 1e-3: within 2 ulp
        np.testing.assert_allclose(r.positions_m[ok], m.positions_m[ok], rtol=2 * EPS, atol=0)
    t = _times(m)
    np.testing.assert_array_equal(_times(r), t)
    # The rate comes back from the stamps as (n - 1) / (t[-1] - t[0]): each stamp is off
    # its exact value by half an ulp, so the span by eps * max|t|, plus two roundings.
    rel = EPS * (np.abs(t).max() * m.fs_hz / (m.n_frames - 1) + 2)
    assert abs(r.fs_hz - m.fs_hz) <= 2 * rel * m.fs_hz


@ROUND_TRIP
@given(m=recordings("tsv"))
def test_tsv_round_trip_within_the_written_precision(m):
    r = _round_trip(m, ".tsv")
    _same_gaps_and_names(m, r)
    ok = ~np.isnan(m.positions_m)
    half_step_m = 0.5 * 10.0**-POSITION_DECIMALS_MM * 1e-3  # 3 decimals in mm: 5e-7 m
    err = np.abs(r.positions_m[ok] - m.positions_m[ok])
    assert np.all(err <= half_step_m + 8 * EPS * np.abs(m.positions_m[ok]))
    assert r.fs_hz == m.fs_hz  # FREQUENCY is written exactly
    half_tick_s = 0.5 * 10.0 ** -time_decimals(m.fs_hz)
    assert np.all(np.abs(r.time_s - _times(m)) <= half_tick_s + 8 * EPS * np.abs(_times(m)))


@ROUND_TRIP
@given(m=recordings("c3d"), unit=st.sampled_from(["mm", "m"]))
def test_c3d_round_trip_within_float32(m, unit):
    r = _round_trip(m, ".c3d", length_unit=unit)
    _same_gaps_and_names(m, r)
    ok = ~np.isnan(m.positions_m)
    err = np.abs(r.positions_m[ok] - m.positions_m[ok])
    assert np.all(err <= (FLOAT32_REL + 4 * EPS) * np.abs(m.positions_m[ok]))
    assert abs(r.fs_hz - m.fs_hz) <= FLOAT32_REL * m.fs_hz  # POINT:RATE is float32
    t = _times(m)
    assert np.all(np.abs(r.time_s - t) <= (FLOAT32_REL + 4 * EPS) * np.abs(t) + 1e-3 / m.fs_hz)


def test_marker_names_with_underscores_parse_from_the_right(tmp_path):
    path = _write_text(
        tmp_path / "m.csv",
        "time_s,L_FCC_x_mm,L_FCC_y_mm,L_FCC_z_mm,a_x_mm_x_mm,a_x_mm_y_mm,a_x_mm_z_mm\n"
        "0.0,1,2,3,4,5,6\n0.01,1,2,3,,5,6\n",
    )
    m = read_mocap(path)
    assert m.marker_names == ("L_FCC", "a_x_mm") and m.fs_hz == pytest.approx(100.0, rel=1e-12)
    np.testing.assert_allclose(m.marker("L_FCC")[0], [1e-3, 2e-3, 3e-3], rtol=1e-15)
    # one empty cell makes the whole marker frame a gap
    assert np.isnan(m.marker("a_x_mm")[1]).all() and not np.isnan(m.marker("a_x_mm")[0]).any()


def test_csv_frame_column_needs_a_rate(tmp_path):
    path = _write_text(tmp_path / "f.csv", "frame,A_x_m,A_y_m,A_z_m\n1,1,2,3\n2,1,2,NaN\n3,1,2,3\n")
    with pytest.raises(InputError, match=r"f\.csv.*column 'frame'.*mocap_fs_hz"):
        read_mocap(path)
    m = read_mocap(path, fs_hz=120.0)
    assert m.fs_hz == 120.0 and m.time_s is None and np.isnan(m.positions_m[1]).all()
    assert mocap_file_rate(path) is None


def test_qtm_layouts_without_the_column_header_read_the_same(tmp_path):
    m = _mocap(6, names=("New 0000", "B"))
    path = tmp_path / "a.tsv"
    write_mocap(m, path)
    lines = path.read_text().splitlines()
    col = next(i for i, ln in enumerate(lines) if ln.startswith("Frame\t"))
    with_ft = _write_text(tmp_path / "b.tsv", "\n".join(lines[:col] + lines[col + 1 :]) + "\n")
    no_ft = _write_text(
        tmp_path / "c.tsv",
        "\n".join(lines[:col] + ["\t".join(ln.split("\t")[2:]) + "\t" for ln in lines[col + 1 :]])
        + "\r\n",
    )
    full, b, c = read_mocap(path), read_mocap(with_ft), read_mocap(no_ft)
    np.testing.assert_array_equal(b.positions_m, full.positions_m)
    np.testing.assert_array_equal(c.positions_m, full.positions_m)
    np.testing.assert_array_equal(b.time_s, full.time_s)
    assert c.time_s is None and c.fs_hz == 100.0 and c.marker_names == m.marker_names
    # an external timebase declares no rate: the Time column or fs_hz gives it
    ext = _write_text(
        tmp_path / "ext.tsv", path.read_text().replace("FREQUENCY\t100", "FREQUENCY\tEXT")
    )
    assert mocap_file_rate(ext) is None and read_mocap(ext).fs_hz == pytest.approx(100.0, rel=1e-9)


def test_qtm_zero_triplets_and_empty_cells_are_gaps(tmp_path):
    m = _mocap(4, names=("A", "B"))
    path = tmp_path / "z.tsv"
    write_mocap(m, path)
    lines = path.read_text().splitlines()
    col = next(i for i, ln in enumerate(lines) if ln.startswith("Frame\t"))
    row = lines[col + 2].split("\t")
    row[2:5] = ["0.000", "0.000", "-0.000"]  # marker A, frame 1
    row[5] = ""  # marker B, frame 1: one empty cell
    lines[col + 2] = "\t".join(row)
    r = read_mocap(_write_text(path, "\n".join(lines) + "\n"))
    assert np.isnan(r.positions_m[1]).all()
    assert not np.isnan(np.delete(r.positions_m, 1, axis=0)).any()
    # the writer refuses a point that would read back as a gap, and leaves nothing behind
    pos = m.positions_m.copy()
    pos[2, 0] = [0.0, 2e-7, -3e-7]  # rounds to 0.000 mm
    out = tmp_path / "out" / "origin.tsv"
    with pytest.raises(InputError, match=r"origin"):
        write_mocap(MocapRecording(pos, m.marker_names, m.fs_hz), out)
    assert not out.exists() and list(out.parent.iterdir()) == []


def test_ezc3d_written_file_reads_back(tmp_path):
    """A C3D file built with ezc3d's API (in metres, from frame 10), read by read_mocap."""
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2.0, 2.0, size=(6, 3, 3))
    pts[2, 1] = 0.0  # all-zero point: a gap
    residuals = np.zeros((6, 3))
    residuals[4, 2] = -1.0  # negative residual: a gap
    path = _ezc3d_file(
        tmp_path / "ez.c3d", ["L_FCC", "R FCC", "x"], pts, 200.0, "m", residuals, first_frame=10
    )
    m = read_mocap(path, fs_hz=200.0)
    assert m.marker_names == ("L_FCC", "R FCC", "x") and m.fs_hz == 200.0
    assert mocap_file_rate(path) == 200.0
    np.testing.assert_allclose(m.time_s, (10 + np.arange(6)) / 200.0, rtol=1e-15)
    gap = np.zeros((6, 3), dtype=bool)
    gap[2, 1] = gap[4, 2] = True
    np.testing.assert_array_equal(np.isnan(m.positions_m).all(axis=-1), gap)
    np.testing.assert_array_equal(
        m.positions_m[~gap], pts.astype(np.float32).astype(np.float64)[~gap]
    )


def test_c3d_without_units_needs_length_unit(tmp_path):
    pts = np.full((3, 1, 3), 1500.0)
    path = _ezc3d_file(tmp_path / "nounit.c3d", ["A"], pts, 100.0, units=None)
    with pytest.raises(InputError, match=r"POINT:UNITS.*length_unit"):
        read_mocap(path)
    np.testing.assert_allclose(read_mocap(path, length_unit="mm").positions_m, 1.5, rtol=1e-15)
    with_unit = _ezc3d_file(tmp_path / "mm.c3d", ["A"], pts, 100.0, units="mm")
    with pytest.raises(InputError, match=r"POINT:UNITS says 'mm'.*length_unit='m'"):
        read_mocap(with_unit, length_unit="m")


def test_c3d_writer_refuses_what_c3d_cannot_hold(tmp_path):
    with pytest.raises(InputError, match=r"no time stamps.*first frame"):
        write_mocap(_mocap(3, time_s=0.004 + np.arange(3) / 100.0), tmp_path / "t.c3d")
    with pytest.raises(InputError, match=r"16-bit frame numbers"):
        write_mocap(MocapRecording(np.ones((70000, 1, 3)), ("A",), 100.0), tmp_path / "long.c3d")
    with pytest.raises(InputError, match=r"marker name 'Hüfte'.*c3d"):
        write_mocap(_mocap(3, names=("Hüfte",)), tmp_path / "u.c3d")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("fmt", ["csv", "tsv", "c3d"])
def test_empty_file_is_refused(tmp_path, fmt):
    path = _write_text(tmp_path / f"empty.{fmt}", "")
    with pytest.raises(InputError, match=rf"empty\.{fmt}"):
        read_mocap(path)


def test_missing_file_and_bad_options_are_refused(tmp_path):
    with pytest.raises(InputError, match=r"nope\.tsv': no such file"):
        read_mocap(tmp_path / "nope.tsv")
    path = tmp_path / "ok.tsv"
    write_mocap(_mocap(3), path)
    for kw, pattern in [
        ({"fs_hz": -100.0}, r"fs_hz.*positive"),
        ({"length_unit": "cm"}, r"length_unit must be one of mm, m"),
        ({"up": "w"}, r"up axis must be x, y or z"),
        ({"fmt": "trc"}, r"format must be one of csv, tsv, c3d"),
    ]:
        with pytest.raises(InputError, match=pattern):
            read_mocap(path, **kw)


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("h.csv", "time_s,A_x_mm,A_y_mm,A_z_mm\n"),
        (
            "h.tsv",
            "NO_OF_FRAMES\t3\nNO_OF_MARKERS\t1\nFREQUENCY\t100\nMARKER_NAMES\tA\nFrame\tTime\tA X\tA Y\tA Z\n",
        ),
    ],
)
def test_header_only_is_refused(tmp_path, name, text):
    with pytest.raises(InputError, match=r"header but no data rows"):
        read_mocap(_write_text(tmp_path / name, text))


@FUZZ
@given(data=st.binary(max_size=3000), fmt=st.sampled_from(["csv", "tsv", "c3d"]))
def test_garbage_bytes_give_only_input_errors(data, fmt):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"garbage.{fmt}"
        path.write_bytes(data)
        try:
            read_mocap(path)
        except InputError:
            pass


@FUZZ
@given(text=st.text(max_size=400), fmt=st.sampled_from(["csv", "tsv"]))
def test_garbage_text_gives_only_input_errors(text, fmt):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"garbage.{fmt}"
        path.write_text(text, encoding="utf-8")
        try:
            read_mocap(path)
        except InputError:
            pass


def _valid_c3d_bytes() -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "v.c3d"
        m = _mocap(5, names=("L_FCC", "R FCC"))
        pos = m.positions_m.copy()
        pos[1, 0] = np.nan
        write_mocap(MocapRecording(pos, m.marker_names, 100.0), path)
        return path.read_bytes()


_VALID_C3D = _valid_c3d_bytes()


@FUZZ
@given(
    edits=st.lists(
        st.tuples(st.integers(0, 3 * 512 - 1), st.integers(0, 255)), min_size=1, max_size=6
    ),
    cut=st.one_of(st.none(), st.integers(0, len(_VALID_C3D))),
)
def test_damaged_c3d_gives_only_input_errors(edits, cut):
    """Header and parameter bytes overwritten, or the file cut short: ezc3d alone can
    crash the interpreter or hang on such files; read_mocap must refuse them or read them."""
    data = bytearray(_VALID_C3D)
    for at, value in edits:
        data[at] = value
    if cut is not None:
        data = data[:cut]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "damaged.c3d"
        path.write_bytes(bytes(data))
        try:
            m = read_mocap(path)
        except InputError:
            return
        assert m.positions_m.shape[2] == 3 and m.fs_hz > 0


def _char_param_dim_counts(data: bytes) -> list[int]:
    """Byte offsets of the dimension count of every text parameter of a (little-endian)
    C3D file's parameter section."""
    off = (data[0] - 1) * 512
    pos, out = off + 4, []
    while True:
        n_char, gid = struct.unpack("bb", data[pos : pos + 2])
        if n_char == 0:
            return out
        name_end = pos + 2 + abs(n_char)
        (step,) = struct.unpack("<H", data[name_end : name_end + 2])
        if gid > 0 and struct.unpack("b", data[name_end + 2 : name_end + 3])[0] == -1:
            out.append(name_end + 3)
        if step == 0:
            return out
        pos = name_end + step


def test_text_parameter_without_dimensions_is_refused_before_ezc3d(tmp_path):
    """One byte, a text parameter's dimension count set to 0, made ezc3d crash the
    interpreter (found by the fuzz test above): refused with the parameter named."""
    for at in _char_param_dim_counts(_VALID_C3D):
        data = bytearray(_VALID_C3D)
        data[at] = 0
        path = tmp_path / f"scalar_text_{at}.c3d"
        path.write_bytes(bytes(data))
        with pytest.raises(InputError, match="is text without dimensions"):
            read_mocap(path)


def test_non_numeric_cell_names_line_and_column(tmp_path):
    csv_path = _write_text(
        tmp_path / "n.csv", "time_s,A_x_mm,A_y_mm,A_z_mm\n0,1,2,3\n0.01,1,abc,3\n"
    )
    with pytest.raises(InputError, match=r"n\.csv', line 3, column 'A_y_mm': not a number: 'abc'"):
        read_mocap(csv_path)
    tsv_path = tmp_path / "n.tsv"
    write_mocap(_mocap(3, names=("New 0000",)), tsv_path)
    lines = tsv_path.read_text().splitlines()
    cells = lines[-1].split("\t")
    cells[3] = "12,5"
    lines[-1] = "\t".join(cells)
    _write_text(tsv_path, "\n".join(lines) + "\n")
    with pytest.raises(
        InputError, match=rf"n\.tsv', line {len(lines)}, column 'New 0000 Y': not a number: '12,5'"
    ):
        read_mocap(tsv_path)


@pytest.mark.parametrize("cell", ["inf", "-Infinity"])
def test_infinite_values_are_refused(tmp_path, cell):
    path = _write_text(tmp_path / "i.csv", f"time_s,A_x_m,A_y_m,A_z_m\n0,1,2,3\n0.01,1,2,{cell}\n")
    with pytest.raises(InputError, match=r"line 3, column 'A_z_m': infinite"):
        read_mocap(path)


def test_infinite_c3d_point_is_refused(tmp_path):
    pts = np.ones((3, 1, 3))
    pts[1, 0, 2] = np.inf
    path = _ezc3d_file(tmp_path / "inf.c3d", ["A"], pts, 100.0, "m")
    with pytest.raises(InputError, match=r"'A' is infinite at frame 1"):
        read_mocap(path)


def test_mismatched_no_of_markers_names_the_header_lines(tmp_path):
    path = tmp_path / "k.tsv"
    write_mocap(_mocap(3), path)
    text = path.read_text().replace("NO_OF_MARKERS\t2", "NO_OF_MARKERS\t3")
    with pytest.raises(
        InputError,
        match=r"k\.tsv', line 9: MARKER_NAMES lists 2 names but NO_OF_MARKERS \(line 3\) says 3",
    ):
        read_mocap(_write_text(path, text))


def test_truncated_qtm_export_is_refused_with_the_counts(tmp_path):
    path = tmp_path / "cut.tsv"
    write_mocap(_mocap(10), path)
    lines = path.read_text().splitlines()
    _write_text(path, "\n".join(lines[:-3]) + "\n")
    with pytest.raises(
        InputError,
        match=r"line 1: NO_OF_FRAMES says 10 frames but the file has 7 data rows.*truncated",
    ):
        read_mocap(path)


def test_qtm_column_header_must_match_marker_names(tmp_path):
    path = tmp_path / "c.tsv"
    write_mocap(_mocap(3, names=("A", "B")), path)
    text = path.read_text().replace("\tB Y\t", "\tC Y\t")
    with pytest.raises(InputError, match=r"column 'C Y'.*'B Y'"):
        read_mocap(_write_text(path, text))


@pytest.mark.parametrize("suffix", [".tsv", ".c3d"])
def test_fs_hz_must_agree_with_the_header_rate(tmp_path, suffix):
    path = tmp_path / f"r{suffix}"
    write_mocap(_mocap(4, fs_hz=100.0), path)
    close = 100.0 * (1 + 1e-7)  # agrees within 1e-6: the caller's value is carried
    assert read_mocap(path, fs_hz=close).fs_hz == close and read_mocap(path).fs_hz == 100.0
    with pytest.raises(
        InputError, match=r"100\.0 Hz but mocap_fs_hz \(fs_hz\) is 100\.01 Hz"
    ) as err:
        read_mocap(path, fs_hz=100.01)
    assert f"r{suffix}" in str(err.value)


def test_csv_time_stamps_must_be_regular_and_agree_with_fs_hz(tmp_path):
    path = _write_text(
        tmp_path / "t.csv",
        "time_s,A_x_m,A_y_m,A_z_m\n0,1,2,3\n0.01,1,2,3\n0.03,1,2,3\n0.04,1,2,3\n",
    )
    with pytest.raises(InputError, match=r"line 4, column 'time_s': irregular time stamps"):
        read_mocap(path)
    regular = _write_text(
        tmp_path / "u.csv", "time_s,A_x_m,A_y_m,A_z_m\n0,1,2,3\n0.01,1,2,3\n0.02,1,2,3\n"
    )
    assert read_mocap(regular, fs_hz=100.0).fs_hz == 100.0
    with pytest.raises(InputError, match=r"imply 100 Hz but mocap_fs_hz"):
        read_mocap(regular, fs_hz=120.0)


@pytest.mark.parametrize(
    ("header", "pattern"),
    [
        ("time_s,A_x_mm,A_y_mm,A_z_m", r"column 'A_z_m': unit 'm' differs from 'mm'"),
        ("time_s,A_x_mm,A_y_mm", r"column 'A_z_mm': marker 'A' has A_x_mm, A_y_mm but no A_z_mm"),
        ("time_s,A_x_cm,A_y_cm,A_z_cm", r"column 'A_x_cm': unknown length unit 'cm'"),
        ("time_s,A_x_mm,A_y_mm,A_z_mm,A_x_mm", r"column 'A_x_mm': column appears twice"),
        ("A_x_mm,A_y_mm,A_z_mm", r"no time_s or frame column"),
        ("time_s,speed,A_x_mm,A_y_mm,A_z_mm", r"column 'speed': not a mocap column"),
    ],
)
def test_bad_csv_columns_are_named(tmp_path, header, pattern):
    n = header.count(",") + 1
    path = _write_text(tmp_path / "c.csv", header + "\n" + ",".join(["0"] + ["1"] * (n - 1)) + "\n")
    with pytest.raises(InputError, match=pattern):
        read_mocap(path)


def test_duplicated_marker_names_are_refused(tmp_path):
    tsv = tmp_path / "d.tsv"
    write_mocap(_mocap(3, names=("A", "B")), tsv)
    text = tsv.read_text().replace("MARKER_NAMES\tA\tB", "MARKER_NAMES\tA\tA")
    with pytest.raises(InputError, match=r"MARKER_NAMES names \['A'\] more than once"):
        read_mocap(_write_text(tsv, text))
    c3d = _ezc3d_file(tmp_path / "d.c3d", ["A", "A"], np.ones((2, 2, 3)), 100.0, "m")
    with pytest.raises(InputError, match=r"POINT:LABELS names \['A'\] more than once"):
        read_mocap(c3d)


def test_existing_output_is_kept_without_force(tmp_path):
    path = tmp_path / "o.csv"
    write_mocap(_mocap(3), path)
    before = path.read_bytes()
    with pytest.raises(InputError, match=r"output exists.*force"):
        write_mocap(_mocap(4), path)
    assert path.read_bytes() == before
    write_mocap(_mocap(4), path, force=True)
    assert read_mocap(path).n_frames == 4


def test_format_from_content_when_the_extension_does_not_say(tmp_path):
    m = _mocap(4)
    for fmt in ("csv", "tsv", "c3d"):
        src = tmp_path / f"x.{fmt}"
        write_mocap(m, src)
        other = tmp_path / f"x_{fmt}.dat"
        other.write_bytes(src.read_bytes())
        assert read_mocap(other).marker_names == m.marker_names
    with pytest.raises(InputError, match=r"cannot tell the mocap format.*fmt="):
        read_mocap(_write_text(tmp_path / "what.dat", "hello\n"))
    with pytest.raises(InputError, match=r"extension '\.txt'"):
        write_mocap(m, tmp_path / "out.txt")


def test_c3d_float32_rate_gives_way_to_an_agreeing_fs_hz(tmp_path):
    path = tmp_path / "r.c3d"
    write_mocap(_mocap(3, fs_hz=119.88), path)
    stored = float(np.float32(119.88))
    assert stored != 119.88 and mocap_file_rate(path) == stored
    assert read_mocap(path).fs_hz == stored and read_mocap(path, fs_hz=119.88).fs_hz == 119.88
