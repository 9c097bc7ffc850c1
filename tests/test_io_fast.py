"""The canonical reader's fast path (the file scanned once in pieces, then parsed by
pyarrow straight into the arrays) against the careful path (the ``csv`` module and
``numeric_block``): the same arrays where it reads a file, None where it must not."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.io import _csv
from pipeline.io._csv import read_table, read_text, scan_input
from pipeline.io.canonical import _parse, parse_canonical_file
from pipeline.io.imu import read_imu

HEADER = ["sample", "gyr_z_deg_s", "acc_x_g", "acc_y_g", "acc_z_g", "time_s"]
HEADER += ["gyr_x_deg_s", "gyr_y_deg_s"]


def _table(n_rows: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    values = rng.normal(size=(n_rows, len(HEADER))) * 10.0 ** rng.integers(-3, 4, len(HEADER))
    values[:, 0] = np.arange(n_rows) + 7  # the sample counter
    values[:, 5] = np.arange(n_rows) / 256.0 + 0.5  # time stamps
    return values


def _write(path, values: np.ndarray, *, newline_at_end: bool = True) -> None:
    body = "\n".join(",".join(map(repr, row)) for row in values.tolist())
    path.write_text(",".join(HEADER) + "\n" + body + ("\n" if newline_at_end else ""))


def _careful(path):
    """The careful path's parse of the same file."""
    table = read_table(path, 1, text=read_text(path))
    return _parse(path, table.header[0], table, None, table.lines)


@pytest.fixture(params=["whole", "batches"])
def read_mode(request, monkeypatch):
    """Both ways the fast path parses: the file whole (threaded) and one record batch at
    a time (the way of files over ``WHOLE_READ_BYTES``)."""
    if request.param == "batches":
        monkeypatch.setattr(_csv, "WHOLE_READ_BYTES", 0)
    return request.param


@pytest.mark.parametrize(
    ("n_rows", "newline_at_end"),
    [(3, True), (3, False), (40_000, True)],  # 40 000 rows: several record batches
)
def test_fast_path_gives_the_careful_paths_arrays(tmp_path, n_rows, newline_at_end, read_mode):
    path = tmp_path / "rec.csv"
    _write(path, _table(n_rows), newline_at_end=newline_at_end)
    fast, careful = parse_canonical_file(path), _careful(path)
    assert fast is not None
    for name in ("acc", "gyr", "time_s", "counter", "lines"):
        a, b = getattr(fast, name), getattr(careful, name)
        assert a.shape == b.shape and np.array_equal(a, b), name
    assert fast.acc.flags.c_contiguous and fast.gyr.flags.c_contiguous
    assert (fast.acc_unit, fast.gyr_unit, fast.counter_kind) == ("g", "deg_s", "sample")
    assert fast.lines[0] == 2 and fast.lines[-1] == n_rows + 1


def _cell(text: str, line: int, value: str) -> str:
    """``text`` with the first cell of 0-based ``line`` replaced by ``value`` (``{}`` in it
    stands for the cell's own text)."""
    lines = text.split("\n")
    cells = lines[line].split(",")
    lines[line] = ",".join([value.format(cells[0]), *cells[1:]])
    return "\n".join(lines)


@pytest.mark.parametrize(
    "edit",
    [
        lambda t: t.replace("\n", "\r\n"),  # carriage returns: the careful path decides
        lambda t: _cell(t, 3, '"{}"'),  # quoting
        lambda t: _cell(t, 3, "nan"),  # a non-finite value
        lambda t: _cell(t, 3, "x"),  # not a number
        lambda t: _cell(t, 3, ""),  # an empty cell
        lambda t: t.replace("\n", "\n\n", 3),  # a blank line
        lambda t: _cell(t, 3, "{},0.5"),  # a ragged row
        lambda t: t.replace("acc_x_g", "acc_x_furlong"),  # a header the careful path names
        lambda t: t.replace("gyr_x_deg_s", "acc_x_g"),  # a duplicate column
        lambda t: t[: t.index("\n") + 1],  # a header and no rows
    ],
)
def test_fast_path_leaves_unusual_files_to_the_careful_path(tmp_path, edit, read_mode):
    path = tmp_path / "rec.csv"
    _write(path, _table(20))
    path.write_text(edit(path.read_text()))
    assert parse_canonical_file(path) is None
    try:
        careful = _careful(path)
    except InputError as exc:
        with pytest.raises(InputError) as got:
            read_imu(path)
        assert str(got.value) == str(exc)
    else:
        rec = read_imu(path)
        assert rec.acc_m_s2.shape == careful.acc.shape


def test_scan_counts_lines_and_finds_quotes_without_holding_the_file(tmp_path, monkeypatch):
    monkeypatch.setattr(_csv, "SCAN_CHUNK_BYTES", 7)  # lines and marks across the pieces
    path = tmp_path / "t.csv"
    path.write_bytes(b"a,b\n1,2\n3,4\n5,6")
    assert scan_input(path) == (b"a,b", 3, True, 15)
    path.write_bytes(b"a,b\n1,2\n3,4\n5,6\n")
    assert scan_input(path) == (b"a,b", 3, True, 16)
    path.write_bytes(b"a,b\n1,2\n3,4\n5,6\r\n")
    assert not scan_input(path).plain
    path.write_bytes(b'a,b\n1,2\n3,4\n5,"6"\n')
    assert not scan_input(path).plain
    path.write_bytes(b"a,b,c,d\n1,2\n")  # no newline in the first piece: no header here
    assert scan_input(path).first_line is None


def test_scan_refuses_what_read_input_bytes_refuses(tmp_path, monkeypatch):
    with pytest.raises(InputError, match="no such file"):
        scan_input(tmp_path / "absent.csv")
    with pytest.raises(InputError, match="is a directory"):
        scan_input(tmp_path)
    path = tmp_path / "big.csv"
    path.write_bytes(b"a,b\n" + b"1,2\n" * 100)
    monkeypatch.setattr(_csv, "MAX_INPUT_BYTES", 100)
    with pytest.raises(InputError, match="over the"):
        scan_input(path)
