"""Command-line options that several subcommands share, defined once (no JAX here)."""

from __future__ import annotations

import argparse


def add_calibration(p: argparse.ArgumentParser) -> None:
    """``--calibration FILE`` and ``--allow-other-devices``."""
    p.add_argument("--calibration", help="calibration file to apply (gaitcal calibrate)")
    p.add_argument(
        "--allow-other-devices",
        action="store_true",
        help="apply the calibration's per-side values to devices it does not know",
    )


def add_rate_and_threshold(p: argparse.ArgumentParser) -> None:
    """``--fs`` (overriding the rate) and ``--threshold``."""
    p.add_argument(
        "--fs", type=float, help="sampling rate in Hz (overrides time stamps and nominal)"
    )
    p.add_argument(
        "--threshold",
        type=float,
        metavar="M_S2",
        help="stationary threshold in m/s^2 (default 0.05 g = 0.49)",
    )


def add_zupt(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--zupt",
        choices=["plain", "pivot"],
        default="plain",
        help="stance velocity: zero, or pivoting about the ankle (shank mounting)",
    )


def add_edge(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--edge",
        choices=["rest", "matlab", "scipy"],
        default="rest",
        help="edge handling of the stance filters (see pipeline.stance)",
    )


def add_contacts(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--contacts",
        choices=["jerkage", "acc"],
        default="jerkage",
        help="feature for initial contacts (the seed's jerkage, or raw |a|)",
    )
