"""Command-line options that several subcommands share, defined once (no JAX here).

The stance update, threshold and AHRS options default to ``None``: each leg then takes
them from its mount (:mod:`pipeline.mounts`, named in each option's help), and an option
given explicitly holds for every leg. :func:`settings` turns them into the one
:class:`~pipeline.mounts.MountSettings` that every command passes on.
"""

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
    p.add_argument(
        "--allow-far-rate",
        action="store_true",
        help="apply a calibrated rate more than 3 %% off a recording's nominal rate "
        "(refused by default: a board's clock is off by 0.5 %% at most)",
    )


def add_rate_and_threshold(p: argparse.ArgumentParser) -> None:
    """``--fs`` (overriding the rate) and ``--threshold``."""
    p.add_argument(
        "--fs", type=float, help="sampling rate in Hz (overrides time stamps and nominal)"
    )
    from pipeline.mounts import per_mount

    p.add_argument(
        "--threshold",
        type=float,
        metavar="M_S2",
        help="stationary threshold in m/s^2, for every leg, used as it is (default: "
        f"{per_mount('stationary_threshold_m_s2', '{:.2f}'.format)}, raised for a recording"
        " where it misses whole stances: pipeline.threshold)",
    )


def add_defaults(p: argparse.ArgumentParser) -> None:
    """``--defaults mount|seed``: where the stance update, threshold and AHRS come from."""
    from pipeline.mounts import SEED_SETTINGS as seed

    seed = (
        f"{seed['zupt']} ZUPT, threshold {seed['stationary_threshold_m_s2']:.2f} m/s^2, "
        f"{seed['ahrs']} AHRS"
    )
    p.add_argument(
        "--defaults",
        choices=["mount", "seed"],
        default="mount",
        help="mount (default): each leg's stance update, threshold, AHRS and pivot come from "
        "its mount (the manifest's mount column, --mount for one recording); seed: the "
        f"seed's settings whatever the mount ({seed}). "
        "--zupt, --threshold, ... given explicitly override either for every leg",
    )


def add_mount(p: argparse.ArgumentParser) -> None:
    """``--mount shank|foot`` of a single recording."""
    p.add_argument(
        "--mount",
        choices=["shank", "foot"],
        help="where a single recording's IMU was worn (default shank); a manifest has a "
        "mount column",
    )


def add_zupt(p: argparse.ArgumentParser) -> None:
    from pipeline.mounts import per_mount

    p.add_argument(
        "--zupt",
        choices=["plain", "pivot"],
        help="stance velocity: zero (plain), or pivoting about the ankle (pivot), for every "
        f"leg (default: {per_mount('zupt')})",
    )


def add_ahrs(p: argparse.ArgumentParser) -> None:
    from pipeline.mounts import per_mount

    p.add_argument(
        "--ahrs",
        choices=["mahony", "vqf"],
        help=f"orientation filter, for every leg (default: {per_mount('ahrs')})",
    )


def add_edge(p: argparse.ArgumentParser) -> None:
    from pipeline.params import LegParams

    p.add_argument(
        "--edge",
        choices=["rest", "matlab", "scipy"],
        help="edge handling of the stance filters (see pipeline.stance; default "
        f"{LegParams().filter_edge})",
    )


def settings(args: argparse.Namespace):
    """The run's :class:`~pipeline.mounts.MountSettings`: ``--defaults``, and the options
    of those above that this command has and that were given."""
    from pipeline.mounts import MountSettings

    return MountSettings(
        defaults=getattr(args, "defaults", "mount"),
        zupt=getattr(args, "zupt", None),
        stationary_threshold_m_s2=getattr(args, "threshold", None),
        ahrs=getattr(args, "ahrs", None),
        filter_edge=getattr(args, "edge", None),
    )


def used_params(leg):
    """A leg run's settings with the stance threshold it ran at (raised for its
    recording where the default missed stances: :mod:`pipeline.threshold`)."""
    used = leg.result.stationary_threshold_m_s2
    if used is None or used == leg.params.stationary_threshold_m_s2:
        return leg.params
    return leg.params.replace(stationary_threshold_m_s2=used)


def print_settings(legs, file=None) -> None:
    """Print which settings the legs ran with, one line per mount (``(mount, params)``
    per leg, :func:`pipeline.mounts.describe_legs`)."""
    from pipeline.mounts import describe_legs

    for line in describe_legs(legs):
        print(line, file=file)


def add_contacts(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--contacts",
        choices=["jerkage", "acc"],
        default="jerkage",
        help="feature for initial contacts (the seed's jerkage, or raw |a|)",
    )
