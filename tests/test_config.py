"""The configuration: defaults, TOML loading and writing, and errors that name the key."""

from __future__ import annotations

import json
import math
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from ospnn.core.config import (
    ESTIMATORS,
    Config,
    ConfigError,
    ControllersConfig,
    NNConfig,
    SensingConfig,
    config_from_dict,
    load_config,
    with_scenario,
)
from ospnn.core.errors import OspnnError

# Digests of the resolved defaults and shipped scenarios. They were those of the dataclass
# implementation (fe9aee5baecb, aa90fc372d71, 7978914d9f2d) until issue 10 added the
# [plant.payload] and [model_error] sections (defaults: no payload, exact model), which every
# resolved configuration now lists; the values of the older sections did not change.
# Issue 13 added model.locked_joints (default: none) and model.task (default: "pose") to every
# resolved configuration: 1c92ee30edb8, 7102e1c8d270, 5e0e95622fe5 before, same values otherwise.
# Issue 13 then added [controllers.posture] (the null-space posture term of redundant arms; unused
# for 6 joints): ca385a7b0c92, 4d26cf37fa0e, 01212b82a7b0 before, same values otherwise.
# Issue 12 added controllers.pdg.ki (default 0: PD + gravity) and controllers.nn.friction_input,
# whose default follows the paper, z_f = [1, q, q̇] (before: [1, q̇]; a changed value, so the NN's
# figures changed too): 8bc8003b26e6, cd8d71947a92, 41ecd9f4ae7d before (the last as
# realtime-observer, renamed realtime-observer-retuned).
# Issue 24 added model.drives (default: none), simulation.auto_substeps (default: on; the PUMA's
# plant needs no more than its 2 substeps, so its runs are unchanged) and [controllers.design]
# (default "auto": the PUMA keeps its configured gains): 108b4cce5a26, d66661f9cb55,
# d8f1939c5c98 before, same values otherwise.
DIGESTS = {None: "66420e7d0db8", "realtime": "38d281f7afed", "realtime-observer-retuned": "e001f8f20edf"}


def test_defaults_round_trip():
    cfg = Config()
    assert config_from_dict(cfg.to_dict()) == cfg
    assert len(cfg.digest()) == 12


@pytest.mark.parametrize("name", list(DIGESTS))
def test_digests_unchanged(name):
    assert load_config(name).digest() == DIGESTS[name]


def test_toml_overrides_only_what_it_names(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[friction]\nstiction_ratio = 0.25\n")
    cfg = load_config(path)
    assert cfg.friction.stiction_ratio == 0.25
    assert cfg.friction.stribeck_velocity == Config().friction.stribeck_velocity


@pytest.mark.parametrize(
    "data, match",
    [
        ({"friction": {"stiction": 1.0}}, r"unknown key 'friction.stiction'"),
        ({"frction": {}}, r"unknown key 'frction'"),
        ({"friction": {"stribeck_velocity": "slow"}}, r"'friction.stribeck_velocity' must be a number"),
        ({"friction": {"stribeck_velocity": 0.0}}, r"'friction.stribeck_velocity' must be positive"),
        ({"friction": {"enabled": 1}}, r"'friction.enabled' must be true or false"),
        ({"model": {"max_jacobian_condition": 0.5}}, r"'model.max_jacobian_condition' must be at least"),
        ({"model": 3}, r"'model' must be a table"),
    ],
)
def test_errors_name_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        config_from_dict(data, "test.toml")


@pytest.mark.parametrize(
    "data, message",
    [
        ({"controllers": {"nn": {"kappa": -1.0}}}, "realtime.toml: 'controllers.nn.kappa' must be positive, got -1.0"),
        ({"controllers": {"nn": {"F": [1.0, 2.0, -3.0, 4.0]}}},
         "realtime.toml: 'controllers.nn.F' must be non-negative, got -3.0 at 'controllers.nn.F[2]'"),
        ({"controllers": {"nn": {"F": [1.0, 2.0, "x", 4.0]}}},
         "realtime.toml: 'controllers.nn.F[2]' must be a number, got 'x'"),
        ({"controllers": {"nn": {"hidden": [10, 10, 10]}}},
         "realtime.toml: 'controllers.nn.hidden' needs 4 values (M, B, g, f), got [10, 10, 10]"),
        ({"controllers": {"pdg": {"gain": 1}}},
         "realtime.toml: unknown key 'controllers.pdg.gain' (known in 'controllers.pdg': ki, kp, kv)"),
        ({"controllers": {"nn": []}}, "realtime.toml: 'controllers.nn' must be a table, got list"),
        (["not", "a", "table"], "realtime.toml: '<top level>' must be a table, got list"),
        ({"simulation": {"substeps": 2.0}}, "realtime.toml: 'simulation.substeps' must be an integer, got 2.0"),
        ({"simulation": {"torque_limit": {1.0}}}, "realtime.toml: 'simulation.torque_limit' must be a list, got {1.0}"),
        ({"sensing": {"lpf_order": 9}}, "realtime.toml: 'sensing.lpf_order' must be at most 8, got 9"),
        ({"trajectory": {"radius": math.inf}}, "realtime.toml: 'trajectory.radius' must be finite, got inf"),
        ({"sensing": {"observer_bandwidth_hz": 120.0}, "simulation": {"control_rate": 200.0}},
         "realtime.toml: 'sensing.observer_bandwidth_hz' = 120 Hz is not below the Nyquist frequency 100 Hz"),
    ],
)
def test_error_messages_exactly(data, message):
    """Nested tables give one message (not one wrapped per level) naming source and dotted key."""
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, "realtime.toml")
    assert str(info.value) == message
    assert info.value.__cause__ is None and info.value.__suppress_context__  # no pydantic traceback
    assert isinstance(info.value, OspnnError) and isinstance(info.value, ValueError)


def test_direct_construction_is_validated_too():
    with pytest.raises(ConfigError, match=r"^NNConfig\(\.\.\.\): 'controllers.nn.kappa' must be positive, got -1.0$"):
        NNConfig(kappa=-1)
    with pytest.raises(ConfigError, match=r"^ControllersConfig\(\.\.\.\): 'controllers.nn.seed' must be an integer"):
        ControllersConfig(nn={"seed": True})
    with pytest.raises(ConfigError, match=r"'sensing.lpf_cutoff_hz' = 900 Hz is not below the Nyquist"):
        Config(sensing=SensingConfig(lpf_cutoff_hz=900.0))


def test_ints_for_numbers_and_lists_for_tuples():
    cfg = config_from_dict({"trajectory": {"duration": 15}, "controllers": {"nn": {"F": [100, 100, 2000, 1000]}}})
    assert type(cfg.trajectory.duration) is float and cfg.controllers.nn.F == (100.0, 100.0, 2000.0, 1000.0)
    assert cfg.digest() == Config().digest()  # the spelling of a value does not change the digest
    assert isinstance(cfg.to_dict()["controllers"]["nn"]["F"], list)


def test_frozen_and_updated():
    cfg = Config()
    with pytest.raises(AttributeError, match="frozen"):
        cfg.simulation.log_decimation = 1  # type: ignore[misc]
    fast = cfg.updated({"simulation": {"log_decimation": 1000}, "sensing": {"estimator": "kalman"}})
    assert fast.simulation.log_decimation == 1000 and fast.sensing.estimator == "kalman"
    assert fast.simulation.control_rate == cfg.simulation.control_rate and fast.controllers == cfg.controllers
    assert cfg.simulation.log_decimation == 10  # the original is untouched
    with pytest.raises(ConfigError, match=r"^Config.updated: 'simulation.log_decimation' must be positive, got 0$"):
        cfg.updated({"simulation": {"log_decimation": 0}})
    with pytest.raises(ConfigError, match="unknown key 'simulation.log_every'"):
        cfg.updated({"simulation": {"log_every": 3}})


def test_with_scenario_keeps_the_base():
    base = config_from_dict({"trajectory": {"radius": 0.08}, "simulation": {"log_decimation": 5}})
    rt = with_scenario(base, "realtime-observer-retuned")
    assert rt.trajectory.radius == 0.08 and rt.simulation.log_decimation == 5
    assert rt.sensing == load_config("realtime-observer-retuned").sensing


def test_every_field_is_documented():
    """Field docs (attribute docstrings) reach the pydantic schema, so tools can show them."""

    def walk(cls, prefix):
        for name, info in cls.model_fields.items():
            assert info.description, f"{prefix}{name} has no description"
            if isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel):
                walk(info.annotation, f"{prefix}{name}.")

    walk(Config, "")
    assert "(m)" in Config.model_fields["trajectory"].annotation.model_fields["radius"].description


def test_to_toml_header_and_reload(tmp_path):
    cfg = load_config("realtime")
    text = cfg.to_toml()
    assert text.startswith(f"# ospnn resolved configuration, digest {cfg.digest()}\n")
    assert "`ospnn report --config` this file to reproduce the report" in text
    assert tomllib.loads(text) == cfg.to_dict()
    path = tmp_path / "resolved.toml"
    path.write_text(text)
    assert load_config(path) == cfg


def test_bad_toml_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[friction\n")
    with pytest.raises(ConfigError, match="broken.toml: not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="cannot read the configuration file"):
        load_config(tmp_path)  # a folder


# ----------------------------------------------------------------------------- properties
#
# The specification below is written from the documented ranges, independently of the
# implementation: kind, range ("pos" > 0, "nonneg" >= 0, ("min", m), None: any), and for
# lists the required length (None: any; "or-empty": that length or none).

SPEC: dict[str, tuple] = {
    "model.robot": ("str", None),
    "model.frame": ("str", None),
    "model.max_jacobian_condition": ("float", ("min", 1.0)),
    "model.task": ("str", ("pose", "position")),
    # model.locked_joints is a table of joint names (default empty: no leaf); tests/test_robots.py
    # model.drives too (tables per joint name); tests/test_stiffness.py
    "friction.enabled": ("bool",),
    "friction.stiction_ratio": ("float", "nonneg"),
    "friction.stribeck_velocity": ("float", "pos"),
    "friction.sign_smoothing_velocity": ("float", "nonneg"),
    "trajectory.radius": ("float", "pos"),
    "trajectory.period": ("float", "pos"),
    "trajectory.plane": ("str", ("xy", "yz", "xz")),
    "trajectory.ramp_time": ("float", "nonneg"),
    "trajectory.centre_configuration": ("floats", None, None),
    "trajectory.duration": ("float", "pos"),
    "trajectory.nn_duration": ("float", "pos"),
    "trajectory.samples_checked": ("int", ("min", 8)),
    "controllers.id.kp": ("floats", "pos", 6),
    "controllers.id.kv": ("floats", "pos", 6),
    "controllers.pdg.kp": ("floats", "pos", 6),
    "controllers.pdg.kv": ("floats", "pos", 6),
    "controllers.pdg.ki": ("floats", "nonneg", 6),  # 0: PD + gravity; > 0: PID + gravity
    "controllers.nn.kv": ("floats", "pos", 6),
    "controllers.nn.lam": ("floats", "pos", 6),
    "controllers.nn.lam_i": ("floats", "pos", 6),
    "controllers.nn.hidden": ("ints", "pos", 4),
    "controllers.nn.F": ("floats", "nonneg", 4),  # 0 freezes a layer (the ablation study)
    "controllers.nn.G": ("floats", "nonneg", 4),
    "controllers.nn.kappa": ("float", "pos"),
    "controllers.nn.v_init": ("float", "pos"),
    "controllers.nn.seed": ("int", None),
    "controllers.nn.friction_input": ("str", ("position-velocity", "velocity")),
    "controllers.posture.k0": ("scale", "nonneg"),  # a number >= 0, or a non-empty list of them
    "controllers.posture.d0": ("scale", "nonneg"),
    "controllers.posture.q_rest": ("floats", None, None),
    "controllers.design.gains": ("str", ("auto", "model", "configured")),
    "controllers.design.position_bandwidth": ("float", "pos"),
    "controllers.design.orientation_bandwidth": ("float", "pos"),
    "controllers.design.posture_bandwidth": ("float", "pos"),
    "controllers.design.damping_ratio": ("float", "pos"),
    "simulation.control_rate": ("float", "pos"),
    "simulation.substeps": ("int", "pos"),
    "simulation.auto_substeps": ("bool",),
    "simulation.log_decimation": ("int", "pos"),
    "simulation.torque_limit": ("floats", "pos", None),  # one per joint, checked against the robot at run time
    "simulation.blowup_torque": ("float", "pos"),
    "simulation.joint_limit_margin": ("float", "nonneg"),
    "simulation.stop_at_joint_limits": ("bool",),
    "sensing.estimator": ("str", ESTIMATORS),
    "sensing.quantise": ("bool",),
    "sensing.encoder_counts": ("float", "pos"),
    "sensing.resolution": ("floats", "pos", (6, "or-empty")),
    "sensing.delay_samples": ("int", "nonneg"),
    "sensing.noise_std": ("float", "nonneg"),
    "sensing.noise_seed": ("int", None),
    "sensing.lpf_order": ("int", ("range", 1, 8)),
    "sensing.lpf_cutoff_hz": ("float", "nyquist"),
    "sensing.kalman_jerk_std": ("float", "pos"),
    "sensing.observer_bandwidth_hz": ("float", "nyquist"),
    "sensing.observer_poles": ("floats", "unit", (3, "or-empty")),
    "plant.payload.mass": ("float", "nonneg"),
    "plant.payload.com": ("floats", None, 3),
    "plant.payload.inertia": ("floats", "inertia", 6),  # positive semi-definite, triangle inequality
    "model_error.mass_scale": ("scale", "pos"),  # a positive number, or a non-empty list of them
    "model_error.first_moment_scale": ("scale", "pos"),
    "model_error.inertia_scale": ("scale", "pos"),
    "model_error.relative_std": ("float", "nonneg"),
    "model_error.seed": ("int", "nonneg"),
}

INT64 = (-(2**63), 2**63 - 1)  # TOML integers are 64-bit


def test_spec_covers_every_field():
    def leaves(d, prefix=""):
        for k, v in d.items():
            yield from leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]

    assert sorted(leaves(Config().to_dict())) == sorted(SPEC)


def _float(rng, nyquist: float) -> st.SearchStrategy:
    """Valid values of a number field; ints too, since ints are accepted for numbers."""
    if rng is None:
        return st.floats(allow_nan=False, allow_infinity=False) | st.integers(*INT64)
    if rng == "pos":
        return st.floats(min_value=0.0, max_value=1e300, exclude_min=True) | st.integers(1, 10**9)
    if rng == "nonneg":
        return st.floats(min_value=0.0, max_value=1e300) | st.integers(0, 10**9)
    if rng == "nyquist":
        return st.floats(min_value=0.0, max_value=nyquist, exclude_min=True, exclude_max=True)
    if rng == "unit":
        return st.floats(min_value=-1.0, max_value=1.0, exclude_min=True, exclude_max=True)
    assert rng[0] == "min"
    return st.floats(min_value=rng[1], max_value=1e300)


def _int(rng) -> st.SearchStrategy:
    if rng is None:
        return st.integers(*INT64)
    if rng == "pos":
        return st.integers(1, 10**9)
    if rng == "nonneg":
        return st.integers(0, 10**9)
    if rng[0] == "range":
        return st.integers(rng[1], rng[2])
    return st.integers(rng[1], 10**9)


@st.composite
def _inertias(draw) -> list[float]:
    """(ixx, ixy, ixz, iyy, iyz, izz) of a rigid body: principal moments a, b and c in
    [|a - b|, a + b] (strictly inside, clear of rounding), in random axes."""
    a, b = draw(st.floats(0.0, 10.0)), draw(st.floats(0.0, 10.0))
    lo, hi = abs(a - b), a + b
    c = lo + (hi - lo) * draw(st.floats(1e-3, 1 - 1e-3))
    angles = [draw(st.floats(-math.pi, math.pi)) for _ in range(3)]
    R = _rotation(*angles)
    I = [[sum(R[i][k] * (a, b, c)[k] * R[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
    return [I[0][0], (I[0][1] + I[1][0]) / 2, (I[0][2] + I[2][0]) / 2, I[1][1], (I[1][2] + I[2][1]) / 2, I[2][2]]


@st.composite
def _non_rigid_inertias(draw) -> list[float]:
    """An inertia no rigid body has: a negative principal moment, or a + b < c."""
    a, b = draw(st.floats(1e-3, 10.0)), draw(st.floats(1e-3, 10.0))
    if draw(st.booleans()):
        moments = (a, b, -draw(st.floats(1e-3, 10.0)))
    else:
        moments = (a, b, (a + b) * draw(st.floats(1.01, 10.0)))
    return [moments[0], 0.0, 0.0, moments[1], 0.0, moments[2]]


def _rotation(x: float, y: float, z: float) -> list[list[float]]:
    """Rz(z) Ry(y) Rx(x), by hand (this file stays free of the model's libraries)."""
    cx, sx, cy, sy, cz, sz = math.cos(x), math.sin(x), math.cos(y), math.sin(y), math.cos(z), math.sin(z)
    return [[cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
            [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
            [-sy, cy * sx, cy * cx]]


def _valid_value(spec: tuple, nyquist: float) -> st.SearchStrategy:
    kind = spec[0]
    if kind == "scale":
        item = _float("pos", nyquist)
        return item | st.lists(item, min_size=1, max_size=8)
    if spec[1:2] == ("inertia",):
        return _inertias()
    if kind == "bool":
        return st.booleans()
    if kind == "str":
        return st.sampled_from(spec[1]) if spec[1] else st.text(max_size=12)
    if kind == "float":
        return _float(spec[1], nyquist)
    if kind == "int":
        return _int(spec[1])
    item = _float(spec[1], nyquist) if kind == "floats" else _int(spec[1])
    length = spec[2]
    if length is None:
        return st.lists(item, max_size=8)
    if isinstance(length, tuple):
        return st.just([]) | st.lists(item, min_size=length[0], max_size=length[0])
    return st.lists(item, min_size=length, max_size=length)


def _nest(flat: dict) -> dict:
    out: dict = {}
    for key, value in flat.items():
        *tables, name = key.split(".")
        node = out
        for t in tables:
            node = node.setdefault(t, {})
        node[name] = value
    return out


@st.composite
def valid_configs(draw) -> dict:
    """A nested dict naming a random subset of the fields, each within its valid range."""
    keys = draw(st.lists(st.sampled_from(sorted(SPEC)), unique=True, max_size=len(SPEC)))
    rate = 1000.0
    if "simulation.control_rate" in keys:  # then the filter and observer must fit below its Nyquist frequency
        rate = draw(st.floats(1e-3, 1e9) | st.integers(1, 10**9))
        keys += [k for k in ("sensing.lpf_cutoff_hz", "sensing.observer_bandwidth_hz") if k not in keys]
    flat = {k: rate if k == "simulation.control_rate" else draw(_valid_value(SPEC[k], float(rate) / 2)) for k in keys}
    return _nest(flat)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=valid_configs())
def test_valid_configuration_toml_round_trip(data, tmp_path):
    """config -> TOML (tomli-w) -> load_config(file) is the identity, for any valid config."""
    cfg = config_from_dict(data)
    plain = cfg.to_dict()
    for key in SPEC:  # every value named is taken as given (an int for a number as its float)
        node_in, node_out = data, plain
        *tables, name = key.split(".")
        for t in tables:
            node_in, node_out = node_in.get(t, {}), node_out[t]
        if name in node_in:
            given_value, kind = node_in[name], SPEC[key][0]
            if kind == "float" or (kind == "scale" and not isinstance(given_value, list)):
                given_value = float(given_value)
            elif kind in ("floats", "scale"):
                given_value = [float(v) for v in given_value]
            assert node_out[name] == given_value
            assert json.dumps(node_out[name]) == json.dumps(given_value)  # types too: 1.0 is not 1
    path = tmp_path / "resolved.toml"
    path.write_text(cfg.to_toml(), encoding="utf-8")
    loaded = load_config(path)
    assert loaded.to_dict() == plain
    assert json.dumps(loaded.to_dict(), sort_keys=True) == json.dumps(plain, sort_keys=True)
    assert loaded.digest() == cfg.digest() and loaded == cfg


_WRONG_TYPE = {
    "float": st.text(max_size=5) | st.booleans() | st.lists(st.integers(), max_size=2),
    "int": st.floats(allow_nan=False) | st.booleans() | st.text(max_size=5),
    "bool": st.integers() | st.floats(allow_nan=False) | st.sampled_from(["true", "yes", ""]),
    "str": st.integers() | st.floats(allow_nan=False) | st.booleans() | st.lists(st.text(), max_size=2),
    "floats": st.integers() | st.floats(allow_nan=False) | st.text(max_size=5) | st.booleans(),
}
_WRONG_TYPE["ints"] = _WRONG_TYPE["floats"]
_WRONG_TYPE["scale"] = st.text(max_size=5) | st.booleans() | st.dictionaries(st.text(max_size=2), st.integers(),
                                                                             min_size=1, max_size=1)


def _out_of_range(rng, integer: bool) -> st.SearchStrategy | None:
    if rng is None:
        return None
    if rng == "pos":
        return st.integers(-10**9, 0) if integer else st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)
    if rng == "nonneg":
        return st.integers(-10**9, -1) if integer else st.floats(max_value=-1e-300, allow_nan=False, allow_infinity=False)
    if rng == "nyquist":  # at or above the default 500 Hz Nyquist frequency, or not positive
        return st.floats(min_value=500.0, max_value=1e300) | st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)
    if rng == "unit":
        return st.floats(min_value=1.0, max_value=1e300) | st.floats(max_value=-1.0, min_value=-1e300)
    if rng[0] == "range":
        return st.integers(-10**9, rng[1] - 1) | st.integers(rng[2] + 1, 10**9)
    if isinstance(rng[1], str):  # a choice of strings
        return st.text(max_size=8).filter(lambda s: s not in rng)
    return st.integers(-10**9, rng[1] - 1) if integer else st.floats(max_value=rng[1], exclude_max=True, allow_nan=False,
                                                                    allow_infinity=False)


@st.composite
def invalid_cases(draw) -> tuple[dict, list[str]]:
    """(nested dict with exactly one bad value, the dotted keys its error message must name)."""
    key = draw(st.sampled_from(sorted(SPEC)))
    spec = SPEC[key]
    kind = spec[0]
    section, _, name = key.rpartition(".")
    cases = ["wrong type", "unknown key", "not a table"]
    if kind in ("float", "floats", "scale"):
        cases.append("non-finite")
    if kind == "scale":
        cases += ["out of range", "bad item", "item out of range"]
    if kind in ("float", "int") and _out_of_range(spec[1], kind == "int") is not None:
        cases.append("out of range")
    if kind == "str" and spec[1]:
        cases.append("out of range")
    if kind in ("floats", "ints"):
        cases += ["bad item"] + (["item out of range"] if spec[1] else []) + (["wrong length"] if spec[2] else [])
    case = draw(st.sampled_from(cases))
    if case == "unknown key":
        known = {k.rpartition(".")[2] for k in SPEC if k.rpartition(".")[0] == section}
        extra = draw(st.from_regex(r"[a-z_]{1,12}", fullmatch=True).filter(lambda s: s not in known))
        return _nest({f"{section}.{extra}": 1.0}), [f"unknown key '{section}.{extra}'"]
    if case == "not a table":
        bad = draw(st.integers() | st.text(max_size=4) | st.lists(st.integers(), max_size=2))
        return _nest({section: bad}), [f"'{section}' must be a table"]
    if case == "wrong type":
        return _nest({key: draw(_WRONG_TYPE[kind])}), [f"'{key}'"]
    if case == "non-finite":
        bad = draw(st.sampled_from([math.inf, -math.inf, math.nan]))
        if kind == "scale":
            return _nest({key: bad}), [f"'{key}' must be finite"]
        if kind == "float":
            return _nest({key: bad}), [f"'{key}' must be finite"]
        return _nest({key: [bad] * _length(spec[2])}), [f"'{key}[0]' must be finite"]
    if case == "out of range":
        if kind == "str":
            return _nest({key: draw(_out_of_range(spec[1], False))}), [f"'{key}' must be one of"]
        return _nest({key: draw(_out_of_range(spec[1], kind == "int"))}), [f"'{key}'"]
    if kind == "scale":
        n = draw(st.integers(1, 8))
        good = [draw(_float(spec[1], 500.0)) for _ in range(n)]
    elif spec[1] == "inertia":
        n = 6
        if case == "item out of range":  # a whole inertia no rigid body has
            return _nest({key: draw(_non_rigid_inertias())}), [f"'{key}'"]
        good = draw(_inertias())
    else:
        n = _length(spec[2])
        good = [draw(_valid_value(("float" if kind == "floats" else "int", spec[1]), 500.0)) for _ in range(n)]
    if case == "wrong length":
        wrong = draw(st.integers(1, 9).filter(lambda m: m != n))
        return _nest({key: (good * 9)[:wrong] if good else [1.0] * wrong}), [f"'{key}' needs {n} values"]
    i = draw(st.integers(0, max(n - 1, 0)))
    items = good or [0.5]
    if case == "bad item":
        bad = draw(st.text(max_size=4) | st.booleans() | (st.floats(allow_nan=False) if kind == "ints" else st.nothing()))
        return _nest({key: items[:i] + [bad] + items[i + 1:]}), [f"'{key}[{i}]'"]
    bad = draw(_out_of_range(spec[1], kind == "ints") | (st.sampled_from([math.inf, math.nan]) if kind == "scale"
                                                         else st.nothing()))
    return _nest({key: items[:i] + [bad] + items[i + 1:]}), [f"'{key}'", f"'{key}[{i}]'"]


def _length(length) -> int:
    if length is None:
        return 1
    return length[0] if isinstance(length, tuple) else length


@settings(max_examples=300, deadline=None)
@given(case=invalid_cases())
def test_invalid_values_name_the_key(case):
    data, names = case
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, "prop.toml")
    message = str(info.value)
    assert message.startswith("prop.toml: ")
    for name in names:
        assert name in message
    assert "pydantic" not in message and "Value error" not in message
    assert info.value.__cause__ is None and info.value.__suppress_context__
