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


QN = (0.0, math.pi / 4, -math.pi, 0.0, math.pi / 4, 0.0)


@dataclass(frozen=True)
class TrajectoryConfig:
    """The paper's reference: a periodic circle of the end-effector position, constant orientation.

    The circle is centred on the end-effector position at ``centre_configuration`` (the PUMA's
    nominal pose qn), lies in ``plane`` (base axes) and starts at centre + radius * first
    axis of the plane; the desired orientation is the one at ``centre_configuration``. The
    angular speed ramps from 0 to 2 pi / period over ``ramp_time`` with a quintic blend, so
    ẋd and ẍd start at zero (no step in ẍd).
    """

    radius: float = 0.1
    """Circle radius (m)."""
    period: float = 4.0
    """Time for one revolution at full speed (s)."""
    plane: str = "xy"
    """Plane of the circle, base axes: 'xy', 'yz' or 'xz'."""
    ramp_time: float = 1.0
    """Smooth start: time over which the angular speed reaches its final value (s)."""
    centre_configuration: tuple[float, ...] = QN
    """Joint configuration (rad) whose end-effector position is the circle's centre."""
    duration: float = 15.0
    """Simulated time for inverse dynamics and PD + gravity (s), as in Fig. 1a-b."""
    nn_duration: float = 60.0
    """Simulated time for the NN controller (s), as in Fig. 1c."""
    samples_checked: int = 360
    """Points of the circle checked for reachability and singularity before simulating."""

    def check(self, where: str) -> None:
        _positive(where, "radius", self.radius)
        _positive(where, "period", self.period)
        _positive(where, "ramp_time", self.ramp_time, allow_zero=True)
        _positive(where, "duration", self.duration)
        _positive(where, "nn_duration", self.nn_duration)
        _positive(where, "samples_checked", self.samples_checked, minimum=8)
        if self.plane not in ("xy", "yz", "xz"):
            raise ConfigError(f"'{where}.plane' must be 'xy', 'yz' or 'xz', got {self.plane!r}")


@dataclass(frozen=True)
class InverseDynamicsConfig:
    """Operational-space inverse dynamics: F = Mx(ẍd + Kv ė + Kp e) + Bx ẋ + gx, τ = Jᵀ F."""

    kp: tuple[float, ...] = (2500.0,) * 6
    """Stiffness per operational axis (1/s^2): x, y, z, then orientation about x, y, z.
    2500 gives ωn = 50 rad/s, well inside the 1 kHz sampling."""
    kv: tuple[float, ...] = (100.0,) * 6
    """Damping per operational axis (1/s); 2 sqrt(kp) is critical damping."""

    def check(self, where: str) -> None:
        _gains(where, self)


@dataclass(frozen=True)
class PDGravityConfig:
    """PD plus gravity compensation: τ = Jᵀ(Kp e + Kv ė) + g(q)."""

    kp: tuple[float, ...] = (5000.0, 5000.0, 5000.0, 100.0, 100.0, 100.0)
    """Operational stiffness: N/m for x, y, z; N m/rad for the orientation axes."""
    kv: tuple[float, ...] = (300.0, 300.0, 300.0, 4.0, 4.0, 10.0)
    """Operational damping: N s/m, then N m s/rad."""

    def check(self, where: str) -> None:
        _gains(where, self)


@dataclass(frozen=True)
class NNConfig:
    """The paper's NN adaptive controller, eqs. (14)-(15) and weight laws (38)-(45).

    F = Kv r + M̂x ẍr + B̂x ẋr + ĝx + f̂x, with four three-layer sigmoid networks whose inputs
    are z_M = [1, q], z_B = [1, q, q̇], z_g = [1, q], z_f = [1, q̇]. Second-layer weights W start
    at zero; first-layer weights V start uniformly random in [-v_init, v_init] (seeded), since
    equal V would give every hidden unit the same update forever.
    """

    kv: tuple[float, ...] = (300.0, 300.0, 300.0, 5.0, 5.0, 5.0)
    """Kv per operational axis: N s/m for x, y, z; N m s/rad for the orientation axes."""
    lam: tuple[float, ...] = (50.0,) * 6
    """Λ (1/s)."""
    lam_i: tuple[float, ...] = (1000.0,) * 6
    """Λi (1/s^2)."""
    hidden: tuple[int, ...] = (10, 10, 10, 10)
    """Hidden nodes of the M, B, g and f networks."""
    F: tuple[float, ...] = (100.0, 100.0, 2000.0, 1000.0)
    """Second-layer adaptation gains F_M, F_B, F_g, F_f."""
    G: tuple[float, ...] = (5.0, 5.0, 5.0, 5.0)
    """First-layer adaptation gains G_M, G_B, G_g, G_f."""
    kappa: float = 0.03
    """e-modification gain κ > 0."""
    v_init: float = 1.0
    """Half-width of the uniform first-layer initialisation."""
    seed: int = 2008
    """Seed of the first-layer initialisation."""

    def check(self, where: str) -> None:
        for name in ("kv", "lam", "lam_i"):
            _six(where, name, getattr(self, name))
        for name in ("hidden", "F", "G"):
            if len(getattr(self, name)) != 4:
                raise ConfigError(f"'{where}.{name}' needs 4 values (M, B, g, f), got {getattr(self, name)!r}")
            _positive(where, name, getattr(self, name))
        _positive(where, "kappa", self.kappa)
        _positive(where, "v_init", self.v_init)


@dataclass(frozen=True)
class ControllersConfig:
    """Gains of the three controllers. The paper gives none; the defaults were chosen by
    experiment on the default circle (critically damped 50 rad/s inverse dynamics; PD + gravity
    of the paper's error level; NN feedback loops below ~80 rad/s at the 1 kHz rate, κ large
    enough that the weights stop drifting over 600 s runs)."""

    id: InverseDynamicsConfig = field(default_factory=InverseDynamicsConfig)
    pdg: PDGravityConfig = field(default_factory=PDGravityConfig)
    nn: NNConfig = field(default_factory=NNConfig)


@dataclass(frozen=True)
class SimulationConfig:
    """The closed loop: plant integration, control rate, logging, divergence detection."""

    control_rate: float = 1000.0
    """Controller sampling rate (Hz); the torque is held between samples."""
    substeps: int = 2
    """RK4 steps of the plant per control period."""
    log_decimation: int = 10
    """Log every this many control periods."""
    torque_limit: tuple[float, ...] = ()
    """Joint torque saturation (N m), one per joint; empty for none."""
    blowup_torque: float = 1.0e4
    """A commanded torque above this (N m) stops the run as diverged."""
    joint_limit_margin: float = 0.2
    """Leaving the joint limits by more than this (rad) stops the run as diverged."""
    stop_at_joint_limits: bool = True
    """Whether a joint-limit excursion counts as divergence."""

    def check(self, where: str) -> None:
        _positive(where, "control_rate", self.control_rate)
        _positive(where, "substeps", self.substeps)
        _positive(where, "log_decimation", self.log_decimation)
        _positive(where, "blowup_torque", self.blowup_torque)
        _positive(where, "joint_limit_margin", self.joint_limit_margin, allow_zero=True)
        if self.torque_limit:
            _six(where, "torque_limit", self.torque_limit)


ESTIMATORS = ("ideal", "diff-lpf", "kalman", "model-observer")


@dataclass(frozen=True)
class SensingConfig:
    """What the controller sees: the real robot of section 4.2 has joint encoders only.

    Positions are quantised by the encoders (motor-side counts divided by the gear ratio),
    optionally noisy, sampled at the control rate; the computed torque reaches the drives
    ``delay_samples`` periods later; velocity comes from the selected estimator:

    * ``ideal``: the true joint velocity (the simulation study of section 4.1);
    * ``diff-lpf``: backward difference of positions through a Butterworth low-pass filter
      (the paper's real-time setting), designed and discretised (Tustin) with python-control;
    * ``kalman``: steady-state Kalman filter on a per-joint constant-acceleration model
      (python-control's dlqe), model-free;
    * ``model-observer``: an observer that predicts with the nominal rigid-body model
      (aba, no friction) and the applied torque, with a disturbance state per joint for the
      unmodelled friction, corrected by pole-placed output injection.
    """

    estimator: str = "ideal"
    """One of 'ideal', 'diff-lpf', 'kalman', 'model-observer'."""
    quantise: bool = False
    """Quantise joint positions to the encoder resolution."""
    encoder_counts: float = 1000.0
    """Encoder counts per motor revolution (assumption: 250-line quadrature encoders);
    joint resolution = 2 pi / (counts |G|)."""
    resolution: tuple[float, ...] = ()
    """Explicit joint resolutions (rad), one per joint, overriding encoder_counts; empty: derived."""
    delay_samples: int = 0
    """Computation delay: the torque computed at sample k is applied from sample k + this."""
    noise_std: float = 0.0
    """Standard deviation of white position-measurement noise before quantisation (rad)."""
    noise_seed: int = 1
    """Seed of the measurement noise."""
    lpf_order: int = 2
    """Order of the Butterworth low-pass filter of the diff-lpf estimator."""
    lpf_cutoff_hz: float = 20.0
    """Cut-off frequency of that filter (Hz); must be below the Nyquist frequency."""
    kalman_jerk_std: float = 200.0
    """Process noise of the Kalman filter: standard deviation of the jerk (rad/s^3)."""
    observer_bandwidth_hz: float = 50.0
    """Model-based observer: both error poles at z = exp(-2 pi f T)."""
    observer_poles: tuple[float, ...] = ()
    """Explicit z-plane error poles (3 values: position, velocity, disturbance) of the
    model-based observer, overriding the bandwidth."""

    def check(self, where: str) -> None:
        if self.estimator not in ESTIMATORS:
            raise ConfigError(f"'{where}.estimator' must be one of {', '.join(ESTIMATORS)}, got {self.estimator!r}")
        _positive(where, "encoder_counts", self.encoder_counts)
        if self.resolution:
            _six(where, "resolution", self.resolution)
        _positive(where, "delay_samples", self.delay_samples, allow_zero=True)
        _positive(where, "noise_std", self.noise_std, allow_zero=True)
        _positive(where, "lpf_order", self.lpf_order, minimum=1)
        if self.lpf_order > 8:
            raise ConfigError(f"'{where}.lpf_order' must be at most 8, got {self.lpf_order}")
        _positive(where, "lpf_cutoff_hz", self.lpf_cutoff_hz)
        _positive(where, "kalman_jerk_std", self.kalman_jerk_std)
        _positive(where, "observer_bandwidth_hz", self.observer_bandwidth_hz)
        if self.observer_poles:
            if len(self.observer_poles) != 3:
                raise ConfigError(f"'{where}.observer_poles' needs 3 values, got {self.observer_poles!r}")
            if any(abs(z) >= 1 for z in self.observer_poles):
                raise ConfigError(
                    f"'{where}.observer_poles' = {self.observer_poles!r}: unstable observer gains "
                    "(every error pole must lie inside the unit circle, |z| < 1)"
                )


@dataclass(frozen=True)
class Config:
    """All of ospnn's settings. See the section classes for each field's meaning."""

    model: ModelConfig = field(default_factory=ModelConfig)
    friction: FrictionConfig = field(default_factory=FrictionConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    controllers: ControllersConfig = field(default_factory=ControllersConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)

    def to_dict(self) -> dict:
        """Plain nested dictionary (TOML/JSON-ready) of every resolved value."""
        return _to_plain(self)

    def digest(self) -> str:
        """Short SHA-256 of the resolved configuration."""
        text = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(text).hexdigest()[:12]


# ----------------------------------------------------------------------------- loading


SCENARIOS_DIR = Path(__file__).parent / "scenarios"


def scenario_names() -> list[str]:
    """Names of the shipped configurations (``ospnn/core/scenarios/<name>.toml``)."""
    return sorted(p.stem for p in SCENARIOS_DIR.glob("*.toml"))


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> Config:
    """Load a TOML file or a shipped scenario name such as ``realtime`` (``None``: the
    defaults), apply ``overrides``, validate, return."""
    data: dict = {}
    source = "defaults"
    if path is not None:
        if isinstance(path, str) and path in scenario_names():
            path = SCENARIOS_DIR / f"{path}.toml"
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


def with_scenario(config: Config, name: str) -> Config:
    """``config`` with a shipped scenario's values laid over it (e.g. the report's §4.2 runs
    use the user's configuration with ``realtime.toml`` on top)."""
    path = SCENARIOS_DIR / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"no shipped scenario named {name!r} (known: {', '.join(scenario_names())})")
    return config_from_dict(_merge(config.to_dict(), tomllib.loads(path.read_text())), f"{path} over the configuration")


def config_from_dict(data: dict, source: str = "dict") -> Config:
    """Build and validate a :class:`Config` from a nested dictionary."""
    config = _build(Config, data, "", source)
    nyquist = config.simulation.control_rate / 2
    if config.sensing.lpf_cutoff_hz >= nyquist:
        raise ConfigError(
            f"{source}: 'sensing.lpf_cutoff_hz' = {config.sensing.lpf_cutoff_hz:g} Hz is not below "
            f"the Nyquist frequency {nyquist:g} Hz of simulation.control_rate"
        )
    if config.sensing.observer_bandwidth_hz >= nyquist:
        raise ConfigError(
            f"{source}: 'sensing.observer_bandwidth_hz' = {config.sensing.observer_bandwidth_hz:g} Hz "
            f"is not below the Nyquist frequency {nyquist:g} Hz"
        )
    return config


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


def _six(where: str, name: str, value) -> None:
    if len(value) != 6:
        raise ConfigError(f"'{where}.{name}' needs 6 values (one per axis or joint), got {value!r}")
    _positive(where, name, value)


def _gains(where: str, section) -> None:
    for name in ("kp", "kv"):
        _six(where, name, getattr(section, name))
