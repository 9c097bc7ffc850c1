"""The recovery experiment's floor: what one length correction per device can reach
(``experiments/calibration_recovery.py``, issue 18's "or as close to the simulator's own
floor as the report shows")."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import experiment


def _strides(rows):
    return pd.DataFrame(rows, columns=["device", "side", "group", "eps_pct", "included"])


def test_one_scale_per_device_leaves_half_the_wearers_difference():
    """Two wearers on one device, reading +1 % and +3 % (equal strides each): the best
    single scale takes out the shared +2 % and leaves -1 % and +1 % (to first order; in
    closed form s = sum x / sum x^2 with x = 1 + eps). A second device whose wearers agree
    reaches 0; a stride not included counts for nothing."""
    script = experiment("calibration_recovery")
    rows = [("L", "left", "healthy", 1.0, True)] * 4 + [("L", "left", "hemi", 3.0, True)] * 4
    rows += [("R", "right", "healthy", -2.0, True)] * 3 + [("R", "right", "hemi", -2.0, True)] * 5
    rows += [("R", "right", "hemi", 40.0, False)]
    out = script._scale_floor(_strides(rows))
    x = np.array([1.01] * 4 + [1.03] * 4)
    s = x.sum() / (x**2).sum()
    assert out["left", "healthy"] == pytest.approx(100 * (s * 1.01 - 1), abs=1e-12)
    assert out["left", "hemi"] == pytest.approx(100 * (s * 1.03 - 1), abs=1e-12)
    assert out["left", "healthy"] == pytest.approx(-1.0, abs=0.05)
    assert out["left", "hemi"] == pytest.approx(1.0, abs=0.05)
    assert out["right", "healthy"] == pytest.approx(0.0, abs=1e-12)
    assert out["right", "hemi"] == pytest.approx(0.0, abs=1e-12)
    assert out["left", "all"] == pytest.approx(100 * (s * x - 1).mean(), abs=1e-12)
    assert out["both", "hemi"] == pytest.approx(100 * (s * 1.03 - 1) * 4 / 9, abs=1e-12)
