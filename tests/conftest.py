"""Shared fixtures: the real recordings in ../shared/data, seeded RNGs, JAX in float64."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("GAITCAL_SHARED_DATA", ROOT.parent / "shared" / "data"))

# JAX tests run in float64; set before any test imports jax.
os.environ.setdefault("JAX_ENABLE_X64", "1")
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")


def shared_file(relative: str) -> Path:
    """Path of a real recording, or skip the test with the reason."""
    path = SHARED_DATA / relative
    if not path.exists():
        pytest.skip(
            f"real recording {relative} not found under {SHARED_DATA} (../shared/data is absent)"
        )
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


BLOCK_JAX = textwrap.dedent(
    """
    import sys, importlib.abc
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in ('jax', 'jaxlib', 'equinox', 'optimistix'):
                raise ImportError('blocked: ' + name)
    sys.meta_path.insert(0, Block())
    """
)


def run_without_jax(code: str, timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter where importing JAX (or equinox, optimistix)
    raises ImportError."""
    return subprocess.run(
        [sys.executable, "-c", BLOCK_JAX + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
