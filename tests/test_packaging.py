"""The installable package: version, console script, and a runtime that needs no JAX."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from conftest import run_without_jax

import pipeline
from calib.cli import main


def test_version(capsys):
    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert pipeline.__version__ in capsys.readouterr().out


def test_console_script_version():
    exe = Path(sys.executable).with_name("gaitcal")
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"gaitcal {pipeline.__version__}"


def test_blocker_really_blocks():
    res = run_without_jax("import jax")
    assert res.returncode != 0 and "blocked: jax" in res.stderr


def test_pipeline_imports_without_jax():
    res = run_without_jax(
        """
        import pkgutil, importlib, pipeline
        for m in pkgutil.walk_packages(pipeline.__path__, 'pipeline.'):
            importlib.import_module(m.name)
        assert not any(k.split('.')[0] == 'jax' for k in sys.modules)
        print('ok')
        """
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")


def test_cli_parser_builds_without_jax():
    res = run_without_jax(
        """
        from calib.cli import build_parser
        build_parser()
        assert 'jax' not in sys.modules
        print('ok')
        """
    )
    assert res.returncode == 0, res.stderr
