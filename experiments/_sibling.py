"""Import another experiment script as a module: the experiments are scripts, not a
package, and some share another's code (``experiments/<stem>.py``, imported once under
``module``, default ``stem``; the tests' ``conftest.experiment`` is this)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def sibling(stem: str, module: str | None = None):
    """``experiments/<stem>.py`` as module ``module`` (default ``stem``), imported once."""
    name = module or stem
    if name not in sys.modules:
        path = Path(__file__).resolve().with_name(f"{stem}.py")
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]
