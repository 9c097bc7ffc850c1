"""Atomic output: a file appears whole or not at all, and never over another one.

Every output is written to a temporary sibling (``.NAME.XXXX.part``) and then claimed:
without ``force`` by a hard link (``os.link`` fails when the path exists, so the check
for an existing file and the write are one step: of two runs writing one path, exactly
one wins and the other is refused), with ``force`` by ``os.replace``. A set of outputs
written together (:func:`output_set`) is claimed only once every member is complete,
and the members already claimed are removed when a later one fails, so a set is never
left half-written. Any OS error on the way (a read-only folder, a full disk, a folder
where a file is expected) becomes one :class:`~pipeline.errors.OutputError` line that
names the path.

Names that come from a study (subjects, trials) are turned into file names by
:func:`safe_name` (injective, never a path), and CSV text cells that a spreadsheet would
run as a formula are neutralised by :func:`neutralise_formulas`.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
import urllib.parse
from collections.abc import Iterable, Iterator
from pathlib import Path

from .errors import OutputError

__all__ = [
    "check_writable",
    "check_outputs",
    "atomic_path",
    "output_set",
    "write_text_atomic",
    "write_csv",
    "safe_name",
    "check_distinct_names",
    "neutralise_formulas",
]

#: Starts of a text cell that a spreadsheet reads as a formula (OWASP "CSV injection").
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")

#: OS errors of ``os.link`` on a file system without hard links (then: create-exclusive).
_NO_LINK = {errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK, errno.ENOSYS}


def _os_error(path: Path, exc: OSError, doing: str = "cannot write") -> OutputError:
    reason = exc.strerror or exc.__class__.__name__
    if isinstance(exc, IsADirectoryError) or (path.is_dir() and not path.is_symlink()):
        fix = "it is a folder; name a file"
    elif exc.errno == errno.ENOSPC:
        fix = "free some space or choose another place"
    elif isinstance(exc, PermissionError) or exc.errno == errno.EROFS:
        fix = "choose a folder you can write to"
    else:
        fix = "choose another path"
    return OutputError(f"'{path}': {doing} ({reason}); {fix}")


def check_writable(path: str | os.PathLike, force: bool) -> Path:
    """Refuse an output that exists (unless ``force``) or cannot be a file; make its
    folder; return the path.

    This is the early check that saves the work; the write itself
    (:func:`atomic_path`) checks again in the same step as it claims the path.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"'{p}': is a folder; name a file to write")
    if (p.exists() or p.is_symlink()) and not force:
        raise OutputError(f"'{p}': output exists; choose another path or pass --force to overwrite")
    parent = p.parent
    for up in (parent, *parent.parents):
        if up.exists() or up.is_symlink():
            if not up.is_dir():
                raise OutputError(f"'{up}': is not a folder, so '{p}' cannot be written there")
            break
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _os_error(parent, exc, "cannot make the folder") from None
    return p


def _umask() -> int:
    """The process's umask (read without changing it where the system allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore
    os.umask(mask)
    return mask


def check_outputs(paths: Iterable[str | os.PathLike | None], force: bool) -> list[Path]:
    """:func:`check_writable` for each of ``paths`` (``None`` skipped), and refuse two
    outputs on one path (``--out X --summary X``)."""
    seen: dict[str, Path] = {}
    out = []
    for path in paths:
        if path is None:
            continue
        p = Path(path)
        key = os.path.normcase(os.path.abspath(p)).casefold()
        if key in seen:
            raise OutputError(
                f"'{p}': named for two outputs (also as '{seen[key]}'); give each output its own path"
            )
        seen[key] = p
        out.append(check_writable(p, force))
    return out


def _temp_beside(p: Path) -> Path:
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name[:80]}.", suffix=".part", dir=p.parent)
    except OSError as exc:
        raise _os_error(p, exc) from None
    os.close(fd)
    return Path(tmp)


def _claim(tmp: Path, p: Path, force: bool) -> None:
    """Move the finished ``tmp`` onto ``p``; without ``force`` only if ``p`` is free."""
    exists = OutputError(
        f"'{p}': output exists (written meanwhile by another run?); choose another path or"
        " pass --force to overwrite"
    )
    try:
        if force:
            if p.is_dir():
                raise IsADirectoryError(errno.EISDIR, "Is a directory", str(p))
            os.replace(tmp, p)
            return
        try:
            os.link(tmp, p)
        except FileExistsError:
            raise exists from None
        except OSError as exc:
            if exc.errno not in _NO_LINK:
                raise
            # no hard links here: reserve the name exclusively, then move onto it
            try:
                fd = os.open(p, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                raise exists from None
            os.close(fd)
            os.replace(tmp, p)
        else:
            os.unlink(tmp)
    except OSError as exc:
        raise _os_error(p, exc) from None


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; claim ``path`` with it only on success.

    Without ``force`` the claim fails (:class:`~pipeline.errors.OutputError`) when
    ``path`` exists by then; an OS error while writing is one such error naming
    ``path``; the temporary file never stays behind.
    """
    with output_set(force) as claim:
        yield claim(path)


@contextlib.contextmanager
def output_set(force: bool = False) -> Iterator:
    """Write several outputs as one: ``claim(path)`` returns the temporary path to write
    ``path``'s content to; on leaving the block every path is claimed, or none is.

    Two members on one path are refused. If claiming one fails, those claimed before it
    are removed again (without ``force``: they were new) and the error is raised.
    """
    members: list[tuple[Path, Path]] = []
    seen: set[str] = set()

    def claim(path: str | os.PathLike) -> Path:
        p = Path(path)
        key = os.path.normcase(os.path.abspath(p)).casefold()
        if key in seen:
            raise OutputError(f"'{p}': named for two outputs; give each output its own path")
        seen.add(key)
        tmp = _temp_beside(p)
        members.append((tmp, p))
        return tmp

    try:
        try:
            yield claim
        except OSError as exc:  # writing a member: a full disk, a vanished folder
            failed = Path(exc.filename) if exc.filename else None
            target = next((p for t, p in members if failed == t), None) or (
                members[-1][1] if members else Path(str(exc.filename))
            )
            raise _os_error(target, exc) from None
        done: list[Path] = []
        try:
            mode = 0o666 & ~_umask()  # as a plain open() would (mkstemp makes 0600)
            for tmp, p in members:
                os.chmod(tmp, mode)
                _claim(tmp, p, force)
                done.append(p)
        except BaseException:
            if not force:
                for p in done:
                    with contextlib.suppress(OSError):
                        p.unlink()
            raise
    finally:
        for tmp, _ in members:
            with contextlib.suppress(OSError):
                tmp.unlink()


def write_text_atomic(path: str | os.PathLike, text: str, force: bool = False) -> None:
    """``text`` (UTF-8) to ``path``, atomically (:func:`atomic_path`)."""
    with atomic_path(path, force) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _formula_like(value: object) -> bool:
    if not isinstance(value, str) or not value.startswith(FORMULA_STARTS):
        return False
    try:
        float(value)  # a signed number is data, not a formula
    except ValueError:
        return True
    return False


def neutralise_formulas(frame):
    """A copy of ``frame`` whose text cells that start like a formula (``=``, ``+``,
    ``-``, ``@``, tab, carriage return) and are not numbers begin with ``'``, so that a
    spreadsheet shows them as text instead of running them (manifest text such as a
    subject named ``=HYPERLINK(...)``). Numbers, and text starting otherwise, are kept."""
    import pandas as pd
    from pandas.api import types

    out = frame
    for c in frame.columns:
        col = frame[c]
        if types.is_numeric_dtype(col) or types.is_datetime64_any_dtype(col):
            continue
        try:  # text cells that start like a formula (vectorised; others are NaN here)
            cand = col.str.startswith(FORMULA_STARTS).fillna(False).astype(bool)
        except AttributeError:  # no .str on this column: every cell looked at
            cand = pd.Series(True, index=col.index)
        if not cand.any():
            continue
        mask = cand & col.map(_formula_like).astype(bool)
        if mask.any():
            if out is frame:
                out = frame.copy()
            out[c] = col.astype(object).where(~mask, "'" + col.astype(str))
    return out


def write_csv(frame, path: str | os.PathLike) -> None:
    """``frame`` as CSV to ``path`` (a temporary path of this module), formulas
    neutralised (:func:`neutralise_formulas`)."""
    neutralise_formulas(frame).to_csv(path, index=False)


def safe_name(name: str, limit: int = 120) -> str:
    """A file name for ``name`` (a subject, a trial) that stays one name inside its
    folder: letters, digits, ``_``, ``-``, ``.`` and ``~`` kept, every other character
    percent-encoded (``/`` -> ``%2F``, space -> ``%20``, ``%`` -> ``%25``), a leading dot
    encoded (no hidden file, never ``.`` or ``..``). Distinct names give distinct file
    names (percent-encoding is injective); a name longer than ``limit`` is cut and ends
    with a digest of the whole."""
    text = urllib.parse.quote(str(name), safe="")
    if text.startswith("."):
        text = "%2E" + text[1:]
    if not text:
        text = "%00empty"
    if len(text) > limit:
        import hashlib

        digest = hashlib.sha256(str(name).encode("utf-8")).hexdigest()[:16]
        text = text[: limit - 17] + "~" + digest
    return text


def check_distinct_names(names: Iterable[str], what: str, where: str) -> None:
    """Refuse two ``names`` whose file names (:func:`safe_name`) are equal on a file
    system that ignores case (``S01`` and ``s01``)."""
    seen: dict[str, str] = {}
    for name in names:
        key = safe_name(name).casefold()
        if key in seen and seen[key] != name:
            raise OutputError(
                f"'{where}': {what} {seen[key]!r} and {name!r} would share one output file;"
                " rename one of them"
            )
        seen[key] = name
