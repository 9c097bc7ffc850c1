"""Shared fixtures: the real recordings in ../shared/data, seeded RNGs, JAX in float64."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("GAITCAL_SHARED_DATA", ROOT.parent / "shared" / "data"))

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")


def pytest_configure(config) -> None:
    # JAX tests run in float64, switched on as the entry points do (calib._jax.enable_x64,
    # not JAX_ENABLE_X64, so that subprocesses see what a user gets); before collection
    # imports any test module. Where the calib extra is absent the JAX tests skip.
    if importlib.util.find_spec("jax") is not None:
        from calib._jax import enable_x64

        enable_x64()


def experiment(stem: str, module: str | None = None):
    """``experiments/<stem>.py`` imported once as module ``module`` (default ``stem``):
    the experiments are scripts, not a package, and their tests share their code."""
    from experiments._sibling import sibling

    return sibling(stem, module)


def device_calibration(
    device: str, side: str, fs_hz: float, scale: float, *, defaults: dict | None = None
):
    """A calibration file's contents for one device (its rate and scale, with small
    standard errors) and a minimal provenance, as a test's fixture."""
    from pipeline.calibration import Calibration, FittedValue

    return Calibration(
        devices={
            device: {
                "side": side,
                "fs_effective_hz": FittedValue(fs_hz, 0.01),
                "scale": FittedValue(scale, 0.001),
            }
        },
        defaults=defaults or {},
        provenance={
            "objectives": [{"name": "mocap", "weight": 1.0}],
            "software": "test",
            "created": "2026-12-18",
        },
    )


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


#: The top-level modules of the ``calib`` extra (pyproject.toml).
CALIB_EXTRA = ("jax", "jaxlib", "equinox", "optimistix", "dask", "distributed")

_BLOCK = textwrap.dedent(
    """
    import sys, importlib.abc
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in {blocked!r}:
                raise ImportError('blocked: ' + name)
    sys.meta_path.insert(0, Block())
    """
)


def run_blocking(
    code: str, blocked: tuple[str, ...], timeout: float | None = None
) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter where importing any of the top-level modules
    ``blocked`` raises ImportError (as if they were not installed)."""
    block = _BLOCK.format(blocked=tuple(blocked))
    return subprocess.run(
        [sys.executable, "-c", block + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def run_without_jax(code: str, timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter without the ``calib`` extra: importing JAX,
    jaxlib, equinox, optimistix, dask or distributed raises ImportError."""
    return run_blocking(code, CALIB_EXTRA, timeout)


def weight_shift_opening(
    acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, fs_hz: float, n_open: int
) -> tuple[np.ndarray, np.ndarray]:
    """The recording with its first ``n_open`` samples (a still standing) turned into
    weight shifting: the sensor rocks about a horizontal-ish axis through itself, rising
    to about 10 degrees and back with a 1.1 Hz wobble (rate SD about 12 deg/s; mean rate
    about 3 deg/s over the first 2 s, where the seed's rule took its bias), its
    accelerometer rotated with it (``|a|`` unchanged, so the acceleration alone still
    calls it stance), its gyroscope reading the rocking on top of its bias and noise.
    Samples from ``n_open`` on are unchanged."""
    from scipy.spatial.transform import Rotation

    t = np.arange(n_open) / fs_hz
    period = n_open / fs_hz
    theta = np.deg2rad(10.0) * (1 - np.cos(2 * np.pi * t / period)) / 2
    theta *= 1 + 0.3 * np.sin(2 * np.pi * 1.1 * t)
    axis = np.array([0.6, 0.8, 0.0])
    acc, gyr = acc_m_s2.copy(), gyr_rad_s.copy()
    acc[:n_open] = Rotation.from_rotvec(theta[:, None] * axis).inv().apply(acc[:n_open])
    gyr[:n_open] += np.gradient(theta, 1.0 / fs_hz)[:, None] * axis
    return acc, gyr
