"""The README's sessions, run literally: every command of its ``sh`` blocks exits 0 and
the accuracy the README states holds; then its Python example on the session's files.

The shank session runs in an empty folder; the foot session in a folder beside a
``shared/data`` that is the real recordings (``../shared/data`` as the README says).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import ROOT, SHARED_DATA

README = ROOT / "README.md"


def sh_blocks() -> list[list[str]]:
    """The README's ``sh`` blocks, each a list of commands (comments dropped)."""
    blocks = re.findall(r"```sh\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    out = []
    for b in blocks:
        cmds = [ln.split("  #", 1)[0].strip() for ln in b.splitlines()]
        out.append([c for c in cmds if c and not c.startswith("#")])
    return out


def _run_session(commands: list[str], cwd: Path) -> None:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    for cmd in commands:
        assert shlex.split(cmd)[0] == "gaitcal", cmd
        res = subprocess.run(cmd, shell=True, cwd=cwd, env=env, capture_output=True, text=True)
        assert res.returncode == 0, f"{cmd}\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"


def test_readme_has_the_two_sessions():
    blocks = sh_blocks()
    assert len(blocks) == 2
    shank, foot = blocks
    assert any(c.startswith("gaitcal calibrate") for c in shank)
    assert any("--mount foot" in c for c in foot)
    text = README.read_text(encoding="utf-8")
    assert text.index("make demo") < text.index("```sh")  # the two commands first


@pytest.mark.slow
def test_shank_session_and_python_example(tmp_path):
    _run_session(sh_blocks()[0], tmp_path)
    import json

    # what the README says: the held-out check passed; each device's rate is fitted (the
    # right clock's 0.4 % found, within 3 SE of the truth) and so is its scale (the
    # stride-length correction: one SE moves strides by under 0.5 %); neither of the one
    # threshold per wearer is kept (at the fitted values the runtime's contacts no longer
    # match the mocap): both keep the mount's default, with the reason in the file
    cal = json.loads((tmp_path / "cal.json").read_text())
    assert cal["provenance"]["holdout"]["status"] == "passed"
    truth = json.loads((tmp_path / "study" / "truth.json").read_text())
    true_fs = {d: v["fs_effective_hz"] for d, v in truth["devices"].items()}
    for dev, entry in cal["devices"].items():
        fs = entry["fs_effective_hz"]
        assert fs["se"] is not None and abs(fs["value"] - true_fs[dev]) < 3 * fs["se"], dev
        assert entry["scale"]["se"] is not None and entry["scale"]["value"] != 1.0, dev
    thr = {
        w: leg["stationary_threshold_m_s2"] for w, v in cal["wearers"].items() for leg in v.values()
    }
    for w in ("H01", "S01"):
        assert thr[w]["se"] is None and "contact detection" in thr[w]["reason"], thr[w]
        assert thr[w]["value"] == pytest.approx(0.05 * 9.80665), thr[w]
    assert (tmp_path / "eval-cal" / "agreement.csv").is_file()
    for name in ("trials.csv", "strides-cal.csv", "cal.json"):
        assert (tmp_path / name).is_file()
    assert any((tmp_path / "figs").glob("*_trajectory.png"))
    # the README's Python example, on the session's calibration file
    from test_api import run_readme_python

    ns = run_readme_python(tmp_path)
    # the fitted thresholds may find a stride more or less: both tables hold every leg
    for name in ("strides", "fitted"):
        assert len(ns[name]) > 10 and set(ns[name]["side"]) == {"left", "right"}


@pytest.mark.slow
def test_foot_session_on_a_real_recording(tmp_path):
    if not (SHARED_DATA / "pyshoe-vicon").is_dir():
        pytest.skip(f"pyshoe-vicon not found under {SHARED_DATA} (../shared/data is absent)")
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "data").symlink_to(SHARED_DATA.resolve(), target_is_directory=True)
    work = tmp_path / "repo"
    work.mkdir()
    _run_session(sh_blocks()[1], work)
    trials = pd.read_csv(work / "foot-trials.csv")
    cal = pd.read_csv(work / "foot-cal-trials.csv")
    assert list(trials["mount"]) == ["foot"] and list(trials["zupt"]) == ["plain"]
    assert list(trials["fs_source"]) == ["timestamps"]
    assert list(cal["fs_source"]) == ["calibration"]
    # the time stamps' prior keeps the fitted rate at the stamps' rate
    assert abs(cal["fs_used_hz"].iloc[0] - trials["fs_used_hz"].iloc[0]) < 0.05
