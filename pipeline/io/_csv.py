"""Private helpers: read a text table safely, with file line numbers for every row.

Every failure is an :class:`~pipeline.errors.InputError` whose one-line message names the
file, the line or column and the fix; nothing here lets a traceback escape on bad bytes.
"""

from __future__ import annotations

import csv
import io
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError, where

__all__ = [
    "Table",
    "read_input_bytes",
    "check_input_file",
    "scan_input",
    "InputScan",
    "fast_file_columns",
    "read_text",
    "read_table",
    "numeric_block",
    "fast_columns",
    "stack_columns",
    "excerpt",
    "encoding_problem",
]

#: The largest input file read (bytes; ``GAITCAL_MAX_INPUT_BYTES`` changes it): a day of
#: 256 Hz canonical CSV is about 2.5 GB, a walk a few MB.
MAX_INPUT_BYTES = int(os.environ.get("GAITCAL_MAX_INPUT_BYTES", 4 << 30))


def excerpt(text: str, limit: int = 24) -> str:
    """A short, sanitised excerpt of file content for a message: at most ``limit``
    characters, printable ASCII only (others shown as ``?``), quoted. Messages (and the
    cohort summaries they end up in) never carry more of a file than this."""
    text = str(text)
    cut = text[:limit]
    clean = "".join(c if " " <= c <= "~" else "?" for c in cut)
    return repr(clean + ("..." if len(text) > limit else ""))


def check_input_file(path: str | os.PathLike, what: str = "recording") -> os.stat_result:
    """The ``stat`` of an input file, refusing what is not a regular file (a device such
    as ``/dev/zero``, a pipe, a folder) and files over :data:`MAX_INPUT_BYTES`."""
    import stat

    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError(f"'{p}': no such file; check the path") from None
    except OSError as exc:
        raise InputError(
            f"'{p}': cannot read it ({exc.strerror}); check the path and permissions"
        ) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"'{p}': is a directory, not a {what} file; name a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(
            f"'{p}': is not a regular file (a device, pipe or socket); name a {what} file"
        )
    if st.st_size > MAX_INPUT_BYTES:
        raise InputError(
            f"'{p}': is {st.st_size / 2**30:.1f} GiB, over the {MAX_INPUT_BYTES / 2**30:.1f} GiB"
            f" read at once; split the {what}, or set GAITCAL_MAX_INPUT_BYTES"
        )
    return st


def _grew(p: Path) -> InputError:
    return InputError(f"'{p}': grew past {MAX_INPUT_BYTES} bytes while read; name a finished file")


def read_input_bytes(path: str | os.PathLike, what: str = "recording") -> bytes:
    """The bytes of an input file, refusing what is not a regular file (a device such as
    ``/dev/zero``, a pipe, a folder) and files over :data:`MAX_INPUT_BYTES`, so that an
    endless or huge input is never read into memory."""
    p = Path(path)
    check_input_file(p, what)
    try:
        with open(p, "rb") as fh:
            data = fh.read(MAX_INPUT_BYTES + 1)  # a file that grows while read stays bounded
    except OSError as exc:
        raise InputError(
            f"'{p}': cannot read it ({exc.strerror}); check the path and permissions"
        ) from None
    if len(data) > MAX_INPUT_BYTES:
        raise _grew(p)
    return data


def encoding_problem(data: bytes) -> str | None:
    """What is wrong with ``data`` as UTF-8 text, where it is a known other encoding
    (UTF-16 or UTF-32, with or without a byte-order mark), else None."""
    head = data[:4096]
    if head.startswith((b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff")):
        return "is UTF-32 text; save it as UTF-8 CSV"
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        return "is UTF-16 text (it starts with a UTF-16 byte-order mark); save it as UTF-8 CSV"
    if len(head) >= 8:
        even, odd = head[0::2], head[1::2]
        if odd.count(0) > 0.4 * len(odd) and even.count(0) < 0.05 * len(even):
            return "is UTF-16 (little-endian) text; save it as UTF-8 CSV"
        if even.count(0) > 0.4 * len(even) and odd.count(0) < 0.05 * len(odd):
            return "is UTF-16 (big-endian) text; save it as UTF-8 CSV"
    return None


def separator_hint(header: list[str] | tuple[str, ...], cells: list[str]) -> str:
    """A hint for a row whose width differs from a one-cell header: the table is
    separated by semicolons (often with decimal commas) or tabs, not commas."""
    if len(header) != 1:
        return ""
    for sep, name in ((";", "semicolons"), ("\t", "tabs")):
        if sep in header[0]:
            decimal = " with decimal commas" if sep == ";" and len(cells) > 1 else ""
            return (
                f"; the header is separated by {name}{decimal}, not commas: save the table as"
                " comma-separated CSV with '.' decimals"
            )
    return ""


_CONTROL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
_NOT_CONTROL = bytes(b for b in range(256) if not (b < 32 and b not in (9, 10, 13) or b == 127))

_BINARY_MAGIC = {
    b"\x1f\x8b": "gzip-compressed; decompress it first (gunzip)",
    b"PK\x03\x04": "a zip archive; extract the CSV first",
    b"\x89PNG": "a PNG image, not a recording",
    b"%PDF": "a PDF document, not a recording",
    b"BZh": "bzip2-compressed; decompress it first (bunzip2)",
    b"\xfd7zXZ": "xz-compressed; decompress it first (unxz)",
}


def read_text(path: str | os.PathLike) -> str:
    """Return the text of a UTF-8 file, refusing empty and binary files.

    Raises
    ------
    InputError
        Missing or unreadable file, empty file, compressed or binary content, text that
        is not UTF-8 or that holds control characters.
    """
    p = Path(path)
    data = read_input_bytes(p)
    if not (data[:4096].strip() or data.strip()):
        raise InputError(f"'{p}': file is empty; it needs a header line and data rows")
    for magic, what in _BINARY_MAGIC.items():
        if data.startswith(magic):
            raise InputError(f"'{p}': is {what}")
    enc = encoding_problem(data)
    if enc is not None:
        raise InputError(f"'{p}': {enc}")
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data[:nul].count(b"\n") + 1
        raise InputError(
            f"{where(p, line)}: holds NUL bytes, so it is a binary file, not a CSV; export it as text"
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(
            f"{where(p, line)}: byte 0x{data[exc.start]:02x} is not UTF-8 text; "
            "is it a binary file? save the table as UTF-8 CSV"
        ) from None
    # control characters: one C pass over the bytes that keeps only them (a regex over a
    # large text is slow), then the regex to locate the first
    bad = _CONTROL.search(text) if data.translate(None, _NOT_CONTROL) else None
    if bad is not None:
        line = text.count("\n", 0, bad.start()) + 1
        raise InputError(
            f"{where(p, line)}: control character {bad.group()!r} in the text, so it is not a CSV table;"
            " check that this is the exported recording"
        )
    return text


@dataclass(frozen=True)
class Table:
    """A parsed text table: header rows, data rows as strings, and their line numbers.

    Attributes
    ----------
    header:
        The first ``n_header`` non-blank rows, cells stripped of surrounding spaces.
    rows:
        The data rows (cells stripped), blank rows skipped.
    lines:
        ``(n_rows,)`` int64, the 1-based file line of each data row.
    """

    path: Path
    header: tuple[tuple[str, ...], ...]
    rows: list[list[str]]
    lines: np.ndarray


def read_table(path: str | os.PathLike, n_header: int = 1, *, text: str | None = None) -> Table:
    """Split a comma-separated file into ``n_header`` header rows and data rows.

    Rows whose cells are all empty are skipped. A data row with another number of cells
    than the (last) header row is refused, naming its line.
    """
    p = Path(path)
    if text is None:
        text = read_text(p)
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    header: list[tuple[str, ...]] = []
    rows: list[list[str]] = []
    lines: list[int] = []
    try:
        for row in reader:
            if not any(cell.strip() for cell in row):
                continue
            cells = [cell.strip() for cell in row]
            if len(header) < n_header:
                header.append(tuple(cells))
            else:
                rows.append(cells)
                lines.append(reader.line_num)
    except csv.Error as exc:
        raise InputError(
            f"{where(p, reader.line_num)}: not a readable CSV row ({exc}); fix the quoting or the file"
        ) from None
    if len(header) < n_header:
        raise InputError(f"'{p}': has no header line; it needs a header and data rows")
    if not rows:
        raise InputError(f"'{p}': has a header but no data rows; the recording is empty")
    width = len(header[-1])
    for cells, line in zip(rows, lines, strict=True):
        if len(cells) != width:
            raise InputError(
                f"{where(p, line)}: has {len(cells)} cells but the header has {width};"
                " every row needs one value per column" + separator_hint(header[-1], cells)
            )
    return Table(p, tuple(header), rows, np.asarray(lines, dtype=np.int64))


def numeric_block(
    table: Table, columns: list[int], names: list[str], *, allow_nonfinite: bool = False
) -> np.ndarray:
    """Parse the given columns of a table as float64, naming the first bad cell.

    Parameters
    ----------
    table:
        A table from :func:`read_table`.
    columns:
        Column positions to read.
    names:
        The column names used in messages, one per position.
    allow_nonfinite:
        When False (the default), NaN and inf are refused naming the line and column.

    Returns
    -------
    ``(n_rows, len(columns))`` float64.
    """
    sub = [[row[c] for c in columns] for row in table.rows]
    try:
        out = np.array(sub, dtype=np.float64).reshape(len(sub), len(columns))
    except (ValueError, OverflowError):
        for r, cells in enumerate(sub):
            for k, cell in enumerate(cells):
                try:
                    float(cell)
                except (ValueError, OverflowError):
                    shown = cell if len(cell) <= 40 else cell[:37] + "..."
                    what = "an empty cell" if cell == "" else f"{shown!r}"
                    raise InputError(
                        f"{where(table.path, int(table.lines[r]), names[k])}: cannot read {what} as a number;"
                        " fix or remove that row"
                    ) from None
        raise  # pragma: no cover - numpy refused but every cell parsed: not expected
    if not allow_nonfinite:
        bad = ~np.isfinite(out)
        if bad.any():
            rows_bad = np.flatnonzero(bad.any(axis=1))
            r = int(rows_bad[0])
            k = int(np.flatnonzero(bad[r])[0])
            run = 1
            while run < rows_bad.size and rows_bad[run] == r + run:
                run += 1
            extent = (
                ""
                if run == 1
                else f" (a run of {run} rows, to line {int(table.lines[r + run - 1])})"
            )
            total = "" if rows_bad.size == run else f"; {rows_bad.size} rows in all"
            raise InputError(
                f"{where(table.path, int(table.lines[r]), names[k])}: value {float(out[r, k])!r} is not finite{extent}{total};"
                " remove or repair those rows"
            )
    return out


def fast_columns(text: str | bytes, n_header: int = 1) -> list[np.ndarray] | None:
    """All data cells as float64 columns through pyarrow's CSV reader, or None.

    The fast path of a well-formed numeric table (about 20 times the speed of the
    ``csv`` module here). It gives up, returning None, on anything unusual: a cell that
    is not a number, a missing or non-finite value, blank or ragged rows, quoting. The
    caller then takes the careful path (:func:`read_table` and :func:`numeric_block`),
    which names the line and column of the problem. Data row ``i`` is file line
    ``n_header + 1 + i`` whenever this returns columns (read-only views of Arrow's
    buffers: no copy is made here).
    """
    import pyarrow as pa
    from pyarrow import csv as pacsv

    data = text if isinstance(text, bytes) else text.encode("utf-8")
    if b'"' in data or b"\r" in data:
        return None
    first = data[: data.find(b"\n")] if b"\n" in data else data
    n_cols = first.count(b",") + 1
    try:
        tbl = pacsv.read_csv(
            io.BytesIO(data),
            read_options=pacsv.ReadOptions(skip_rows=n_header, autogenerate_column_names=True),
            parse_options=pacsv.ParseOptions(ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                strings_can_be_null=False,
                column_types={f"f{i}": pa.float64() for i in range(n_cols)},
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):
        return None
    # Blank lines become rows of nulls (refused below), ragged rows and quoting are
    # refused above, so every line after the header is a row: no need to count them.
    if tbl.num_rows == 0:
        return None
    cols = []
    for col in tbl.columns:
        if not pa.types.is_floating(col.type) and not pa.types.is_integer(col.type):
            return None
        if col.null_count:
            return None
        arr = col.to_numpy().astype(np.float64, copy=False)
        if not np.isfinite(arr).all():
            return None
        cols.append(arr)
    return cols


class InputScan(NamedTuple):
    """What :func:`scan_input` found in a file, read once in pieces."""

    first_line: bytes | None
    """The bytes before the first newline (``None``: no newline in the first MiB)."""
    n_rows: int
    """The lines after the first one (a last line without its newline counts)."""
    plain: bool
    """No quote character and no carriage return anywhere in the file."""
    n_bytes: int = 0
    """The file's size as read."""


#: Bytes read at a time by :func:`scan_input`, into one buffer used again and again.
SCAN_CHUNK_BYTES = 1 << 20


def scan_input(path: str | os.PathLike, what: str = "recording") -> InputScan:
    """Count the lines of an input file and look for quotes and carriage returns, with
    the checks and messages of :func:`read_input_bytes`, without holding the file in
    memory (one reused buffer of :data:`SCAN_CHUNK_BYTES`).

    A recording of an hour is about 100 MB of text; holding it as one bytes object costs
    as much memory again as the parsed arrays, and fresh memory is what a long file's
    reading spends most of its time on.
    """
    p = Path(path)
    check_input_file(p, what)
    buf = bytearray(SCAN_CHUNK_BYTES)
    octets = np.frombuffer(buf, dtype=np.uint8)  # newlines counted by numpy: 4x bytes.count
    first: bytes | None = None
    newlines = total = 0
    plain = True
    last = b"\n"
    try:
        with open(p, "rb", buffering=0) as fh:
            while (n := fh.readinto(buf)) > 0:
                if total == 0:
                    end = buf.find(b"\n", 0, n)
                    first = bytes(buf[:end]) if end >= 0 else None
                total += n
                if total > MAX_INPUT_BYTES:
                    raise _grew(p)
                newlines += int(np.count_nonzero(octets[:n] == ord("\n")))
                if plain and (buf.find(b'"', 0, n) >= 0 or buf.find(b"\r", 0, n) >= 0):
                    plain = False
                last = buf[n - 1 : n]
    except OSError as exc:
        raise InputError(
            f"'{p}': cannot read it ({exc.strerror}); check the path and permissions"
        ) from None
    n_lines = newlines + (0 if last == b"\n" else 1)
    return InputScan(first, max(n_lines - 1, 0), plain, total)


#: Files up to this size are parsed whole by pyarrow's threaded reader (on two cores about
#: twice as fast as one batch at a time; it holds the parsed table beside the arrays
#: returned, about the size of those arrays again); larger files are read one batch at a
#: time on one thread, so that no copy of a long recording's table is kept.
WHOLE_READ_BYTES = 256 << 20


def fast_file_columns(
    path: str | os.PathLike, scan: InputScan, groups: list[list[int]]
) -> list[np.ndarray] | None:
    """The data cells of a one-header-line numeric file as float64 arrays, or None.

    :func:`fast_columns` for a file on disk, parsed straight into the arrays returned:
    ``groups[k]`` names the columns of the ``k``-th, an ``(n, len(groups[k]))``
    C-contiguous array. A file up to :data:`WHOLE_READ_BYTES` is parsed whole on every
    core, a larger one in record batches on one thread (no copy of its table kept). It
    gives up, returning None, where :func:`fast_columns` does (a cell that is not a
    number, a missing or non-finite value, blank or ragged rows, quoting), and where the
    rows read are not the lines that :func:`scan_input` counted (the file changed between
    the two reads). Data row ``i`` is file line ``2 + i``.
    """
    import pyarrow as pa
    from pyarrow import csv as pacsv

    if not scan.plain or scan.first_line is None or scan.n_rows == 0:
        return None
    n_cols = scan.first_line.count(b",") + 1
    n = scan.n_rows
    outs = [np.empty((n, len(g))) for g in groups]
    dest = {c: (k, i) for k, g in enumerate(groups) for i, c in enumerate(g)}

    def put(columns, at: int, rows: int) -> bool:
        """Copy one batch's (or the table's) columns into ``outs`` from row ``at``."""
        if len(columns) != n_cols or at + rows > n:
            return False
        for j, col in enumerate(columns):
            if col.null_count or not pa.types.is_float64(col.type):
                return False
            chunks = col.chunks if isinstance(col, pa.ChunkedArray) else [col]
            start = at
            for chunk in chunks:
                arr = chunk.to_numpy(zero_copy_only=True)
                if not np.isfinite(arr).all():
                    return False
                if j in dest:
                    k, i = dest[j]
                    outs[k][start : start + arr.shape[0], i] = arr
                start += arr.shape[0]
        return True

    whole = scan.n_bytes <= WHOLE_READ_BYTES
    options = {
        "read_options": pacsv.ReadOptions(
            skip_rows=1, autogenerate_column_names=True, use_threads=whole
        ),
        "parse_options": pacsv.ParseOptions(ignore_empty_lines=False),
        "convert_options": pacsv.ConvertOptions(
            strings_can_be_null=False,
            column_types={f"f{i}": pa.float64() for i in range(n_cols)},
        ),
    }
    try:
        if whole:
            table = pacsv.read_csv(str(path), **options)
            at = table.num_rows
            if not put(table.columns, 0, at):
                return None
            del table
        else:
            at = 0
            for batch in pacsv.open_csv(str(path), **options):
                if not put(batch.columns, at, batch.num_rows):
                    return None
                at += batch.num_rows
    except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError, OSError):
        return None
    return outs if at == n else None


def stack_columns(cols: list[np.ndarray]) -> np.ndarray:
    """``(n, len(cols))`` C-contiguous array of equal-length columns (one write each)."""
    out = np.empty((cols[0].shape[0], len(cols)))
    for i, c in enumerate(cols):
        out[:, i] = c
    return out
