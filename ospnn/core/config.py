"""The one configuration structure of ospnn: validated, documented, loadable from and written to TOML.

Every field has a default. The defaults are **our scenario: choices the paper leaves open**.
The paper gives no gains, trajectory details, network sizes or rates, so those were chosen here
(each section says how); where it does say (the networks' inputs, the weight laws, the robot),
the defaults follow it. A TOML file names only what it changes::

    [friction]
    stiction_ratio = 0.3

    [controllers.nn]
    kappa = 0.01

The sections are frozen pydantic models; attribute access is plain (``config.controllers.nn.kappa``)
and a validated variant is derived with :meth:`Config.updated`. Unknown keys, wrong types
(a bool is never taken for a number, nor a number for a bool) and out-of-range values raise
:class:`ConfigError` naming the dotted key (``friction.stiction_ratio``, ``controllers.nn.F[2]``)
and where it came from (the file, ``defaults``, ``dict``). Integers are accepted for real
numbers and lists for tuples. Units are SI: metres, radians, seconds, newtons and newton metres.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
import typing
from pathlib import Path
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar

import tomli_w
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    ValidationError,
    model_validator,
)

from ospnn.core.errors import OspnnError
from ospnn.core.files import UnreadableInput, parse_toml, read_input
from ospnn.core.limits import MAX_C_INT


class ConfigError(OspnnError, ValueError):
    """A configuration value is unknown, of the wrong type or out of range."""


# ----------------------------------------------------------------------------- checks


class _Invalid(ValueError):
    """A check's complaint, without the key: :func:`_config_error` knows the dotted key.

    The message reads ``'<key>' <text>``; ``item`` adds `` at '<key>[item]'`` for a list
    element; ``key`` names a key below the validated one (for the checks of :class:`Config`
    across sections).
    """

    def __init__(self, text: str, *, item: int | None = None, key: str | None = None):
        super().__init__(text)
        self.text, self.item, self.key = text, item, key

    def message(self, key: str) -> str:
        if self.key is not None:
            key = f"{key}.{self.key}" if key else self.key
        where = f" at '{key}[{self.item}]'" if self.item is not None else ""
        return f"'{key}' {self.text}{where}"


def _positive(*, allow_zero: bool = False, minimum: float | None = None) -> AfterValidator:
    """Range check of a number or of every element of a tuple."""

    def check(value):
        values = value if isinstance(value, tuple) else (value,)
        for i, v in enumerate(values):
            if minimum is not None and v < minimum:
                why = f"must be at least {minimum}"
            elif allow_zero and v < 0:
                why = "must be non-negative"
            elif not allow_zero and v <= 0:
                why = "must be positive"
            else:
                continue
            raise _Invalid(f"{why}, got {v!r}", item=i if isinstance(value, tuple) else None)
        return value

    return AfterValidator(check)


def _at_most(maximum: int) -> AfterValidator:
    def check(value):
        if value > maximum:
            raise _Invalid(f"must be at most {maximum}, got {value!r}")
        return value

    return AfterValidator(check)


def _length(n: int, meaning: str | None = None, *, empty_ok: bool = False) -> AfterValidator:
    """``n`` values (or none, with ``empty_ok``)."""

    def check(value: tuple):
        if len(value) != n and not (empty_ok and not value):
            what = f" ({meaning})" if meaning else ""
            raise _Invalid(f"needs {n} values{what}, got {list(value)!r}")
        return value

    return AfterValidator(check)


def _one_of(options: tuple[str, ...]) -> AfterValidator:
    def check(value: str):
        if value not in options:
            raise _Invalid(f"must be one of {', '.join(options)}, got {value!r}")
        return value

    return AfterValidator(check)


def _inside_unit_circle(value: tuple) -> tuple:
    for i, z in enumerate(value):
        if abs(z) >= 1:
            raise _Invalid(
                f"= {list(value)!r}: unstable observer gains "
                f"(every error pole must lie inside the unit circle, |z| < 1), got {z!r}",
                item=i,
            )
    return value


def _list_only(value):
    # pydantic's lax tuple also takes sets and generators; a configuration value is a list
    if not isinstance(value, (list, tuple)):
        raise _Invalid(f"must be a list, got {value!r}")
    return value


# Strict scalars: no bool/int confusion, no strings parsed as numbers; an int given for a
# Number becomes a float (so the digest does not depend on how a value was written).
Number = StrictFloat
Integer = StrictInt
Flag = StrictBool
Text = StrictStr
Numbers = Annotated[tuple[StrictFloat, ...], BeforeValidator(_list_only)]
Integers = Annotated[tuple[StrictInt, ...], BeforeValidator(_list_only)]

Six = Annotated[Numbers, _length(6, "one per axis or joint"), _positive()]
SixOrNone = Annotated[Numbers, _length(6, "one per axis or joint", empty_ok=True), _positive()]
FourGains = Annotated[Numbers, _length(4, "M, B, g, f"), _positive()]
FourRates = Annotated[Numbers, _length(4, "M, B, g, f"), _positive(allow_zero=True)]


class _Section(BaseModel):
    """Frozen, unknown keys refused, finite numbers only; attribute docstrings are the field docs."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, use_attribute_docstrings=True)
    _key: ClassVar[str] = ""
    """Dotted key of this section in :class:`Config` (for error messages)."""

    def __init__(self, /, **data: Any) -> None:
        # direct construction (``NNConfig(kappa=...)``) is validated like a file
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise _config_error(exc, type(self), f"{type(self).__name__}(...)") from None

    # Mark this __init__ as pydantic's own (the flag pydantic puts on BaseModel.__init__), so
    # validating a nested table goes through the core validator, not through this wrapper:
    # otherwise each nesting level would wrap the inner ConfigError again.
    # tests/test_config.py checks nested messages come out unwrapped.
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]

    def __setattr__(self, name: str, value: Any) -> None:
        # as a frozen dataclass did (AttributeError), with the way to a variant
        raise AttributeError(f"{type(self).__name__} is frozen: derive a variant with Config.updated({{...}})")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"{type(self).__name__} is frozen")


# ----------------------------------------------------------------------------- sections


def _nonzero(value):
    if value == 0:
        raise _Invalid(f"must be non-zero, got {value!r}")
    return value


class DriveConfig(_Section):
    """One joint's drive, as ``<ospnn:drive>`` gives it in a URDF (motor side; joint side is
    armature G² Jm, viscous G² B, Coulomb |G| Tc with Tc+ / Tc− swapped for a negative G).
    Friction left out keeps the URDF's own ``<dynamics damping friction>`` for that joint."""

    _key: ClassVar[str] = "model.drives.<joint>"

    gear_ratio: Annotated[Number, AfterValidator(_nonzero)] = 1.0
    """G: motor turns per joint turn (signed, non-zero)."""
    motor_inertia: Annotated[Number, _positive(allow_zero=True)] = 0.0
    """Rotor inertia Jm (kg m²); the joint sees G² Jm on M's diagonal (the armature)."""
    motor_viscous: Annotated[Number, _positive(allow_zero=True)] | None = None
    """Motor-side viscous friction B (N m s/rad); none: the URDF's damping (joint side)."""
    motor_coulomb_pos: Annotated[Number, _positive(allow_zero=True)] | None = None
    """Motor-side Coulomb friction Tc+ for positive motor motion (N m); none: the URDF's friction."""
    motor_coulomb_neg: Annotated[Number, _positive(allow_zero=True)] | None = None
    """Motor-side Coulomb friction Tc− for negative motor motion, a magnitude (N m); none: the
    URDF's friction."""


class ModelConfig(_Section):
    """Which robot and end-effector frame; how close to a singularity is too close."""

    _key: ClassVar[str] = "model"

    robot: Text = "puma560"
    """A shipped robot name (``puma560``, ``ur5``, ``panda``), a URDF file path, or
    ``example-robot-data:<path>`` for a URDF of the installed example-robot-data package
    (``pip install 'ospnn[robots]'``; the path below its ``robots/`` folder, e.g.
    ``example-robot-data:ur_description/urdf/ur10_joint_limited_robot.urdf``)."""
    frame: Text = "ee"
    """End-effector frame name in the URDF (for the PUMA 560: DH frame 6)."""
    locked_joints: dict[Text, Number] = Field(default_factory=dict)
    """Joints held fixed at the given positions (rad or m), ``{name = value, ...}``: the model is
    Pinocchio's reduced model (``buildReducedModel``) without them, on the native and the Python
    side alike. Each name must be a 1-DoF joint of the URDF and each value inside its limits."""
    drives: dict[Text, DriveConfig] = Field(default_factory=dict)
    """Drive data per joint name (``[model.drives.<joint>]``), with the meaning of the URDF's
    ``<ospnn:drive>`` and over it: armature (rotor inertia × gear²) and friction for a URDF that
    has none. Real arms' light distal links are dominated by their rotors' inertia."""
    task: Annotated[Text, _one_of(("pose", "position"))] = "pose"
    """Operational task: ``pose`` (6-D, position and orientation) or ``position`` (3-D, the
    frame origin only; J's first three rows). A pose task needs at least 6 joints."""
    max_jacobian_condition: Annotated[Number, _positive(minimum=1.0)] = 1.0e4
    """Poses where cond(J) exceeds this are refused as (near) singular."""


class FrictionConfig(_Section):
    """Joint friction, eq. (6): tau_f = tau_vis dq + [tau_cou + tau_sti exp(-tau_dec dq^2)] sgn(dq).

    Viscous and Coulomb terms come from the robot's drive data (URDF); the stiction and
    Stribeck terms are not part of the published PUMA 560 set, so they are this project's
    assumption, set here.
    """

    _key: ClassVar[str] = "friction"

    enabled: Flag = True
    """Include friction in the plant (the inverse-dynamics baseline never compensates it)."""
    stiction_ratio: Annotated[Number, _positive(allow_zero=True)] = 0.5
    """tau_sti as a fraction of the Coulomb level (assumption): breakaway = 1.5 x Coulomb."""
    stribeck_velocity: Annotated[Number, _positive()] = 0.05
    """Velocity (rad/s) over which stiction decays; tau_dec = 1 / stribeck_velocity^2."""
    sign_smoothing_velocity: Annotated[Number, _positive(allow_zero=True)] = 0.01
    """sgn(v) is evaluated as tanh(v / this) (rad/s); 0 gives the exact discontinuous sign."""


QN = (0.0, math.pi / 4, -math.pi, 0.0, math.pi / 4, 0.0)
SHIPPED_ROBOT_NAMES = ("puma560", "ur5", "panda")
"""``model.robot`` names of the shipped URDFs (``ospnn.symbolic.description.SHIPPED_ROBOTS``)."""
DESIGNED_KEYS = ("controllers.id.kp", "controllers.id.kv", "controllers.pdg.kp", "controllers.pdg.kv",
                 "controllers.pdg.ki", "controllers.nn.kv", "controllers.nn.lam", "controllers.nn.lam_i",
                 "controllers.nn.F", "controllers.nn.G", "controllers.posture.k0", "controllers.posture.d0")
"""The gains :mod:`ospnn.sim.gains` sets when the gains are designed from the model."""


class TrajectoryConfig(_Section):
    """The paper's reference: a periodic circle of the end-effector position, constant orientation.

    The circle is centred on the end-effector position at ``centre_configuration`` (the PUMA's
    nominal pose qn), lies in ``plane`` (base axes) and starts at centre + radius * first
    axis of the plane; the desired orientation is the one at ``centre_configuration``. The
    angular speed ramps from 0 to 2 pi / period over ``ramp_time`` with a quintic blend, so
    ẋd and ẍd start at zero (no step in ẍd).
    """

    _key: ClassVar[str] = "trajectory"

    radius: Annotated[Number, _positive()] = 0.1
    """Circle radius (m)."""
    period: Annotated[Number, _positive()] = 4.0
    """Time for one revolution at full speed (s)."""
    plane: Annotated[Text, _one_of(("xy", "yz", "xz"))] = "xy"
    """Plane of the circle, base axes: 'xy', 'yz' or 'xz'."""
    ramp_time: Annotated[Number, _positive(allow_zero=True)] = 1.0
    """Smooth start: time over which the angular speed reaches its final value (s)."""
    centre_configuration: Numbers = QN
    """Joint configuration (rad) whose end-effector position is the circle's centre."""
    duration: Annotated[Number, _positive()] = 15.0
    """Simulated time for inverse dynamics and PD + gravity (s), as in Fig. 1a-b."""
    nn_duration: Annotated[Number, _positive()] = 60.0
    """Simulated time for the NN controller (s), as in Fig. 1c."""
    samples_checked: Annotated[Integer, _positive(minimum=8)] = 360
    """Points of the circle checked for reachability and singularity before simulating."""


class InverseDynamicsConfig(_Section):
    """Operational-space inverse dynamics: F = Mx(ẍd + Kv ė + Kp e) + Bx ẋ + gx, τ = Jᵀ F."""

    _key: ClassVar[str] = "controllers.id"

    kp: Six = (2500.0,) * 6
    """Stiffness per operational axis (1/s^2): x, y, z, then orientation about x, y, z.
    2500 gives ωn = 50 rad/s, well inside the 1 kHz sampling."""
    kv: Six = (100.0,) * 6
    """Damping per operational axis (1/s); 2 sqrt(kp) is critical damping."""


class PDGravityConfig(_Section):
    """PD plus gravity compensation: τ = Jᵀ(Kp e + Kv ė + Ki ∫e) + g(q; π_model).

    With ``ki`` zero (the default) it is the paper's PD + gravity; a positive ``ki`` makes it
    PID + gravity. The shipped gains are our scenario, chosen to give the paper's PD + gravity
    error level; they are weaker than the NN's own fixed feedback Kv r. The matched-gains study
    runs it with that feedback instead: Kp = Kv Λ, Kd = Kv (and Ki = Kv Λi for PID + gravity).
    """

    _key: ClassVar[str] = "controllers.pdg"

    kp: Six = (5000.0, 5000.0, 5000.0, 100.0, 100.0, 100.0)
    """Operational stiffness: N/m for x, y, z; N m/rad for the orientation axes."""
    kv: Six = (300.0, 300.0, 300.0, 4.0, 4.0, 10.0)
    """Operational damping: N s/m, then N m s/rad."""
    ki: Annotated[Numbers, _length(6, "one per axis or joint"), _positive(allow_zero=True)] = (0.0,) * 6
    """Operational integral gain: N/(m s) for x, y, z, then N m/(rad s); 0: PD + gravity."""


FRICTION_INPUTS = ("position-velocity", "velocity")
"""The friction network's input choices (``controllers.nn.friction_input``)."""


class NNConfig(_Section):
    """The paper's NN adaptive controller, eqs. (14)-(15) and weight laws (38)-(45).

    F = Kv r + M̂x ẍr + B̂x ẋr + ĝx + f̂x, with four three-layer sigmoid networks whose inputs
    are z_M = [1, q], z_B = [1, q, q̇], z_g = [1, q] and z_f (``friction_input``). Second-layer
    weights W start at zero; first-layer weights V start uniformly random in [-v_init, v_init]
    (seeded), since equal V would give every hidden unit the same update forever.

    The gains are our scenario (the paper gives none): chosen by experiment on the default circle.
    A zero adaptation gain freezes that layer at its initial weights (F = G = 0: the fixed
    feedback Kv r alone, the ablation study's "no learning").
    """

    _key: ClassVar[str] = "controllers.nn"

    kv: Six = (300.0, 300.0, 300.0, 5.0, 5.0, 5.0)
    """Kv per operational axis: N s/m for x, y, z; N m s/rad for the orientation axes."""
    lam: Six = (50.0,) * 6
    """Λ (1/s)."""
    lam_i: Six = (1000.0,) * 6
    """Λi (1/s^2)."""
    hidden: Annotated[Integers, _length(4, "M, B, g, f"), _positive()] = (10, 10, 10, 10)
    """Hidden nodes of the M, B, g and f networks."""
    F: FourRates = (100.0, 100.0, 2000.0, 1000.0)
    """Second-layer adaptation gains F_M, F_B, F_g, F_f (>= 0; 0 freezes that network's W)."""
    G: FourRates = (5.0, 5.0, 5.0, 5.0)
    """First-layer adaptation gains G_M, G_B, G_g, G_f (>= 0; 0 freezes that network's V)."""
    kappa: Annotated[Number, _positive()] = 0.03
    """e-modification gain κ > 0."""
    v_init: Annotated[Number, _positive()] = 1.0
    """Half-width of the uniform first-layer initialisation."""
    seed: Integer = 2008
    """Seed of the first-layer initialisation."""
    friction_input: Annotated[Text, _one_of(FRICTION_INPUTS)] = "position-velocity"
    """Input of the friction network: ``position-velocity``, z_f = [1, q, q̇], the paper's
    fx(q, q̇) = J⁻ᵀ(q) τf(q̇) (eqs. 5, 25); ``velocity``, z_f = [1, q̇], which cannot represent
    the J⁻ᵀ(q) factor (the friction-input study compares the two)."""


def _joint_gain_value(value):
    """A gain: one number for every joint, or a non-empty list of one per joint (the count is
    checked where the robot is known). Bools, strings and non-finite values are refused."""

    def number(v, item=None):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _Invalid(f"must be a number or a list of numbers (one per joint), got {v!r}", item=item)
        if not math.isfinite(v):
            raise _Invalid(f"must be finite, got {v!r}", item=item)
        return float(v)

    if isinstance(value, (list, tuple)):
        if not value:
            raise _Invalid("must be a number or a non-empty list of numbers (one per joint), got []")
        return tuple(number(v, i) for i, v in enumerate(value))
    return number(value)


JointGains = Annotated[float | tuple[float, ...], BeforeValidator(_joint_gain_value), _positive(allow_zero=True)]
"""A non-negative gain for every joint, or one per joint."""


class PostureConfig(_Section):
    """The null-space posture term of redundant arms (more joints than task rows, n > m):
    τ = Jᵀ F + Nᵀ τ₀ with τ₀ = −K₀ (q − q_rest) − D₀ q̇ (Khatib 1987). Inverse dynamics and
    PD + gravity project τ₀ with the dynamically consistent Nᵀ = I − Jᵀ J̄ᵀ of the model, the
    NN controller (no model) with the kinematic I − J⁺ J. Unused for n = m (the PUMA 560, UR5)."""

    _key: ClassVar[str] = "controllers.posture"

    k0: JointGains = 20.0
    """K₀ (N m/rad, >= 0): one value for every joint, or one per joint."""
    d0: JointGains = 5.0
    """D₀ (N m s/rad, >= 0): one value for every joint, or one per joint."""
    q_rest: Numbers = ()
    """Rest posture (rad), one per joint; empty: the trajectory's ``centre_configuration``."""


GAIN_SOURCES = ("auto", "model", "configured")
"""``controllers.design.gains``: where the controllers' gains come from."""


class GainDesignConfig(_Section):
    """Gains designed from the robot's model (:mod:`ospnn.sim.gains`): a closed-loop bandwidth per
    group of axes at the nominal pose, within the sampled loop's stability limit, turned into each
    controller's gains. ``auto`` (the default) designs them for a robot given as a URDF (a path,
    or ``example-robot-data:``) and keeps the configured gains for the shipped robots, whose
    scenarios are the paper's (the PUMA 560) and ours (UR5, Panda); ``model`` always designs them;
    ``configured`` never does (set this to choose gains by hand for your URDF)."""

    _key: ClassVar[str] = "controllers.design"

    gains: Annotated[Text, _one_of(GAIN_SOURCES)] = "auto"
    """``auto``, ``model`` or ``configured`` (see above)."""
    position_bandwidth: Annotated[Number, _positive()] = 30.0
    """Closed-loop bandwidth ω of the position axes x, y, z (rad/s)."""
    orientation_bandwidth: Annotated[Number, _positive()] = 30.0
    """The same for the orientation axes (rad/s)."""
    posture_bandwidth: Annotated[Number, _positive()] = 10.0
    """The same for the null-space posture of a redundant arm: its fastest mode's (rad/s)."""
    damping_ratio: Annotated[Number, _positive()] = 1.0
    """ζ of every designed loop (1: critically damped)."""


class ControllersConfig(_Section):
    """Gains of the three controllers. The paper gives none; the defaults are our scenario,
    chosen by experiment on the default circle (critically damped 50 rad/s inverse dynamics; PD + gravity
    of the paper's error level; NN feedback loops below ~80 rad/s at the 1 kHz rate, κ large
    enough that the weights stop drifting over 600 s runs)."""

    _key: ClassVar[str] = "controllers"

    id: InverseDynamicsConfig = Field(default_factory=InverseDynamicsConfig)
    """Operational-space inverse dynamics (exact model, no friction compensation)."""
    pdg: PDGravityConfig = Field(default_factory=PDGravityConfig)
    """PD plus gravity compensation."""
    nn: NNConfig = Field(default_factory=NNConfig)
    """The NN adaptive controller."""
    posture: PostureConfig = Field(default_factory=PostureConfig)
    """Null-space posture term of redundant arms (n > task dimension)."""
    design: GainDesignConfig = Field(default_factory=GainDesignConfig)
    """Where the gains come from: configured, or designed from the model (a URDF's default)."""

    def designed(self, robot: str) -> bool:
        """Whether the gains are designed from the model for ``robot`` (``model.robot``)."""
        return self.design.gains == "model" or (self.design.gains == "auto" and robot not in SHIPPED_ROBOT_NAMES)


class SimulationConfig(_Section):
    """The closed loop: plant integration, control rate, logging, divergence detection."""

    _key: ClassVar[str] = "simulation"

    control_rate: Annotated[Number, _positive()] = 1000.0
    """Controller sampling rate (Hz); the torque is held between samples."""
    substeps: Annotated[Integer, _positive(), _at_most(MAX_C_INT)] = 2
    """RK4 steps of the plant per control period (at least; see ``auto_substeps``)."""
    auto_substeps: Flag = True
    """Raise the RK4 steps per period when the plant's fastest mode (joint damping and the slope
    of the smoothed friction over M(q), at the nominal pose and along the circle) needs them to
    stay stable with a margin; false: refuse such a plant, naming the mode and the substeps."""
    log_decimation: Annotated[Integer, _positive(), _at_most(MAX_C_INT)] = 10
    """Log every this many control periods."""
    torque_limit: Annotated[Numbers, _positive()] = ()
    """Joint torque saturation (N m), one per joint of the robot (checked when the run is set
    up); empty for none."""
    blowup_torque: Annotated[Number, _positive()] = 1.0e4
    """A commanded torque above this (N m) stops the run as diverged."""
    joint_limit_margin: Annotated[Number, _positive(allow_zero=True)] = 0.2
    """Leaving the joint limits by more than this (rad) stops the run as diverged."""
    stop_at_joint_limits: Flag = True
    """Whether a joint-limit excursion counts as divergence."""


ESTIMATORS = ("ideal", "diff-lpf", "kalman", "model-observer")


class SensingConfig(_Section):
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

    The cut-off and the observer bandwidth must lie below the Nyquist frequency of
    ``simulation.control_rate`` (checked by :class:`Config`).
    """

    _key: ClassVar[str] = "sensing"

    estimator: Annotated[Text, _one_of(ESTIMATORS)] = "ideal"
    """One of 'ideal', 'diff-lpf', 'kalman', 'model-observer'."""
    quantise: Flag = False
    """Quantise joint positions to the encoder resolution."""
    encoder_counts: Annotated[Number, _positive()] = 1000.0
    """Encoder counts per motor revolution (assumption: 250-line quadrature encoders);
    joint resolution = 2 pi / (counts |G|)."""
    resolution: SixOrNone = ()
    """Explicit joint resolutions (rad), one per joint, overriding encoder_counts; empty: derived."""
    delay_samples: Annotated[Integer, _positive(allow_zero=True), _at_most(MAX_C_INT)] = 0
    """Computation delay: the torque computed at sample k is applied from sample k + this."""
    noise_std: Annotated[Number, _positive(allow_zero=True)] = 0.0
    """Standard deviation of white position-measurement noise before quantisation (rad)."""
    noise_seed: Integer = 1
    """Seed of the measurement noise."""
    lpf_order: Annotated[Integer, _positive(minimum=1), _at_most(8)] = 2
    """Order of the Butterworth low-pass filter of the diff-lpf estimator."""
    lpf_cutoff_hz: Annotated[Number, _positive()] = 20.0
    """Cut-off frequency of that filter (Hz); must be below the Nyquist frequency."""
    kalman_jerk_std: Annotated[Number, _positive()] = 200.0
    """Process noise of the Kalman filter: standard deviation of the jerk (rad/s^3)."""
    observer_bandwidth_hz: Annotated[Number, _positive()] = 50.0
    """Model-based observer: both error poles at z = exp(-2 pi f T)."""
    observer_poles: Annotated[
        Numbers, _length(3, "position, velocity, disturbance", empty_ok=True), AfterValidator(_inside_unit_circle)
    ] = ()
    """Explicit z-plane error poles (3 values: position, velocity, disturbance) of the
    model-based observer, overriding the bandwidth."""


def _scale_value(value):
    """A scale factor: one number for every body, or a list of one per body (checked where the
    robot is known). Bools, strings and non-finite values are refused here, with the item."""

    def number(v, item=None):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _Invalid(f"must be a number or a list of numbers (one per body), got {v!r}", item=item)
        if not math.isfinite(v):
            raise _Invalid(f"must be finite, got {v!r}", item=item)
        return float(v)

    if isinstance(value, (list, tuple)):
        if not value:
            raise _Invalid("needs one value, or one per body, got []")
        return tuple(number(v, i) for i, v in enumerate(value))
    return number(value)


Scale = Annotated[float | tuple[float, ...], BeforeValidator(_scale_value), _positive()]
"""A positive scale factor for every body, or one per body."""


def _rigid_body_inertia(value: tuple) -> tuple:
    """An inertia about the centre of mass (ixx, ixy, ixz, iyy, iyz, izz): positive
    semi-definite, and its principal moments obey the triangle inequality a + b >= c."""
    import numpy as np  # only for this check: the configuration module stays light otherwise

    ixx, ixy, ixz, iyy, iyz, izz = value
    moments = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    # rounding of the eigen-solver only: a thin disc (a + b = c) or a point mass (0) is fine
    tol = 1e-12 * max(float(np.abs(moments).sum()), 1e-300)
    shown = "[" + ", ".join(f"{m:.6g}" for m in moments) + "] kg m^2"
    if moments[0] < -tol:
        raise _Invalid(f"= {list(value)!r} is not positive semi-definite: principal moments (eigenvalues) {shown}")
    if moments[0] + moments[1] < moments[2] - tol:
        raise _Invalid(
            f"= {list(value)!r} violates the triangle inequality of the principal moments: "
            f"{moments[0]:.6g} + {moments[1]:.6g} < {moments[2]:.6g} (eigenvalues {shown}); no rigid body has it"
        )
    return value


class PayloadConfig(_Section):
    """A rigid payload held by the plant's end effector, unknown to every model.

    Its inertial parameters are added to the body that carries the end-effector frame
    (``model.frame``; the PUMA's last body) of the plant only: inverse dynamics, PD + gravity's
    g(q) and the model-based observer keep the model's parameters (``[model_error]``). The
    default, a zero mass, is no payload.
    """

    _key: ClassVar[str] = "plant.payload"

    mass: Annotated[Number, _positive(allow_zero=True)] = 0.0
    """Payload mass (kg); 0: no payload."""
    com: Annotated[Numbers, _length(3, "x, y, z")] = (0.0, 0.0, 0.0)
    """Centre of mass (m) in the end-effector frame ``model.frame``."""
    inertia: Annotated[Numbers, _length(6, "ixx, ixy, ixz, iyy, iyz, izz"), AfterValidator(_rigid_body_inertia)] = (
        (0.0,) * 6
    )
    """Inertia about the centre of mass, end-effector frame axes (kg m^2): ixx, ixy, ixz, iyy,
    iyz, izz; positive semi-definite with principal moments obeying the triangle inequality.
    Zero (the default): a point mass."""


class PlantConfig(_Section):
    """The simulated robot where it differs from the robot description (the model)."""

    _key: ClassVar[str] = "plant"

    payload: PayloadConfig = Field(default_factory=PayloadConfig)
    """A rigid payload on the end effector, plant only."""


class ModelErrorConfig(_Section):
    """How the model used by the controllers and the observer differs from the robot.

    The model's dynamic parameters (10 per body about its joint frame, Pinocchio's order
    m, m c, I; then the armature) are the robot's nominal ones with ``mass_scale`` on m,
    ``first_moment_scale`` on m c and ``inertia_scale`` on the six inertia entries (about the
    joint frame), then each parameter multiplied by (1 + relative_std * N(0, 1)), drawn from
    ``seed`` and redrawn until M(q) is positive definite at sampled poses. The scales act on
    the parameters, not on the body as a whole: ``mass_scale`` alone also moves the centre of
    mass; all three equal to k is a body k times denser. The defaults (scales 1, std 0) make
    the model the nominal robot; friction is plant-only either way.
    """

    _key: ClassVar[str] = "model_error"

    mass_scale: Scale = 1.0
    """Factor on each body's mass m: one number, or one per body (in joint order)."""
    first_moment_scale: Scale = 1.0
    """Factor on each body's first moment m c (kg m): one number, or one per body."""
    inertia_scale: Scale = 1.0
    """Factor on each body's six inertia entries about its joint frame (kg m^2): one number,
    or one per body."""
    relative_std: Annotated[Number, _positive(allow_zero=True)] = 0.0
    """Standard deviation of the seeded relative perturbation of every parameter (1 = 100 %);
    0: none. Zero parameters stay zero."""
    seed: Annotated[Integer, _positive(allow_zero=True)] = 0
    """Seed of that perturbation (a non-negative integer)."""


class Config(_Section):
    """All of ospnn's settings. See the section classes for each field's meaning.

    Frozen; derive a validated variant with :meth:`updated` (not ``model_copy``, which skips
    validation).
    """

    model: ModelConfig = Field(default_factory=ModelConfig)
    """The robot and its end-effector frame."""
    friction: FrictionConfig = Field(default_factory=FrictionConfig)
    """Joint friction of the plant."""
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig)
    """The reference circle and the simulated durations."""
    controllers: ControllersConfig = Field(default_factory=ControllersConfig)
    """Gains of the three controllers."""
    simulation: SimulationConfig = Field(default_factory=SimulationConfig)
    """The closed loop: rates, integration, logging, divergence."""
    sensing: SensingConfig = Field(default_factory=SensingConfig)
    """What the controller measures and how velocity is estimated."""
    plant: PlantConfig = Field(default_factory=PlantConfig)
    """The simulated robot where it differs from the model: a payload."""
    model_error: ModelErrorConfig = Field(default_factory=ModelErrorConfig)
    """How the controllers' model differs from the robot (exact by default)."""

    @model_validator(mode="after")
    def _below_nyquist(self) -> Config:
        nyquist = self.simulation.control_rate / 2
        if self.sensing.lpf_cutoff_hz >= nyquist:
            raise _Invalid(
                f"= {self.sensing.lpf_cutoff_hz:g} Hz is not below the Nyquist frequency {nyquist:g} Hz "
                "of simulation.control_rate",
                key="sensing.lpf_cutoff_hz",
            )
        if self.sensing.observer_bandwidth_hz >= nyquist:
            raise _Invalid(
                f"= {self.sensing.observer_bandwidth_hz:g} Hz is not below the Nyquist frequency {nyquist:g} Hz",
                key="sensing.observer_bandwidth_hz",
            )
        return self

    def to_dict(self) -> dict:
        """Plain nested dictionary (TOML/JSON-ready: tuples as lists) of every resolved value."""
        return self.model_dump(mode="json")

    def digest(self) -> str:
        """Short SHA-256 (12 hex digits) of the resolved configuration."""
        text = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(text).hexdigest()[:12]

    def updated(self, changes: dict, source: str = "Config.updated") -> Config:
        """This configuration with ``changes`` laid over it, validated again.

        Parameters
        ----------
        changes
            A nested dictionary naming only what changes, as a TOML file would, e.g.
            ``{"simulation": {"log_decimation": 1000}}``.
        source
            Where the changes came from, for error messages.

        Raises
        ------
        ConfigError
            If the result is not a valid configuration (naming the dotted key).
        """
        if not isinstance(changes, dict):
            raise ConfigError(f"{source}: the changes must be a table (dict), got {type(changes).__name__}")
        return config_from_dict(merge(self.to_dict(), changes), source)

    def to_toml(self) -> str:
        """Every resolved value as a TOML file that ``load_config`` reads back to this configuration.

        A header comment gives the digest and how to reproduce the report with it.
        """
        header = (
            f"# ospnn resolved configuration, digest {self.digest()}\n"
            "# Every value, defaults included; `ospnn report --config` this file to reproduce the report.\n\n"
        )
        return header + tomli_w.dumps(self.to_dict())


# ----------------------------------------------------------------------------- loading


SCENARIOS_DIR = Path(__file__).parent / "scenarios"


def scenario_names() -> list[str]:
    """Names of the shipped configurations (``ospnn/core/scenarios/<name>.toml``)."""
    return sorted(p.stem for p in SCENARIOS_DIR.glob("*.toml"))


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> Config:
    """Load a TOML file or a shipped scenario name such as ``realtime`` (``None``: the
    defaults), apply ``overrides`` (a nested dict), validate, return."""
    data: dict = {}
    source = "defaults"
    if path is not None:
        if isinstance(path, str) and path in scenario_names():
            path = SCENARIOS_DIR / f"{path}.toml"
        path = Path(path)
        source = str(path)
        data = _read_toml(path)
    if overrides:
        data = merge(data, overrides)
        source = f"{source} + overrides"
    return config_from_dict(data, source)


def with_scenario(config: Config, name: str) -> Config:
    """``config`` with a shipped scenario's values laid over it (e.g. the report's §4.2 runs
    use the user's configuration with ``realtime.toml`` on top)."""
    path = SCENARIOS_DIR / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"no shipped scenario named {name!r} (known: {', '.join(scenario_names())})")
    return config.updated(_read_toml(path), f"{path} over the configuration")


def config_from_dict(data: dict, source: str = "dict") -> Config:
    """Build and validate a :class:`Config` from a nested dictionary.

    Raises
    ------
    ConfigError
        Naming the first offending dotted key and ``source``.
    """
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise _config_error(exc, Config, source) from None


def _read_toml(path: Path) -> dict:
    try:
        return parse_toml(read_input(path))
    except FileNotFoundError as exc:
        raise ConfigError(f"configuration file not found: {path}") from exc
    except (OSError, UnicodeDecodeError, UnreadableInput) as exc:
        raise ConfigError(f"{path}: cannot read the configuration file: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc


# ----------------------------------------------------------------------------- dotted keys


def merge(base: Mapping, extra: Mapping) -> dict:
    """``base`` with ``extra`` laid over it, tables merged key by key (neither is changed)."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def nested(key: str, value) -> dict:
    """``{"a": {"b": value}}`` for the dotted key ``"a.b"``: a table naming one value."""
    out = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def flatten(tree: Mapping, prefix: str = "") -> dict[str, Any]:
    """Every value of a nested table by its dotted key, in order (``{"a.b": value, ...}``)."""
    out: dict[str, Any] = {}
    for name, value in tree.items():
        key = f"{prefix}{name}"
        if isinstance(value, Mapping):
            out.update(flatten(value, key + "."))
        else:
            out[key] = value
    return out


def value_at(tree: Mapping, key: str):
    """The value of a dotted key in a nested table (``KeyError`` when absent)."""
    value = tree
    for part in key.split("."):
        value = value[part]
    return value


# ----------------------------------------------------------------------------- pydantic errors -> ConfigError


_TYPE_MESSAGES = {
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "finite_number": "must be finite",
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be a string",
    "tuple_type": "must be a list",
    "list_type": "must be a list",
}


def _dotted(prefix: str, loc: tuple) -> str:
    key = prefix
    for part in loc:
        if isinstance(part, int):
            key += f"[{part}]"
        else:
            key = f"{key}.{part}" if key else str(part)
    return key


def _section_at(root: type[_Section], loc: tuple) -> type[_Section]:
    cls = root
    for name in loc:
        if typing.get_origin(cls) is dict:  # a table of sections by name (model.drives.<joint>)
            cls = typing.get_args(cls)[1]
            continue
        cls = cls.model_fields[name].annotation
    return cls


def _config_error(exc: ValidationError, root: type[_Section], source: str) -> ConfigError:
    """The first problem of a pydantic ``ValidationError`` as a :class:`ConfigError` whose
    message names ``source`` and the dotted key (``root._key`` + the error's location)."""
    err = exc.errors()[0]  # one problem at a time, the first in field order
    loc, kind, value = tuple(err["loc"]), err["type"], err.get("input")
    key = _dotted(root._key, loc)
    invalid = err.get("ctx", {}).get("error")
    if isinstance(invalid, _Invalid):
        text = invalid.message(key)
    elif kind == "extra_forbidden":
        known = ", ".join(sorted(_section_at(root, loc[:-1]).model_fields))
        text = f"unknown key '{key}' (known in '{_dotted(root._key, loc[:-1]) or '<top level>'}': {known})"
    elif kind in ("model_type", "model_attributes_type", "dict_type"):
        text = f"'{key or '<top level>'}' must be a table, got {type(value).__name__}"
    else:
        text = f"'{key}' {_TYPE_MESSAGES.get(kind, 'is invalid (' + err['msg'] + ')')}, got {value!r}"
    return ConfigError(f"{source}: {text}")
