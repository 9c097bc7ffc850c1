"""Where an IMU is worn, and the algorithm defaults that follow from it: the one table.

A bracelet on the shank moves in stance on an arc about the ankle, so its stance
velocity is ``omega x r`` (the pivot-aware update); a sensor on the foot is still in
stance, so its update is the plain zero-velocity one. Each leg carries its mount
(:attr:`pipeline.types.LegRecording.mount`: the manifest's ``mount`` column, ``--mount``
for a single recording, ``shank`` when neither says), and every command takes that
leg's stance update, threshold, AHRS and pivot settings from :data:`MOUNT_DEFAULTS`
through :func:`mount_params`. An option given explicitly (``--zupt``, ``--threshold``,
``--ahrs``, ``--edge``) overrides them for every leg; :class:`MountSettings` holds both.

``defaults="seed"`` (``--defaults seed``) gives the seed's settings instead, whatever the
mount: the plain zero-velocity update, the 0.05 g threshold and the Mahony AHRS
(:data:`SEED_SETTINGS`), as every command ran before the mount decided.

To change what a new user gets for a mount, change :data:`MOUNT_DEFAULTS` here: the
commands, their ``--help`` and the calibrator all read it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

from .constants import DEFAULT_MOUNT, MOUNTS
from .errors import InputError
from .params import DEFAULT_THRESHOLD_M_S2, LegParams

__all__ = [
    "MOUNTS",
    "DEFAULT_MOUNT",
    "MOUNT_FIELDS",
    "MOUNT_DEFAULTS",
    "SEED_SETTINGS",
    "DEFAULTS",
    "mount_params",
    "MountSettings",
    "leg_settings",
    "describe_params",
    "describe_legs",
    "per_mount",
]

_LEG = LegParams()

#: The :class:`~pipeline.params.LegParams` fields that depend on where the IMU is worn.
MOUNT_FIELDS = ("zupt", "stationary_threshold_m_s2", "threshold_raise", "ahrs", "pivot_radius_m")

#: Each mount's algorithm defaults (every field of :data:`MOUNT_FIELDS`). The stance
#: update follows the mount; the threshold, AHRS and pivot radius are LegParams' defaults
#: for both until the real recordings say otherwise.
MOUNT_DEFAULTS: Mapping[str, Mapping[str, object]] = MappingProxyType(
    {
        "shank": MappingProxyType(
            {
                "zupt": "pivot",
                "stationary_threshold_m_s2": _LEG.stationary_threshold_m_s2,
                # raised for a recording whose stances need it (pipeline.threshold)
                "threshold_raise": True,
                "ahrs": _LEG.ahrs,
                # estimated per bout from the recording (sensors sit 0.10-0.30 m up)
                "pivot_radius_m": None,
            }
        ),
        "foot": MappingProxyType(
            {
                "zupt": "plain",
                "stationary_threshold_m_s2": _LEG.stationary_threshold_m_s2,
                "threshold_raise": True,
                "ahrs": _LEG.ahrs,
                "pivot_radius_m": _LEG.pivot_radius_m,
            }
        ),
    }
)

#: The seed's settings (Visi et al. 2017, after Madgwick's gait-tracking script): plain
#: zero-velocity update, 0.05 g threshold, Mahony AHRS, whatever the mount.
SEED_SETTINGS: Mapping[str, object] = MappingProxyType(
    {
        "zupt": "plain",
        "stationary_threshold_m_s2": DEFAULT_THRESHOLD_M_S2,
        "threshold_raise": False,
        "ahrs": "mahony",
        "pivot_radius_m": _LEG.pivot_radius_m,
    }
)

#: Where the defaults come from, by name (``--defaults``): each leg's mount, or the seed.
DEFAULTS: Mapping[str, Mapping[str, Mapping[str, object]]] = MappingProxyType(
    {"mount": MOUNT_DEFAULTS, "seed": MappingProxyType({m: SEED_SETTINGS for m in MOUNTS})}
)


def _check_mount(mount: str) -> None:
    if mount not in MOUNTS:
        raise InputError(f"mount must be one of {', '.join(MOUNTS)}, got {mount!r}")


def _check_defaults(defaults: str) -> None:
    if defaults not in DEFAULTS:
        raise InputError(
            f"defaults (--defaults) must be one of {', '.join(DEFAULTS)}, got {defaults!r}"
        )


def mount_params(mount: str, base: LegParams = _LEG, *, defaults: str = "mount") -> LegParams:
    """``base`` with the stance update, threshold, AHRS and pivot settings of ``mount``.

    Parameters
    ----------
    mount:
        ``"shank"`` or ``"foot"``.
    base:
        The other settings (filters, gains, contacts); its :data:`MOUNT_FIELDS` are
        replaced.
    defaults:
        ``"mount"`` (:data:`MOUNT_DEFAULTS`) or ``"seed"`` (:data:`SEED_SETTINGS`, the
        same for every mount).

    Returns
    -------
    LegParams
        ``base`` with the mount's settings.
    """
    _check_mount(mount)
    _check_defaults(defaults)
    return base.replace(**DEFAULTS[defaults][mount])


@dataclass(frozen=True)
class MountSettings:
    """The settings of a run: each leg's mount defaults (or the seed's), then the options
    given explicitly, which hold for every leg.

    Attributes
    ----------
    defaults:
        ``"mount"`` (default: :data:`MOUNT_DEFAULTS` by each leg's mount) or ``"seed"``
        (:data:`SEED_SETTINGS` for every leg).
    zupt, stationary_threshold_m_s2, ahrs, filter_edge:
        An explicit option (``--zupt``, ``--threshold`` in m/s^2, ``--ahrs``,
        ``--edge``); ``None`` (default) takes the defaults.
    """

    defaults: str = "mount"
    zupt: str | None = None
    stationary_threshold_m_s2: float | None = None
    ahrs: str | None = None
    filter_edge: str | None = None

    def __post_init__(self) -> None:
        _check_defaults(self.defaults)
        if self.stationary_threshold_m_s2 is not None:
            object.__setattr__(
                self, "stationary_threshold_m_s2", float(self.stationary_threshold_m_s2)
            )
        self.params(DEFAULT_MOUNT)  # LegParams refuses a value that is not one

    def given(self) -> dict[str, object]:
        """The options given explicitly, by LegParams field (a threshold given is used
        as it is: ``threshold_raise`` off)."""
        names = ("zupt", "stationary_threshold_m_s2", "ahrs", "filter_edge")
        out: dict[str, object] = {
            k: getattr(self, k) for k in names if getattr(self, k) is not None
        }
        if self.stationary_threshold_m_s2 is not None:
            out["threshold_raise"] = False
        return out

    def params(self, mount: str, base: LegParams = _LEG) -> LegParams:
        """The settings of a leg worn on ``mount`` (``base`` gives the rest)."""
        return mount_params(mount, base, defaults=self.defaults).replace(**self.given())

    def to_json(self) -> dict[str, object]:
        given = {k: v for k, v in self.given().items() if k != "threshold_raise"}
        return {"defaults": self.defaults, **given}


def leg_settings(base: LegParams | MountSettings, mount: str) -> LegParams:
    """The settings of a leg worn on ``mount``: ``base`` itself when it is a
    :class:`~pipeline.params.LegParams` (the same for every leg, whatever its mount),
    else ``base.params(mount)``."""
    if isinstance(base, LegParams):
        return base
    return base.params(mount)


def per_mount(name: str, fmt=str, *, defaults: str = "mount") -> str:
    """A field's default per mount for ``--help``: ``"pivot for shank, plain for foot"``,
    or ``"0.49 for shank and foot"`` where they agree."""
    table = DEFAULTS[defaults]
    groups: dict[str, list[str]] = {}
    for m in MOUNTS:
        groups.setdefault(fmt(table[m][name]), []).append(m)
    return ", ".join(f"{v} for {' and '.join(ms)}" for v, ms in groups.items())


def describe_params(p: LegParams) -> str:
    """``"pivot ZUPT (radius 0.28 m), threshold 0.490 m/s^2, mahony AHRS"``."""
    zupt = f"{p.zupt} ZUPT" + (f" ({_radius(p.pivot_radius_m)})" if p.zupt == "pivot" else "")
    return f"{zupt}, threshold {p.stationary_threshold_m_s2:.3f} m/s^2, {p.ahrs} AHRS"


def describe_legs(legs: Iterable[tuple[str, LegParams]]) -> list[str]:
    """One line per mount present, e.g. ``"shank legs: pivot ZUPT (radius 0.28 m),
    threshold 0.490 m/s^2, mahony AHRS"``, from ``(mount, params)`` per leg; values
    that differ between legs of a mount (fitted thresholds) are given as a range."""
    by_mount: dict[str, list[LegParams]] = {}
    for mount, p in legs:
        by_mount.setdefault(mount, []).append(p)
    lines = []
    for mount in MOUNTS:
        ps = by_mount.get(mount)
        if not ps:
            continue
        zupts = sorted({p.zupt for p in ps})
        parts = []
        for z in zupts:
            radii = {p.pivot_radius_m for p in ps if p.zupt == z}
            est = None in radii
            radii = sorted(radii - {None})
            r = ""
            if z == "pivot":
                what = [f"radius {_span(radii, '{:.3g}')} m"] if radii else []
                what += [_radius(None)] if est else []
                r = f" ({' / '.join(what)})"
            parts.append(f"{z} ZUPT{r}")
        thr = sorted({p.stationary_threshold_m_s2 for p in ps})
        ahrs = "/".join(sorted({p.ahrs for p in ps}))
        lines.append(
            f"{mount} legs: {' / '.join(parts)}, threshold {_span(thr, '{:.3f}')} m/s^2,"
            f" {ahrs} AHRS"
        )
    return lines


def _radius(r: float | None) -> str:
    return "radius estimated per bout" if r is None else f"radius {r:g} m"


def _span(values: list[float], fmt: str) -> str:
    if len(values) == 1:
        return fmt.format(values[0])
    return f"{fmt.format(values[0])}-{fmt.format(values[-1])}"
