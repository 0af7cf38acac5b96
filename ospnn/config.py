"""The one configuration structure of ospnn: validated, documented, loadable from TOML.

Every field has a default; the defaults reproduce the paper's scenario. A TOML file names only
what it changes::

    [friction]
    stiction_ratio = 0.3

    [controllers.nn]
    kappa = 0.01

Unknown keys, wrong types and out-of-range values raise :class:`ConfigError` naming the key
(``friction.stiction_ratio``) and where it came from (the file). Units are SI: metres,
radians, seconds, newtons and newton metres.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path


class ConfigError(ValueError):
    """A configuration value is unknown, of the wrong type or out of range."""


# ----------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class ModelConfig:
    """Which robot and end-effector frame; how close to a singularity is too close."""

    robot: str = "puma560"
    """A shipped robot name (``puma560``) or a URDF file path."""
    frame: str = "ee"
    """End-effector frame name in the URDF (for the PUMA 560: DH frame 6)."""
    max_jacobian_condition: float = 1.0e4
    """Poses where cond(J) exceeds this are refused as (near) singular."""

    def check(self, where: str) -> None:
        _positive(where, "max_jacobian_condition", self.max_jacobian_condition, minimum=1.0)


@dataclass(frozen=True)
class FrictionConfig:
    """Joint friction, eq. (6): tau_f = tau_vis dq + [tau_cou + tau_sti exp(-tau_dec dq^2)] sgn(dq).

    Viscous and Coulomb terms come from the robot's drive data (URDF); the stiction and
    Stribeck terms are not part of the published PUMA 560 set, so they are this project's
    assumption, set here.
    """

    enabled: bool = True
    """Include friction in the plant (the inverse-dynamics baseline never compensates it)."""
    stiction_ratio: float = 0.5
    """tau_sti as a fraction of the Coulomb level (assumption): breakaway = 1.5 x Coulomb."""
    stribeck_velocity: float = 0.05
    """Velocity (rad/s) over which stiction decays; tau_dec = 1 / stribeck_velocity^2."""
    sign_smoothing_velocity: float = 0.01
    """sgn(v) is evaluated as tanh(v / this) (rad/s); 0 gives the exact discontinuous sign."""

    def check(self, where: str) -> None:
        _positive(where, "stiction_ratio", self.stiction_ratio, allow_zero=True)
        _positive(where, "stribeck_velocity", self.stribeck_velocity)
        _positive(where, "sign_smoothing_velocity", self.sign_smoothing_velocity, allow_zero=True)


@dataclass(frozen=True)
class Config:
    """All of ospnn's settings. See the section classes for each field's meaning."""

    model: ModelConfig = field(default_factory=ModelConfig)
    friction: FrictionConfig = field(default_factory=FrictionConfig)

    def to_dict(self) -> dict:
        """Plain nested dictionary (TOML/JSON-ready) of every resolved value."""
        return _to_plain(self)

    def digest(self) -> str:
        """Short SHA-256 of the resolved configuration."""
        text = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(text).hexdigest()[:12]


# ----------------------------------------------------------------------------- loading


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> Config:
    """Load a TOML file (``None``: the defaults), apply ``overrides``, validate, return."""
    data: dict = {}
    source = "defaults"
    if path is not None:
        path = Path(path)
        source = str(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError as exc:
            raise ConfigError(f"configuration file not found: {path}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    if overrides:
        data = _merge(data, overrides)
        source = f"{source} + overrides"
    return config_from_dict(data, source)


def config_from_dict(data: dict, source: str = "dict") -> Config:
    """Build and validate a :class:`Config` from a nested dictionary."""
    return _build(Config, data, "", source)


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _build(cls, data, prefix: str, source: str):
    where = prefix.rstrip(".") or "<top level>"
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: '{where}' must be a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"{source}: unknown key '{prefix}{unknown[0]}' (known in '{where}': "
            f"{', '.join(sorted(names))})"
        )
    values = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        key = prefix + f.name
        values[f.name] = _coerce(hints[f.name], data[f.name], key, source)
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        try:
            check(prefix.rstrip("."))
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    return obj


def _coerce(hint, value, key: str, source: str):
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, key + ".", source)
    origin = typing.get_origin(hint)
    if origin is typing.Union or str(origin) == "types.UnionType":
        options = [h for h in typing.get_args(hint) if h is not type(None)]
        return _coerce(options[0], value, key, source)
    if origin is tuple:
        (item_hint, _ellipsis) = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: '{key}' must be a list, got {value!r}")
        return tuple(_coerce(item_hint, v, f"{key}[{i}]", source) for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: '{key}' must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: '{key}' must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: '{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{source}: '{key}' must be finite, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: '{key}' must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported configuration type {hint} for {key}")  # a bug in ospnn


def _to_plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [_to_plain(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------- checks


def _positive(where: str, name: str, value, *, allow_zero: bool = False, minimum=None) -> None:
    key = f"{where}.{name}" if where else name
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if minimum is not None and v < minimum:
            raise ConfigError(f"'{key}' must be at least {minimum}, got {value!r}")
        if allow_zero and v < 0:
            raise ConfigError(f"'{key}' must be non-negative, got {value!r}")
        if not allow_zero and v <= 0:
            raise ConfigError(f"'{key}' must be positive, got {value!r}")
