"""Would a leg that is a kinematic chain make the simulated shank look real?

The simulator designs the shank's pitch and the ankle's path apart
(:mod:`pipeline.sim.gait`); `experiments/shank_kinematics.py` measured what that does to
the knee (p99 acceleration 27 m/s^2 at the real walker's gait, the real knees 8.6-9.0),
and `experiments/realism.py` puts the simulated shank inside the real range on 10 of 36
statistics. This experiment keeps everything else of the simulator and replaces only the
shank's pitch by the one a two-link leg gives: a hip that moves smoothly (forward: the
mean of the two ankles' progression, low-passed; height: as high as both legs reach,
at most :data:`REACH` of their length, low-passed), a thigh and a shank of fixed lengths,
and the knee where the two meet (in front of the hip-ankle line). The pitch is the
angle of the ankle-to-knee line from the vertical, with the simulator's sign (knee ahead
of the ankle: positive; the simulator's own pitch has a correlation of about 0.9 with it,
printed). The realism statistics of the paper preset's shank and of the wearer at the
real shank walker's gait are printed with and without the replacement::

    python experiments/shank_chain.py [--data ../shared/data] [--seed 0]

It is a probe of the simulator (issue 16), not a change of it: the presets are untouched.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import signal

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import pipeline.sim.trial as sim_trial  # noqa: E402
from experiments._sibling import sibling  # noqa: E402
from pipeline.sim._curves import build_curve  # noqa: E402
from pipeline.sim.kinematics import ankle_state  # noqa: E402

#: Segment lengths (m): ankle to knee and knee to hip joint centres, an adult's (the
#: real walker's shank, ankle to knee in its Vicon joint centres, is 0.40-0.41 m).
SHANK_M = 0.41
THIGH_M = 0.44
#: The hip is at most this share of the leg's length from either ankle.
REACH = 0.98
#: Low-pass of the hip's path (Hz, second order, zero phase).
HIP_LP_HZ = 2.0
#: The grid the chain is solved on (s).
DT_S = 0.002


def _lowpass(x: np.ndarray, fs: float, hz: float) -> np.ndarray:
    b, a = signal.butter(2, hz / (0.5 * fs))
    return signal.filtfilt(b, a, x, padtype="constant" if x.size < 20 else "even")


def hip_path(ankles: dict[str, np.ndarray], fs: float) -> np.ndarray:
    """``(n, 2)`` the hip's forward position and height from both ankles' ``(n, 3)``
    paths (see the module)."""
    x = _lowpass(0.5 * (ankles["left"][:, 0] + ankles["right"][:, 0]), fs, HIP_LP_HZ)
    reach = REACH * (SHANK_M + THIGH_M)
    caps = []
    for a in ankles.values():
        dx = x - a[:, 0]
        caps.append(a[:, 2] + np.sqrt(np.clip(reach**2 - dx**2, 0.0, None)))
    z_cap = np.minimum(*caps)
    z = _lowpass(z_cap, fs, HIP_LP_HZ)
    # keep it reachable after smoothing: lowered by the most it rose over the cap
    z -= max(0.0, float(np.max(z - z_cap)))
    return np.column_stack([x, z])


def chain_pitch(ankle_xz: np.ndarray, hip_xz: np.ndarray) -> np.ndarray:
    """``(n,)`` the shank's angle from the vertical (rad), knee ahead of the ankle
    positive, for a two-link leg from ``ankle_xz`` to ``hip_xz`` (``(n, 2)`` each)."""
    d = hip_xz - ankle_xz
    dist = np.clip(np.linalg.norm(d, axis=1), 1e-6, SHANK_M + THIGH_M)
    beta = np.arctan2(d[:, 0], d[:, 1])  # hip-ankle line from the vertical
    cos_g = (SHANK_M**2 + dist**2 - THIGH_M**2) / (2.0 * SHANK_M * dist)
    gamma = np.arccos(np.clip(cos_g, -1.0, 1.0))  # knee in front of the line
    return beta + gamma


def chained_models(models: dict, t_end_s: float) -> tuple[dict, dict]:
    """The leg models with the chain's shank pitch, and per side the correlation of the
    simulator's own pitch with it."""
    t = np.arange(0.0, t_end_s + DT_S, DT_S)
    fs = 1.0 / DT_S
    ankles = {side: ankle_state(m, t)[0] for side, m in models.items()}
    hip = hip_path(ankles, fs)
    out, corr = {}, {}
    for side, m in models.items():
        ph = chain_pitch(ankles[side][:, [0, 2]], hip)
        ph = _lowpass(ph, fs, 25.0)  # the knee's own smoothness; under the 50 Hz grid
        d = [ph]
        for _ in range(4):
            d.append(np.gradient(d[-1], DT_S))
        out[side] = replace(m, shank_pitch=build_curve(t, *d))
        corr[side] = float(np.corrcoef(m.shank_pitch(t)[0], ph)[0, 1])
    return out, corr


@contextlib.contextmanager
def chained_simulator():
    """The simulator with the chain's shank pitch (the two legs of a walk built, then
    both replaced), restored on exit; yields the correlations found, per leg."""
    build, evaluate = sim_trial.build_leg_model, sim_trial.evaluate_leg
    pending: dict = {}
    swapped: dict[int, object] = {}
    corrs: list[dict] = []

    def build_leg_model(plan, side, subject, config):
        m = build(plan, side, subject, config)
        if config.mount != "shank":
            return m
        pending[side] = m
        if len(pending) < 2:
            return m
        new, corr = chained_models(dict(pending), plan.t_end_s)
        corrs.append(corr)
        for s, old in pending.items():
            swapped[id(old)] = new[s]
        pending.clear()
        return new[side]

    def evaluate_leg(model, t):
        return evaluate(swapped.get(id(model), model), t)

    sim_trial.build_leg_model, sim_trial.evaluate_leg = build_leg_model, evaluate_leg
    try:
        yield corrs
    finally:
        sim_trial.build_leg_model, sim_trial.evaluate_leg = build, evaluate


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    R = sibling("realism")
    real, _ = R.real_statistics(args.data)
    if not (real["mount"] == "shank").any():
        print(f"shank_chain: no real shank recording under {args.data}; pass --data")
        return 0
    ranges = R.ranges_by_mount(real)
    tables = {}
    for name, ctx in (("designed (the simulator)", contextlib.nullcontext([])),):
        with ctx:
            sim = R.sim_statistics("paper", args.seed, None)
            matched, gait = R.matched_statistics(args.data, args.seed)
        tables[name] = (sim[sim["mount"] == "shank"], matched)
    with chained_simulator() as corrs:
        sim = R.sim_statistics("paper", args.seed, None)
        matched, gait = R.matched_statistics(args.data, args.seed)
    tables["two-link chain"] = (sim[sim["mount"] == "shank"], matched)
    c = pd.DataFrame(corrs)
    print(
        f"correlation of the simulator's shank pitch with the chain's, over {len(c)} walks:"
        f" median {np.nanmedian(c.to_numpy()):.2f}, lowest {np.nanmin(c.to_numpy()):.2f}"
    )
    for name, (s, m) in tables.items():
        print(f"\n== shank pitch: {name}")
        print(R.format_report(None, R.verdict_table(s, ranges)))
        print(f"at the real walker's gait ({gait}):")
        print(R.format_report(None, R.verdict_table(m, ranges)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
