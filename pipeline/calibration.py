"""The calibration file: fitted values that the runtime applies.

JSON, versioned (``"schema": "gaitcal.calibration/1"``), validated against the JSON
Schema shipped in ``pipeline/schemas/`` and then for physical sense. Two kinds of values,
kept apart because they belong to different things:

- per **device** (an IMU id): ``fs_effective_hz`` and ``scale`` (they follow the
  bracelet to its next wearer), with the ``side`` it was worn on when fitted. ``scale``
  is a stride-length correction: it multiplies positions, and so absorbs the device's
  accelerometer gain together with the algorithm's own length bias on the wearers it was
  fitted on (device plus algorithm); it is not the accelerometer's scale factor;
- per **wearer leg** (subject, then ``left``/``right``): ``stationary_threshold_m_s2``,
  and ``pivot_radius_m`` where the fit determined it (shank, pivot-aware update); plus
  per-side ``defaults`` for wearers the file does not know.

Each value is ``{"value": v, "se": s}``, or ``{"value": v, "se": null, "reason": ...}``
when the data could not determine it (for example absolute scale from an equal-endpoint
fit alone).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ._atomic import check_writable, write_text_atomic
from .errors import CalibrationError, InputError
from .params import LegParams

__all__ = [
    "SCHEMA_ID",
    "FittedValue",
    "Calibration",
    "read_calibration",
    "write_calibration",
    "calibration_from_dict",
    "schema",
]

SCHEMA_ID = "gaitcal.calibration/1"

#: Physical ranges: a value outside is refused (name, low, high, unit).
PHYSICAL_RANGES = {
    "fs_effective_hz": (1.0, 100_000.0, "Hz"),
    "scale": (0.5, 2.0, ""),
    "stationary_threshold_m_s2": (1e-3, 20.0, "m/s^2"),
    "pivot_radius_m": (0.01, 1.0, "m"),
}
DEVICE_KEYS = ("fs_effective_hz", "scale")
#: Runtime settings recorded in ``provenance.settings`` and applied with the file.
SETTING_KEYS = (
    "stationary_gyr_rad_s",
    "hp_cutoff_hz",
    "lp_cutoff_hz",
    "filter_edge",
    "ahrs",
    "kp_init",
    "kp_stance",
    "kp_motion",
    "init_iterations",
    "init_rest_max_s",
    "still_window_s",
    "still_gyr_rad_s",
    "still_acc_m_s2",
    "zupt",
    "pivot_radius_m",
    "pivot_axis",
    "ic_min_interval_s",
    "ic_rel_height",
    "ic_search_s",
)
#: Wearer-leg values: a fitted pivot radius (where the bracelet sits on that wearer's
#: shank) overrides the one in ``provenance.settings``.
LEG_KEYS = ("stationary_threshold_m_s2", "pivot_radius_m")


@dataclass(frozen=True)
class FittedValue:
    value: float
    se: float | None
    reason: str | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "value": float(self.value),
            "se": None if self.se is None else float(self.se),
        }
        if self.reason or self.se is None:
            out["reason"] = self.reason or "not determined"
        return out


@dataclass(frozen=True)
class Calibration:
    """A calibration: device values, wearer-leg values, per-side defaults, provenance."""

    devices: dict[str, dict[str, Any]] = field(default_factory=dict)
    """device id -> {"side": str, "fs_effective_hz": FittedValue, "scale": FittedValue}"""
    wearers: dict[str, dict[str, dict[str, FittedValue]]] = field(default_factory=dict)
    defaults: dict[str, dict[str, FittedValue]] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA_ID,
            "devices": {
                d: {k: (v.to_json() if isinstance(v, FittedValue) else v) for k, v in e.items()}
                for d, e in self.devices.items()
            },
            "wearers": {
                s: {side: {k: v.to_json() for k, v in vals.items()} for side, vals in legs.items()}
                for s, legs in self.wearers.items()
            },
            "defaults": {
                side: {k: v.to_json() for k, v in vals.items()}
                for side, vals in self.defaults.items()
            },
            "provenance": self.provenance,
        }

    def leg_params(
        self,
        *,
        subject: str,
        side: str,
        device: str,
        base: LegParams = LegParams(),
        allow_other_devices: bool = False,
    ) -> tuple[LegParams, list[str]]:
        """The parameters for one leg, and warnings.

        Raises
        ------
        CalibrationError
            When ``device`` is not in the file and ``allow_other_devices`` is false.
        """
        notes: list[str] = []
        changes: dict[str, object] = {}
        # the fitted values hold only with the settings they were fitted with
        for k, v in self.provenance.get("settings", {}).items():
            if k in SETTING_KEYS:
                changes[k] = tuple(v) if isinstance(v, list) else v
        dev = self.devices.get(device)
        if dev is None:
            if not allow_other_devices:
                known = ", ".join(sorted(self.devices)) or "none"
                raise CalibrationError(
                    f"'{self.source or 'calibration'}': no entry for device {device!r} "
                    f"(worn on the {side} leg of {subject}); the file knows devices {known}. "
                    "Calibrate this device, or pass --allow-other-devices to apply the "
                    f"per-side {side} values"
                )
            notes.append(
                f"device {device!r} is not in the calibration file: using the "
                f"per-side {side} values"
            )
            for k in DEVICE_KEYS:
                if k in self.defaults.get(side, {}):
                    changes[k] = self.defaults[side][k].value
        else:
            for k in DEVICE_KEYS:
                if k in dev:
                    changes[k] = dev[k].value
        # each wearer-leg value: the wearer's own, else the per-side default (a wearer
        # entry may hold only some of them, e.g. a radius fitted for a side not recorded)
        leg = self.wearers.get(subject, {}).get(side, {})
        default = self.defaults.get(side, {})
        for k in LEG_KEYS:
            if k in leg:
                changes[k] = leg[k].value
            elif k in default:
                changes[k] = default[k].value
        if "stationary_threshold_m_s2" in changes:
            changes["threshold_raise"] = False  # a fitted threshold is used as it is
        return base.replace(**changes), notes


def schema() -> dict[str, Any]:
    """The JSON Schema of the calibration file."""
    text = resources.files("pipeline").joinpath("schemas/calibration-1.schema.json").read_text()
    return json.loads(text)


def _fv(obj: dict[str, Any]) -> FittedValue:
    return FittedValue(
        float(obj["value"]), None if obj["se"] is None else float(obj["se"]), obj.get("reason")
    )


def _check_range(src: str, where: str, key: str, v: FittedValue) -> None:
    if key in PHYSICAL_RANGES:
        lo, hi, unit = PHYSICAL_RANGES[key]
        if not (np.isfinite(v.value) and lo <= v.value <= hi):
            raise CalibrationError(
                f"'{src}': {where} {key} = {v.value!r} {unit} is not physical "
                f"(expected {lo:g} to {hi:g}); refit or correct the file"
            )


def calibration_from_dict(obj: Any, source: str = "calibration") -> Calibration:
    """Validate a parsed calibration file (schema, then physical ranges)."""
    import jsonschema

    if not isinstance(obj, dict):
        raise CalibrationError(f"'{source}': not a calibration file (a JSON object is expected)")
    if obj.get("schema") != SCHEMA_ID:
        raise CalibrationError(
            f"'{source}': unknown calibration schema {obj.get('schema')!r}; this gaitcal reads "
            f"{SCHEMA_ID!r} (refit with this version, or upgrade gaitcal)"
        )
    try:
        jsonschema.validate(obj, schema())
    except jsonschema.ValidationError as exc:
        path = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise CalibrationError(f"'{source}': invalid at {path}: {exc.message}") from None
    devices = {}
    for d, e in obj["devices"].items():
        entry: dict[str, Any] = {"side": e["side"]}
        for k, v in e.items():
            if k != "side":
                entry[k] = _fv(v)
                _check_range(source, f"device {d!r}", k, entry[k])
        devices[d] = entry
    wearers = {}
    for s, legs in obj["wearers"].items():
        wearers[s] = {}
        for side, vals in legs.items():
            wearers[s][side] = {k: _fv(v) for k, v in vals.items()}
            for k, v in wearers[s][side].items():
                _check_range(source, f"wearer {s!r} {side}", k, v)
    defaults = {
        side: {k: _fv(v) for k, v in vals.items()} for side, vals in obj["defaults"].items()
    }
    for side, vals in defaults.items():
        for k, v in vals.items():
            _check_range(source, f"default {side}", k, v)
    return Calibration(devices, wearers, defaults, obj["provenance"], source)


def read_calibration(path: str | Path) -> Calibration:
    """Read and validate a calibration file.

    Parameters
    ----------
    path:
        A ``gaitcal.calibration/1`` JSON file (``gaitcal calibrate --out``).

    Returns
    -------
    Calibration
        Apply it with ``process_study(study, calibration=...)``
        (:func:`pipeline.study.process_study`), or per leg with
        :meth:`Calibration.leg_params`.

    Raises
    ------
    CalibrationError
        A missing or invalid file: not JSON, an unknown schema, a non-physical value.
    """
    from .io._csv import read_input_bytes

    p = Path(path)
    if not p.exists():
        raise CalibrationError(f"'{p}': calibration file not found")
    try:
        text = read_input_bytes(p, "calibration").decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CalibrationError(
            f"'{p}': not a readable JSON calibration file ({exc.__class__.__name__})"
        ) from None
    except InputError as exc:  # a folder, a device, a huge or unreadable file
        raise CalibrationError(str(exc)) from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"'{p}', line {exc.lineno}: not valid JSON ({exc.msg})") from None
    except RecursionError:
        raise CalibrationError(
            f"'{p}': nested too deeply to be a calibration file; write it with gaitcal calibrate"
        ) from None
    return calibration_from_dict(obj, str(p))


def write_calibration(cal: Calibration, path: str | Path, *, force: bool = False) -> None:
    """Validate a calibration and write it atomically.

    Parameters
    ----------
    cal:
        The calibration (e.g. from :func:`calib.calibrate.to_calibration`).
    path:
        The JSON file to write.
    force:
        Replace an existing file (refused otherwise).

    Raises
    ------
    CalibrationError
        An invalid calibration (nothing is written).
    InputError
        An existing ``path`` without ``force``.
    """
    obj = cal.to_json()
    calibration_from_dict(json.loads(json.dumps(obj)), str(path))  # never write an invalid file
    check_writable(path, force)
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n", force)
