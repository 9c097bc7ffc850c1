"""The ``gaitcal`` command line.

Exit codes: 0 success, 2 bad input (one-line message, no traceback), 1 internal error.
Subcommand modules are imported lazily (see :mod:`calib.commands`). The runtime's
subcommands run on a plain install; those that fit (:data:`NEEDS`) need the ``calib``
extra, and say so in one line (exit 2) where it is not installed.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from pipeline._version import __version__
from pipeline.errors import GaitcalError

#: subcommand -> (module under calib.commands, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("simulate", "simulate a bracelet pair's walks with mocap and truth"),
    "inspect": ("inspect", "report rate, gaps, duplicates, units and length of a recording"),
    "convert": ("convert", "convert a recording to the canonical CSV"),
    "process": ("process", "run the runtime pipeline: strides and trial summaries"),
    "evaluate": ("evaluate", "agreement of IMU strides with mocap (Table 1 layout)"),
    "calibrate": ("calibrate", "fit thresholds, rates and scales; write a calibration file"),
    "cohort": ("cohort", "calibrate every subject of a study, in batches or on Dask"),
    "demo": ("demo", "simulate a paper-like pair and show what gaitcal does"),
}

#: The ``calib`` extra's top-level modules (pyproject.toml): the twin and the fitter's,
#: and Dask's for a cohort.
JAX_MODULES = ("jax", "jaxlib", "equinox", "optimistix")
DASK_MODULES = ("dask", "distributed")
#: subcommand -> the modules of the ``calib`` extra it imports
NEEDS: dict[str, tuple[str, ...]] = {
    "calibrate": JAX_MODULES,
    "cohort": JAX_MODULES + DASK_MODULES,
    "demo": JAX_MODULES,
}
EXTRA_HINT = "pip install 'gaitcal[calib]'"


def first_missing(modules: tuple[str, ...]) -> str | None:
    """The first of ``modules`` that cannot be imported here (found without importing it)."""
    for name in modules:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):  # a broken install, or an import blocked on purpose
            found = False
        if not found:
            return name
    return None


def _extra_missing(command: str, module: str) -> str:
    return f"{command} needs the calib extra ({module} is not installed): {EXTRA_HINT}"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse exits 2 already; keep it one line
        self.exit(2, f"{self.prog}: error: {message}\n")


def _available() -> dict[str, tuple[str, str]]:
    out = {}
    for name, (mod, help_) in COMMANDS.items():
        if importlib.util.find_spec(f"calib.commands.{mod}") is not None:
            out[name] = (mod, help_)
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gaitcal", description="Stride length from IMU bracelets, calibrated.")
    parser.add_argument("--version", action="version", version=f"gaitcal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (mod, help_) in _available().items():
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(_module=mod)
        # configure() only adds arguments; it lives in the same module as run(), which is
        # imported here. Command modules keep their heavy imports inside run().
        importlib.import_module(f"calib.commands.{mod}").configure(p)
    return parser


def small_pages() -> None:
    """Give numpy's large arrays ordinary memory pages, not transparent huge pages,
    unless ``NUMPY_MADVISE_HUGEPAGE`` is set (then numpy follows it, as documented).

    numpy asks the kernel for huge pages (``madvise``) for every array of 4 MiB or more.
    A command runs once over a recording, so nearly every such array lands on fresh
    memory, and on the virtual machines this project is measured on (Firecracker, with
    free-page reporting) a fresh huge page costs far more than the 4 KiB pages it
    replaces: the reading and the whole-recording stages of ``gaitcal process`` on a long
    file took a multiple of the CPU time with them (``make bench``, section command). No
    number the commands produce depends on it.
    """
    import os

    if "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        return
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # numpy < 2
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:
            return
    _set_madvise_hugepage(False)


def main(argv: list[str] | None = None) -> int:
    small_pages()
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    missing = first_missing(NEEDS.get(args.command, ()))
    if missing is not None:
        print(
            f"gaitcal {args.command}: error: {_extra_missing(args.command, missing)}",
            file=sys.stderr,
        )
        return 2
    module = importlib.import_module(f"calib.commands.{args._module}")
    try:
        return int(module.run(args) or 0)
    except GaitcalError as exc:
        print(f"gaitcal {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        # a module of the extra that the check above did not name (a partial install)
        top = (exc.name or "").split(".")[0]
        if top not in JAX_MODULES + DASK_MODULES:
            raise
        print(
            f"gaitcal {args.command}: error: {_extra_missing(args.command, top)}", file=sys.stderr
        )
        return 2
    except OSError as exc:
        # the operating system refused (a full disk, a read-only or vanished folder) where
        # no writer named the path itself: one line, the path and the reason
        where = f"'{exc.filename}': " if exc.filename else ""
        print(
            f"gaitcal {args.command}: error: {where}{exc.strerror or exc.__class__.__name__}",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"gaitcal {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
