"""Xsens MT Manager text export (``.txt``): ``//`` comment lines, a header row, data rows.

Layout (``neura-sparse-sample/rawimu/*.txt``, Xsens Awinda, firmware 4.3.4)::

    // Start Time: Unknown
    // Update Rate: 100.0Hz
    // Filter Profile: human (46.1)
    // Option Flags: AHS Disabled ICC Disabled
    // Firmware Version: 4.3.4
    PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z,Quat_q0,...

The columns depend on what was ticked in MT Manager's export settings; this reader needs
``Acc_X/Y/Z`` and ``Gyr_X/Y/Z`` (calibrated inertial data) and uses, when present:

- ``PacketCounter``: a 16-bit counter that advances by one per sample and wraps from
  65535 to 0 (wraps are undone). It is a *sample* counter: a step of ``k`` means ``k - 1``
  lost samples, filled like every other reader's (:mod:`pipeline.io.repair`), and an
  exact repeat is dropped; in the real exports it steps by one on every row.
- ``SampleTimeFine``: the device clock in ticks of 100 us (32 bits, wraps undone); used as
  the time stamps when every row has one. MT Manager leaves it empty for Awinda exports
  like the real ones: then it is ignored, with a note.
- ``Quat_q0..q3`` (scalar first): the device's orientation estimate, used to check the
  gyroscope unit (below).
- The ``// Update Rate: 100.0Hz`` line: the nominal rate; a different nominal rate given
  by the caller is refused.

Other columns (``Mag_*``, ``FreeAcc_*``, ``Euler``, ``StatusWord``, ...) are ignored. The
delimiter is a comma (as in the real files), a tab or a semicolon, read from the header.

Units
-----
The export does not write units; Xsens's convention is acceleration in m/s^2 and angular
rate in rad/s (MT Manager can be set to deg/s). The accelerometer unit is checked by
gravity at rest (:func:`~pipeline.io.gravity_check`; the real exports read 9.8 m/s^2).
The gyroscope unit, which gravity cannot check, is checked against the file's own
orientation quaternions when they are there: the angle between successive quaternions
times the rate is the angular speed in rad/s, and the median ratio of ``|gyr|`` to it is
1 for rad/s (1.00 on the real exports) and 57.3 for deg/s
(:func:`gyro_unit_by_orientation`). A disagreement is refused, naming ``gyr_unit``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError, where
from ._common import RawImu
from ._csv import numeric_block, read_table

__all__ = ["parse_xsens", "is_xsens_text", "gyro_unit_by_orientation", "split_comment_header"]

_RATE = re.compile(r"^//\s*Update\s*Rate\s*:\s*(.*?)\s*(?:Hz)?\s*$", re.IGNORECASE)
_COUNTER_MODULO = 1 << 16
_TICK_MODULO = 1 << 32
_TICK_S = 1e-4
_RAD = 180.0 / np.pi


def split_comment_header(text: str) -> tuple[list[tuple[int, str]], str, str, int]:
    """The leading ``//`` lines, the text with them blanked, and the header line.

    Returns ``(comments, blanked, header, header_line)``: ``comments`` are ``(line,
    text)`` pairs (1-based lines, the ``//`` kept); ``blanked`` is ``text`` with those
    lines emptied, so that a table reader skips them and still counts file lines;
    ``header`` is the first line that is not a comment (empty when there is none) and
    ``header_line`` its 1-based line.
    """
    lines = text.split("\n")
    comments = []
    k = 0
    while k < len(lines) and (lines[k].lstrip().startswith("//") or not lines[k].strip()):
        if lines[k].strip():
            comments.append((k + 1, lines[k].strip()))
        k += 1
    header = lines[k].strip() if k < len(lines) else ""
    blanked = "\n" * k + "\n".join(lines[k:])
    return comments, blanked, header, k + 1


def _cells(header: str) -> list[str]:
    for sep in (",", "\t", ";"):
        if sep in header:
            return [c.strip() for c in header.split(sep)]
    return [header.strip()]


def is_xsens_text(text: str) -> bool:
    """True for an MT Manager export: an ``// Update Rate`` line, or a header naming
    ``PacketCounter`` or ``Acc_X`` and ``Gyr_X`` after ``//`` lines."""
    comments, _, header, _ = split_comment_header(text[:65536])
    if any(_RATE.match(c) for _, c in comments):
        return True
    cells = set(_cells(header))
    return bool(comments) and ("PacketCounter" in cells or {"Acc_X", "Gyr_X"} <= cells)


def gyro_unit_by_orientation(
    quat: np.ndarray, gyr: np.ndarray, fs_hz: float, *, min_rate_rad_s: float = 0.5
) -> tuple[str | None, str]:
    """The angular-rate unit that a device's orientation quaternions imply.

    Parameters
    ----------
    quat:
        ``(n, 4)`` orientation quaternions, one per sample (either component order: only
        the angle between successive ones is used, ``2 arccos |<q_k, q_k+1>|``).
    gyr:
        ``(n, 3)`` angular rate in the file's unit.
    fs_hz:
        The sampling rate.
    min_rate_rad_s:
        Only samples turning faster than this (by the quaternions) are compared, so that
        noise at rest does not decide.

    Returns
    -------
    ``(unit, note)``: ``"rad_s"`` or ``"deg_s"`` when the median ratio of ``|gyr|`` to
    the quaternions' angular speed is within 15 % of 1 or of 57.3, else ``None``; the
    note says what was found.
    """
    q = np.asarray(quat, dtype=np.float64)
    norm = np.linalg.norm(q, axis=1)
    ok = np.isfinite(norm) & (norm > 0)
    if q.shape[0] < 3 or not ok.all():
        return None, "gyroscope unit not checked: the orientation quaternions are incomplete"
    q = q / norm[:, None]
    dot = np.clip(np.abs(np.einsum("ij,ij->i", q[1:], q[:-1])), 0.0, 1.0)
    w_q = 2.0 * np.arccos(dot) * fs_hz
    g = np.linalg.norm(np.asarray(gyr, dtype=np.float64), axis=1)
    g = 0.5 * (g[1:] + g[:-1])
    moving = w_q > min_rate_rad_s
    if moving.sum() < 10:
        return None, "gyroscope unit not checked: the orientation barely turns in this recording"
    ratio = float(np.median(g[moving] / w_q[moving]))
    found = f"|gyr| / orientation rate = {ratio:.3g} over {int(moving.sum())} turning samples"
    if abs(ratio - 1.0) <= 0.15:
        return "rad_s", f"gyroscope unit checked by the orientation quaternions: rad/s ({found})"
    if abs(ratio / _RAD - 1.0) <= 0.15:
        return "deg_s", f"gyroscope unit checked by the orientation quaternions: deg/s ({found})"
    return None, f"gyroscope unit check inconclusive ({found}; 1 for rad/s, 57.3 for deg/s)"


def _unwrap(values: np.ndarray, modulo: int) -> tuple[np.ndarray, int]:
    """Undo wraps of an unsigned counter: a fall from the top quarter to the bottom one."""
    v = values.copy()
    d = np.diff(v)
    quarter = modulo // 4
    wraps = np.flatnonzero((d < 0) & (v[:-1] >= modulo - quarter) & (v[1:] < quarter))
    for i in wraps:
        v[i + 1 :] += modulo
    return v, int(wraps.size)


def _integers(table, col: int, name: str, values: np.ndarray) -> None:
    bad = (values != np.rint(values)) | (values < 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(
            f"{where(table.path, int(table.lines[i]), name)}: {float(values[i])!r} is not a"
            f" non-negative integer; {name} counts samples: is this an Xsens MT Manager export?"
        )


def parse_xsens(path: Path, text: str) -> RawImu:
    comments, blanked, header_line, header_no = split_comment_header(text)
    if not header_line:
        raise InputError(
            f"'{path}': holds only '//' comment lines; an Xsens export needs a header row"
            " (PacketCounter,...,Acc_X,...) and data rows"
        )
    sep = next((s for s in (",", "\t", ";") if s in header_line), ",")
    if sep != ",":
        # a tab- or semicolon-separated export holds no commas (cells are numbers)
        comma = blanked.find(",")
        if comma >= 0:
            raise InputError(
                f"{where(path, blanked.count(chr(10), 0, comma) + 1)}: a comma in a"
                f" {'tab' if sep == chr(9) else 'semicolon'}-separated export (a decimal comma?);"
                " export with a decimal point"
            )
        blanked = blanked.replace(sep, ",")
    table = read_table(path, 1, text=blanked)
    cells = list(table.header[0])
    notes: list[str] = []
    rate = None
    rate_line = None
    for line, c in comments:
        m = _RATE.match(c)
        if m is not None:
            try:
                rate = float(m.group(1))
            except ValueError:
                rate = float("nan")
            rate_line = line
            if not (np.isfinite(rate) and rate > 0):
                raise InputError(
                    f"{where(path, line)}: the update rate {m.group(1)!r} Hz is not a positive number;"
                    " correct the '// Update Rate:' line or delete it and give the rate (--fs)"
                )
        elif c.lower().startswith(("// filter profile", "// firmware version")):
            notes.append(c.lstrip("/ ").strip())
    col = {}
    for j, name in enumerate(cells):
        if name in col:
            raise InputError(f"{where(path, header_no, name)}: column appears twice; keep one")
        col[name] = j
    need = ["Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"]
    missing = [c for c in need if c not in col]
    if missing:
        hint = ""
        if missing[0].startswith("Acc") and "FreeAcc_X" in col:
            hint = (
                " (FreeAcc_* has gravity removed in the earth frame: it is not what an IMU reads)"
            )
        raise InputError(
            f"{where(path, header_no, missing[0])}: column missing{hint}; export the calibrated"
            " inertial data (Acc_X/Y/Z and Gyr_X/Y/Z) in MT Manager's export settings"
        )
    use = [col[c] for c in need]
    block = numeric_block(table, use, need)
    counter = None
    if "PacketCounter" in col:
        counter = numeric_block(table, [col["PacketCounter"]], ["PacketCounter"])[:, 0]
        _integers(table, col["PacketCounter"], "PacketCounter", counter)
        counter, n_wraps = _unwrap(counter, _COUNTER_MODULO)
        if n_wraps:
            notes.append(f"PacketCounter wrapped from 65535 to 0 {n_wraps} times (undone)")
    else:
        notes.append("no PacketCounter column: lost samples cannot be detected")
    time_s = None
    if "SampleTimeFine" in col:
        j = col["SampleTimeFine"]
        empty = np.array([row[j] == "" for row in table.rows])
        if empty.all():
            notes.append("SampleTimeFine is empty on every row: no time stamps (ignored)")
        elif empty.any():
            i = int(np.argmax(empty))
            raise InputError(
                f"{where(path, int(table.lines[i]), 'SampleTimeFine')}: empty here but set on other rows;"
                " re-export the file, or delete the column to read it without time stamps"
            )
        else:
            ticks = numeric_block(table, [j], ["SampleTimeFine"])[:, 0]
            _integers(table, j, "SampleTimeFine", ticks)
            ticks, n_wraps = _unwrap(ticks, _TICK_MODULO)
            time_s = (ticks - ticks[0]) * _TICK_S
            notes.append(
                "time stamps from SampleTimeFine (100 us ticks)"
                + (f", {n_wraps} wraps of its 32 bits undone" if n_wraps else "")
            )
    quat_cols = [f"Quat_q{k}" for k in range(4)]
    measured = None
    fs_check = rate
    if fs_check is None and time_s is not None and time_s.size > 1:
        steps = np.diff(time_s)
        steps = steps[steps > 0]
        fs_check = 1.0 / float(np.median(steps)) if steps.size else None
    if all(c in col for c in quat_cols):
        try:
            quat = numeric_block(table, [col[c] for c in quat_cols], quat_cols)
        except InputError:
            quat = None
            notes.append("gyroscope unit not checked: the Quat_* columns are not all numbers")
        if quat is not None and fs_check:
            measured, note = gyro_unit_by_orientation(quat, block[:, 3:6], fs_check)
            notes.append(note)
        elif quat is not None:
            notes.append("gyroscope unit not checked: no rate in the file")
    else:
        notes.append("no Quat_q0..q3 columns: the gyroscope unit (rad/s) cannot be checked")
    ignored = [c for c in cells if c not in need and c not in ("PacketCounter", "SampleTimeFine")]
    if ignored:
        notes.append(f"columns ignored: {', '.join(ignored)}")
    if rate is None:
        notes.append("no '// Update Rate:' line: give the nominal rate (--fs)")
    return RawImu(
        path=path,
        fmt="xsens",
        acc=block[:, 0:3],
        gyr=block[:, 3:6],
        acc_unit="m_s2",
        gyr_unit="rad_s",
        unit_source="Xsens export convention (acc m/s^2, gyr rad/s)",
        lines=table.lines,
        time_s=time_s,
        time_name="SampleTimeFine",
        counter=counter,
        counter_name="PacketCounter",
        counter_kind="sample" if counter is not None else None,
        notes=notes,
        require_gravity_check=True,
        fs_stated_hz=rate,
        fs_stated_name=f"'// Update Rate' (line {rate_line})" if rate_line else "",
        gyr_unit_measured=measured,
    )
