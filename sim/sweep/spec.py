"""A sweep spec: the validated description of a family of runs (TOML in, :class:`SweepSpec` out).

The TOML (see :mod:`ospnn.sim.sweep` for a whole example)::

    name = "kappa"                       # optional; default: the file's stem
    base = "realtime"                    # a file (relative to the spec), a shipped scenario,
                                         # or an inline table [base.<section>]; default: defaults
    controllers = ["pdg", "nn"]
    samples = 20                         # joint draws of the random axes (needed with them)
    seed = 1                             # their seed (default 0)

    [[axis]]                             # grid: values = [...] or count = N (start = 0)
    key = "controllers.nn.kappa"         # random: distribution = "uniform" | "loguniform" (low,
    values = [0.01, 0.03, 0.1]           # high) | "normal" (mean, std)

    [variants.matched]                   # named variants: a grid axis "variant" (the first)
    only = ["pdg"]                       # optional: some controllers only; scenario = "<name>"
    [variants.matched.controllers.pdg]   # lays a shipped scenario under the overlay
    kp = [15000.0, 15000.0, 15000.0, 250.0, 250.0, 250.0]

Validation is pydantic's, like the configuration's (:mod:`ospnn.core.config`): the top-level
table, each ``[[axis]]`` and each variant are frozen models whose fields refuse unknown keys
(with near matches), wrong types and out-of-range values; a value of a configuration key is
checked on the spec's base configuration (the ``base`` of the validation context). Every problem
is a :class:`SweepSpecError` of one line naming the spec (its file), the axis (``axis 2
('controllers.nn.kappa')``) or variant, and the key. The building blocks (:class:`SpecModel`,
:func:`check_config_key`, :func:`controllers_value`, :func:`base_config`) serve the tuning
spec too.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator

from ospnn.core.cache import content_key
from ospnn.core.files import UnreadableInput, parse_toml, read_input
from ospnn.core.config import (
    DESIGNED_KEYS, SCENARIOS_DIR, Config, ConfigError, config_from_dict, flatten, load_config, merge, nested,
    scenario_names, value_at,
)
from ospnn.core.limits import MAX_SWEEP_RUNS, PLAN_BYTES_PER_RUN, byte_size, memory_budget
from ospnn.sim.sweep.errors import SweepSizeError, SweepSpecError
from ospnn.symbolic.problem import CONTROLLERS

SPECS_DIR = Path(__file__).parent.parent / "specs"
"""The shipped specs (``ospnn sweep <name>`` runs ``sim/specs/<name>.toml``; the studies are among them)."""

STRUCTURAL_KEYS: Mapping[str, str] = {
    "model.robot": "the robot's kinematic structure",
    "model.frame": "the end-effector frame",
    "sensing.estimator": "the velocity estimator kind",
    "sensing.lpf_order": "the Butterworth order of diff-lpf",
    "controllers.nn.hidden": "the NN's hidden sizes",
    "controllers.nn.friction_input": "the friction network's input",
    "friction.enabled": "the friction model on or off",
}
"""Keys whose every value is another generated loop (:class:`ospnn.codegen.layout.LoopStructure` and
the robot); allowed only as grid axes. tests/test_sweep.py checks this list against LoopStructure."""

ZERO_STRUCTURAL_KEYS: Mapping[str, str] = {
    "friction.sign_smoothing_velocity": "0 is the exact sign, a positive value tanh",
    "trajectory.ramp_time": "0 leaves the ramp out",
}
"""Keys whose value changes the structure only between zero and non-zero: a grid axis over
them is fine, a distribution must exclude 0 (uniform with low > 0, or loguniform)."""

DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std")}
"""Random-axis distributions and the numbers each needs."""

DRAW_CHUNK = 65536
"""Draws made at a time per random axis (:meth:`SweepSpec.points`)."""

VARIANT = "variant"
"""The axis (and database column) of a spec's named variants."""


def _kind(value) -> str:
    if isinstance(value, bool):
        return "flag"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "real"
    if isinstance(value, str):
        return "text"
    return "list"


CONFIG_KEYS: Mapping[str, str] = {key: _kind(v) for key, v in flatten(Config().to_dict()).items()}
"""Every value of the configuration by dotted key, with its kind: ``real``, ``integer``,
``flag``, ``text`` or ``list`` (a list of numbers)."""


# ----------------------------------------------------------------------------- validation machinery


class Problem(ValueError):
    """What a validator found, as text after the place (``<source>: <place>: <text>``);
    ``absolute`` when the text is already a whole message (a configuration error names its own
    source)."""

    def __init__(self, text: str, *, absolute: bool = False):
        super().__init__(text)
        self.text, self.absolute = text, absolute


def near(name: str, known: Sequence[str], n: int = 1) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``known`` (empty when none is close)."""
    matches = difflib.get_close_matches(str(name), list(known), n=n)
    return f"; did you mean {' or '.join(repr(m) for m in matches)}?" if matches else ""


class SpecModel(BaseModel):
    """A table of a spec: frozen, unknown keys refused with the nearest known one.

    Validate with :meth:`parse`, which turns pydantic's first problem into one
    :class:`SweepSpecError` line ``<where>: <problem>``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    @classmethod
    def parse(cls, data: Any, where: str, **context):
        """Validate ``data`` (a TOML table) with ``context`` (``base``, ...); ``where`` names it."""
        if not isinstance(data, Mapping):
            raise SweepSpecError(f"{where} must be a table, got {data!r}")
        known = list(cls.model_fields)
        for name in data:  # unknown keys first, as a reader looks for them
            if name not in known:
                raise SweepSpecError(f"{where}: unknown key '{name}'{near(name, known)} (known: {', '.join(known)})")
        try:
            return cls.model_validate(dict(data), context={"where": where, **context})
        except ValidationError as exc:
            raise _spec_error(exc, where) from None


def _spec_error(exc: ValidationError, where: str) -> SweepSpecError:
    err = exc.errors()[0]
    problem = err.get("ctx", {}).get("error")
    if isinstance(problem, Problem):
        return SweepSpecError(problem.text if problem.absolute else f"{where}: {problem.text}")
    key = ".".join(str(p) for p in err["loc"])
    return SweepSpecError(f"{where}: '{key}' {err['msg']}, got {err.get('input')!r}")


def integer(value, name: str, minimum: int) -> int:
    """An integer of at least ``minimum`` (a bool is not one)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise Problem(f"'{name}' must be an integer, got {value!r}")
    if value < minimum:
        raise Problem(f"'{name}' must be at least {minimum}, got {value!r}")
    return value


def number(value, name: str) -> float:
    """A finite real number (an integer is taken, a bool is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Problem(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise Problem(f"{name} is not finite: {value!r}")
    return float(value)


def check_config_key(key) -> str:
    """The kind (:data:`CONFIG_KEYS`) of a dotted configuration key; refused with near matches."""
    if not isinstance(key, str):
        raise Problem(f"needs key = \"<dotted configuration key>\", got {key!r}")
    if key in CONFIG_KEYS:
        return CONFIG_KEYS[key]
    below = sorted(k[len(key) + 1:] for k in CONFIG_KEYS if k.startswith(key + "."))
    if below:
        raise Problem(f"'{key}' is a section, not a value (its keys: {', '.join(below)})")
    matches = difflib.get_close_matches(key, list(CONFIG_KEYS), n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(k) for k in matches)}?" if matches else \
        " (keys are dotted as in a configuration file, e.g. 'controllers.nn.kappa')"
    raise Problem(f"unknown configuration key '{key}'{hint}")


def controllers_value(value) -> tuple[str, ...]:
    """The ``controllers`` of a spec: a name or a list of distinct ones of :data:`CONTROLLERS`."""
    if value is None or value == []:
        raise Problem(f"no controllers: give controllers = [...] (any of {', '.join(CONTROLLERS)})")
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list):
        raise Problem(f"'controllers' must be a list of names, got {value!r}")
    for c in value:
        if c not in CONTROLLERS:
            raise Problem(f"unknown controller {c!r}{near(c, CONTROLLERS)} (known: {', '.join(CONTROLLERS)})")
    if len(set(value)) != len(value):
        raise Problem(f"'controllers' repeats a name: {value!r}")
    return tuple(value)


def base_config(value, folder: Path | None, source: str) -> Config:
    """The configuration a spec (``source``) starts from: None (the defaults), an inline table, a
    file beside the spec or a shipped scenario name."""
    if value is None:
        return Config()
    try:
        if isinstance(value, Mapping):
            return config_from_dict(dict(value), f"{source} [base]")
        if isinstance(value, str):
            candidate = (folder / value) if folder is not None else Path(value)
            if candidate.is_file():
                return load_config(candidate)
            if value in scenario_names():
                return load_config(value)
            raise Problem(f"base = {value!r} is neither a file (beside the spec: {candidate}) "
                          f"nor a shipped scenario ({', '.join(scenario_names())})")
    except ConfigError as exc:
        raise Problem(f"base configuration: {exc}") from None
    raise Problem(f"base must be a file name, a scenario name or a table, got {value!r}")


def _finite(value, where: str) -> None:
    if isinstance(value, (bool, str)):
        return
    if isinstance(value, (list, tuple)):
        for v in value:
            _finite(v, where)
    elif isinstance(value, (int, float)) and not math.isfinite(value):
        raise Problem(f"{where}: value {value!r} is not finite", absolute=True)


def resolved_value(base: Config, key: str, value, where: str):
    """``value`` of ``key`` as the configuration holds it once laid over ``base`` (validated there)."""
    _finite(value, where)
    try:
        config = base.updated(nested(key, value), f"{where} value {value!r}")
    except ConfigError as exc:
        raise Problem(str(exc), absolute=True) from None
    return value_at(config.to_dict(), key)


# ----------------------------------------------------------------------------- axes and variants


@dataclass(frozen=True)
class GridAxis:
    """A grid axis: every value, combined with every value of the other grid axes."""

    key: str
    """Dotted configuration key (e.g. ``controllers.nn.kappa``)."""
    values: tuple
    """Its values, resolved as the configuration holds them (floats for real keys)."""
    kind: str
    """The key's kind (:data:`CONFIG_KEYS`)."""

    @property
    def structural(self) -> bool:
        return self.key in STRUCTURAL_KEYS or self.key in ZERO_STRUCTURAL_KEYS


@dataclass(frozen=True)
class CountAxis(GridAxis):
    """An integer grid axis given by its size: ``start, start + 1, ..., start + count - 1``
    (a study's seeds); :meth:`SweepSpec.resized` changes ``count``."""

    start: int = 0

    def resized(self, count: int) -> CountAxis:
        return CountAxis(self.key, tuple(range(self.start, self.start + count)), self.kind, self.start)


@dataclass(frozen=True)
class RandomAxis:
    """A random axis: ``samples`` draws, joint with the other random axes."""

    key: str
    distribution: str
    """``uniform`` or ``loguniform`` (``a`` = low, ``b`` = high) or ``normal`` (``a`` = mean, ``b`` = std)."""
    a: float
    b: float
    kind: str = "real"

    def draw(self, rng: np.random.Generator, samples: int) -> np.ndarray:
        """``samples`` values, shape (samples,)."""
        if self.distribution == "uniform":
            return rng.uniform(self.a, self.b, samples)
        if self.distribution == "loguniform":
            return np.exp(rng.uniform(math.log(self.a), math.log(self.b), samples))
        return rng.normal(self.a, self.b, samples)


@dataclass(frozen=True)
class Variant:
    """A named configuration overlay of a spec (one value of the ``variant`` axis)."""

    name: str
    changes: Mapping
    """The nested overlay, as a TOML table gives it (validated on the base)."""
    controllers: tuple[str, ...]
    """The controllers run under this variant (the spec's, or its ``only``)."""


class AxisTable(SpecModel):
    """One ``[[axis]]``: ``key`` and either ``values``, ``count`` (and ``start``), or a distribution."""

    key: Any = None
    values: Any = None
    count: Any = None
    start: Any = None
    distribution: Any = None
    low: Any = None
    high: Any = None
    mean: Any = None
    std: Any = None

    @field_validator("key")
    @classmethod
    def _key(cls, value):
        check_config_key(value)
        return value

    def build(self, where: str, base: Config) -> GridAxis | RandomAxis:
        """The axis, its values checked on ``base``; ``where`` names the axis (``<spec>: axis <i>``)."""
        kind = CONFIG_KEYS[self.key]
        key = self.key
        where = f"{where} ('{key}')"
        if key in DESIGNED_KEYS and base.controllers.designed(base.model.robot):
            raise SweepSpecError(f"{where}: {designed_gain_problem(key, base)}")
        given = self.model_fields_set
        has_values, has_dist = "values" in given, "distribution" in given
        try:
            if "count" in given or "start" in given:
                if has_values or has_dist:
                    raise Problem("give count = N (with an optional start), values = [...] or a distribution, only one")
                if kind != "integer":
                    raise Problem(f"count = N needs an integer key; '{key}' is {kind}")
                if "count" not in given:
                    raise Problem("start needs count = N")
                count = integer(self.count, "count", 1)
                if count > MAX_SWEEP_RUNS:  # before its values are built
                    raise SweepSizeError(f"{where}: count = {count} exceeds the limit of {MAX_SWEEP_RUNS} runs of a "
                                         "sweep (ospnn.core.limits.MAX_SWEEP_RUNS)")
                start = integer(self.start, "start", -(2**62)) if "start" in given else 0
                _grid_values(key, sorted({start, start + count - 1}), where, base)  # the ends are valid values
                return CountAxis(key, tuple(range(start, start + count)), kind, start)
            if has_values and has_dist:
                raise Problem("give values = [...] or a distribution, not both")
            if has_values:
                extra = [n for n in ("low", "high", "mean", "std") if n in given]
                if extra:
                    raise Problem(f"{', '.join(extra)} apply to a distribution, not to a grid axis (values)")
                return GridAxis(key, _grid_values(key, self.values, where, base), kind)
            if not has_dist:
                raise Problem(f"needs values = [...] (a grid axis) or distribution = "
                              f"{' | '.join(repr(d) for d in DISTRIBUTIONS)} (a random axis)")
            return self._random(key, kind, given)
        except Problem as exc:
            raise SweepSpecError(exc.text if exc.absolute else f"{where}: {exc.text}") from None

    def _random(self, key: str, kind: str, given) -> RandomAxis:
        dist = self.distribution
        if dist not in DISTRIBUTIONS:
            raise Problem(f"distribution = {dist!r} is not one of {', '.join(DISTRIBUTIONS)}")
        if key in STRUCTURAL_KEYS:
            raise Problem(f"a structural key ({STRUCTURAL_KEYS[key]}: one compiled loop per value) can only be a "
                          "grid axis: give values = [...]")
        if kind != "real":
            raise Problem(f"a distribution needs a real-valued key; '{key}' is "
                          f"{'an' if kind == 'integer' else 'a'} {kind}: give values = [...]")
        names = DISTRIBUTIONS[dist]
        for other in ("low", "high", "mean", "std"):
            if other in given and other not in names:
                raise Problem(f"'{other}' does not apply to a {dist} distribution (it takes {' and '.join(names)})")
        missing = [n for n in names if n not in given]
        if missing:
            raise Problem(f"a {dist} distribution needs {' and '.join(names)} (missing {', '.join(missing)})")
        a, b = (number(getattr(self, n), n) for n in names)
        if names == ("low", "high") and a >= b:
            raise Problem(f"low = {a:g} must be below high = {b:g}")
        if dist == "loguniform" and a <= 0:
            raise Problem(f"a loguniform distribution needs low > 0, got low = {a:g}")
        if dist == "normal" and b <= 0:
            raise Problem(f"std = {b:g} must be positive")
        if key in ZERO_STRUCTURAL_KEYS and (dist == "normal" or a <= 0):
            raise Problem(f"0 changes the loop structure ({ZERO_STRUCTURAL_KEYS[key]}), so a distribution over it "
                          "must exclude 0 (uniform with low > 0, or loguniform); or make it a grid axis")
        return RandomAxis(key, dist, a, b, kind)


def _grid_values(key: str, values, where: str, base: Config) -> tuple:
    if not isinstance(values, list):
        raise Problem(f"values must be a list, got {values!r}")
    if not values:
        raise Problem("empty axis (values = [])")
    resolved, seen = [], {}
    for j, value in enumerate(values):
        value = resolved_value(base, key, value, where)
        text = json.dumps(value)
        if text in seen:
            raise Problem(f"value {values[j]!r} repeats value {values[seen[text]]!r}")
        seen[text] = j
        resolved.append(tuple(value) if isinstance(value, list) else value)
    return tuple(resolved)


def _read_scenario(name: str) -> dict:
    return tomllib.loads((SCENARIOS_DIR / f"{name}.toml").read_text(encoding="utf-8"))


def _variant(name: str, overlay, where: str, base: Config, controllers: tuple[str, ...]) -> Variant:
    if not isinstance(overlay, Mapping):
        raise SweepSpecError(f"{where} must be a table (a configuration overlay), got {overlay!r}")
    changes = {k: v for k, v in overlay.items() if k not in ("only", "scenario")}
    scenario = overlay.get("scenario")
    if scenario is not None:  # a shipped scenario's values first, the variant's own over them
        if scenario not in scenario_names():
            raise SweepSpecError(f"{where}: scenario = {scenario!r} is not a shipped scenario "
                                 f"({', '.join(scenario_names())})")
        changes = merge(_read_scenario(scenario), changes)
    only = overlay.get("only", list(controllers))
    if isinstance(only, str):
        only = [only]
    if not isinstance(only, list) or not only or any(c not in controllers for c in only):
        raise SweepSpecError(f"{where}: only = {only!r} must name some of the spec's controllers "
                             f"({', '.join(controllers)})")
    try:
        varied = base.updated(json.loads(json.dumps(changes)), where)
    except ConfigError as exc:
        raise SweepSpecError(str(exc)) from None
    overridden = [k for k in flatten(changes) if k in DESIGNED_KEYS]
    if overridden and varied.controllers.designed(varied.model.robot):
        raise SweepSpecError(f"{where}: {designed_gain_problem(overridden[0], varied)}")
    return Variant(str(name), changes, tuple(c for c in controllers if c in only))


def designed_gain_problem(key: str, config: Config) -> str:
    """Why ``key`` cannot be varied: the gain design from the model sets it (and how to vary it anyway)."""
    return (f"'{key}' is set by the gain design from the model (controllers.design.gains = "
            f"{config.controllers.design.gains!r}, robot {config.model.robot!r}), so a value given here would "
            "not be used: vary controllers.design.*_bandwidth, or set controllers.design.gains = \"configured\" "
            "in the base to vary the gains themselves")


# ----------------------------------------------------------------------------- the spec


class SpecTable(SpecModel):
    """The top level of a sweep spec (the axes and variants are checked one by one after it)."""

    model_config = ConfigDict(validate_default=True)

    name: Any = None
    base: Any = None
    controllers: Any = None
    axis: Any = None
    samples: Any = None
    seed: Any = None
    variants: Any = None
    study: Any = None

    @field_validator("name")
    @classmethod
    def _name(cls, value, info: ValidationInfo):
        name = info.context.get("default_name") if value is None else value
        if not isinstance(name, str) or not name or Path(name).name != name:
            raise Problem(f"'name' must be a plain file name (it names the database), got {name!r}")
        return name

    @field_validator("base")
    @classmethod
    def _base(cls, value, info: ValidationInfo):
        return base_config(value, info.context.get("folder"), info.context["where"])

    @field_validator("controllers")
    @classmethod
    def _controllers(cls, value):
        return controllers_value(value)

    @field_validator("axis")
    @classmethod
    def _axes(cls, value):
        value = [] if value is None else value
        if not isinstance(value, list) or not all(isinstance(a, Mapping) for a in value):
            raise Problem(f"axes are [[axis]] tables, got axis = {value!r}")
        return value

    @field_validator("samples")
    @classmethod
    def _samples(cls, value):
        if value is not None and integer(value, "samples", 1) > MAX_SWEEP_RUNS:
            raise Problem(f"samples = {value} exceeds the limit of {MAX_SWEEP_RUNS} runs of a sweep "
                          "(ospnn.core.limits.MAX_SWEEP_RUNS)")
        return value

    @field_validator("seed")
    @classmethod
    def _seed(cls, value):
        return 0 if value is None else integer(value, "seed", 0)

    @field_validator("variants")
    @classmethod
    def _variants(cls, value):
        if value is not None and (not isinstance(value, Mapping) or not value):
            raise Problem(f"variants are [variants.<name>] tables, got variants = {value!r}")
        return value

    @field_validator("study")
    @classmethod
    def _study(cls, value):
        value = {} if value is None else value
        if not isinstance(value, Mapping) or not all(isinstance(v, str) for v in value.values()):
            raise Problem(f"[study] must be a table of text (title, question), got {value!r}")
        return dict(value)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the TOML)."""

    name: str
    base: Config
    """The configuration every point starts from."""
    controllers: tuple[str, ...]
    grid: tuple[GridAxis, ...]
    random: tuple[RandomAxis, ...]
    axis_order: tuple[str, ...]
    """Every axis key in spec order (the order of the database columns)."""
    samples: int
    """Joint draws of the random axes (1 when there are none)."""
    seed: int
    source: str
    """Where the spec came from (its file), for messages."""
    folder: Path | None = None
    """The spec file's folder (the default database goes there); None for a shipped spec."""
    variants: tuple[Variant, ...] = ()
    """Named variants (the ``variant`` axis, first in :attr:`axis_order`); empty: none."""
    study: Mapping = field(default_factory=dict)
    """The ``[study]`` table of a shipped study (title, question), free text."""

    @property
    def kinds(self) -> dict[str, str]:
        """Axis key -> kind, in spec order."""
        kinds = {a.key: a.kind for a in (*self.grid, *self.random)}
        if self.variants:
            kinds[VARIANT] = "text"
        return {k: kinds[k] for k in self.axis_order}

    @property
    def size(self) -> int | None:
        """The spec's size: its ``samples`` when it has random axes, else the count of its
        count axes (the first); None when it has neither."""
        counts = [len(a.values) for a in self.grid if isinstance(a, CountAxis)]
        return self.samples if self.random else (counts[0] if counts else None)

    def resized(self, size: int) -> SweepSpec:
        """This spec with ``size`` joint draws of the random axes and ``size`` values on every
        count axis (the other axes unchanged)."""
        if size < 1:
            raise SweepSpecError(f"{self.source}: size must be at least 1, got {size}")
        if size > MAX_SWEEP_RUNS:  # before a count axis builds its values
            raise SweepSizeError(f"{self.source}: size {size} exceeds the limit of {MAX_SWEEP_RUNS} runs of a sweep "
                                 "(ospnn.core.limits.MAX_SWEEP_RUNS)")
        grid = tuple(a.resized(size) if isinstance(a, CountAxis) else a for a in self.grid)
        resized = dataclasses.replace(self, grid=grid, samples=size if self.random else self.samples)
        check_sweep_size(resized)
        return resized

    @property
    def random_keys(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.random)

    @property
    def point_count(self) -> int:
        """Points of the spec (variants × the grid's product × the draws), without building them."""
        grid = math.prod(len(a.values) for a in self.grid)
        return max(1, len(self.variants)) * grid * (self.samples if self.random else 1)

    @property
    def run_count(self) -> int:
        """Runs of the spec (each point times its controllers: a variant's ``only`` or all)."""
        grid = math.prod(len(a.values) for a in self.grid) * (self.samples if self.random else 1)
        if self.variants:
            return grid * sum(len(v.controllers) for v in self.variants)
        return grid * len(self.controllers)

    def points(self):
        """Every point as ``{axis key: value}`` in spec order, one at a time: the grid's product
        (first axis slowest), each with every joint draw of the random axes.

        The draws are those of ``numpy.random.default_rng(seed)``, each random axis in spec order
        drawing its ``samples`` values, but made :data:`DRAW_CHUNK` at a time from a generator per
        axis started where that axis's draws begin: the same numbers, never all in memory.
        """
        starts = self._draw_starts()
        for variant in self.variants or (None,):
            for combo in itertools.product(*(a.values for a in self.grid)):
                fixed = dict(zip((a.key for a in self.grid), combo))
                if variant is not None:
                    fixed[VARIANT] = variant.name
                for drawn in self._draws(starts):
                    point = dict(fixed)
                    point.update(zip((a.key for a in self.random), drawn))
                    yield {k: point[k] for k in self.axis_order}

    def _draw_starts(self) -> list[dict]:
        """The generator's state where each random axis's draws begin."""
        rng = np.random.default_rng(self.seed)
        starts = []
        for axis in self.random:
            starts.append(rng.bit_generator.state)
            for begin in range(0, self.samples, DRAW_CHUNK):  # drawn and dropped: only to move on
                axis.draw(rng, min(DRAW_CHUNK, self.samples - begin))
        return starts

    def _draws(self, starts: list[dict]):
        """Each sample's values of the random axes, in spec order (one empty tuple without them)."""
        if not self.random:
            yield ()
            return
        generators = []
        for state in starts:
            rng = np.random.default_rng()
            rng.bit_generator.state = state
            generators.append(rng)
        for begin in range(0, self.samples, DRAW_CHUNK):
            n = min(DRAW_CHUNK, self.samples - begin)
            chunk = [axis.draw(rng, n) for axis, rng in zip(self.random, generators)]
            for s in range(n):
                yield tuple(float(values[s]) for values in chunk)

    def variant(self, name: str | None) -> Variant | None:
        """The variant called ``name`` (None without variants)."""
        return next((v for v in self.variants if v.name == name), None)

    def digest(self) -> str:
        """Content hash of what the spec runs: base, controllers, axes and their values, draws, variants."""
        return content_key("ospnn-sweep-spec", self.base.to_dict(), self.controllers,
                           [(a.key, list(a.values)) for a in self.grid],
                           [(a.key, a.distribution, a.a, a.b) for a in self.random], self.samples, self.seed,
                           [(v.name, v.changes, list(v.controllers)) for v in self.variants])


def sweep_run_limit() -> tuple[int, str]:
    """The most runs a sweep may have here, and what sets it: :data:`MAX_SWEEP_RUNS`, or half the
    available memory at :data:`~ospnn.core.limits.PLAN_BYTES_PER_RUN` per planned run."""
    budget = memory_budget()
    by_memory = budget // PLAN_BYTES_PER_RUN
    if by_memory < MAX_SWEEP_RUNS:
        return by_memory, (f"what half the available memory, {byte_size(budget)}, holds planned at "
                           f"{PLAN_BYTES_PER_RUN // 1024} KiB a run")
    return MAX_SWEEP_RUNS, "ospnn.core.limits.MAX_SWEEP_RUNS"


def check_sweep_size(spec: SweepSpec) -> None:
    """Refuse a spec with more runs than :func:`sweep_run_limit`, before any point is built.

    Raises
    ------
    SweepSizeError
        Naming the spec, its runs (points times controllers) and the limit.
    """
    runs = spec.run_count
    limit, why = sweep_run_limit()
    if runs > limit:
        raise SweepSizeError(f"{spec.source}: {runs} runs ({spec.point_count} points x their controllers) exceed "
                             f"the limit of {limit} runs of a sweep ({why})")


def shipped_specs(folder: Path = SPECS_DIR) -> list[str]:
    """Names of the shipped specs (``sim/specs/<name>.toml``; the tuning's in ``sim/specs/tune``)."""
    return sorted(p.stem for p in folder.glob("*.toml"))


def read_spec_file(path: str | Path, what: str = "sweep spec", *, shipped: Path = SPECS_DIR,
                   error: type[Exception] = SweepSpecError) -> tuple[dict, Path, Path | None]:
    """The parsed TOML of a spec file or a shipped spec by name (in ``shipped``): ``(data, path,
    folder)``, the folder None for a shipped one. ``what`` names the kind in messages, raised as
    ``error``."""
    path = Path(path)
    folder: Path | None = path.parent
    names = shipped_specs(shipped)
    if not path.is_file() and str(path) in names:
        path, folder = shipped / f"{path}.toml", None
    try:
        data = parse_toml(read_input(path))
    except FileNotFoundError:
        raise error(f"{what} not found: {path} (shipped: {', '.join(names)})") from None
    except (OSError, UnicodeDecodeError, UnreadableInput) as exc:
        raise error(f"{path}: cannot read the {what}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    return data, path, folder


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file, or a shipped spec by name (:func:`shipped_specs`).

    Raises
    ------
    SweepSpecError
        The file is missing or not TOML, or the spec is invalid (see :func:`spec_from_dict`).
    """
    data, path, folder = read_spec_file(path)
    return spec_from_dict(data, str(path), folder=folder, name=path.stem)


def spec_from_dict(data: Mapping, source: str = "spec", *, folder: Path | None = None,
                   name: str = "sweep") -> SweepSpec:
    """Validate a spec given as a dictionary (the parsed TOML).

    Raises
    ------
    SweepSpecError
        Unknown top-level or axis keys; no controllers or an unknown one; an axis whose key
        is unknown (near matches suggested), repeated or a section; an empty axis or one with
        both or neither of ``values`` and ``distribution``; a non-finite, repeated or invalid
        value (checked on the base configuration); a distribution with low >= high, std <= 0,
        loguniform low <= 0, a non-real key, or a structural key; random axes without
        ``samples`` (or ``samples`` without them); more runs than :func:`sweep_run_limit`
        (a :class:`SweepSizeError`).
    """
    if not isinstance(data, Mapping):
        raise SweepSpecError(f"{source}: a sweep spec must be a table, got {type(data).__name__}")
    top = SpecTable.parse(data, source, folder=folder, default_name=name)
    base, controllers = top.base, top.controllers
    grid, random, order = [], [], []
    for i, table in enumerate(top.axis, start=1):
        axis = AxisTable.parse(table, f"{source}: axis {i}").build(f"{source}: axis {i}", base)
        if axis.key in order:
            raise SweepSpecError(f"{source}: axis {i}: '{axis.key}' is already axis {order.index(axis.key) + 1}")
        order.append(axis.key)
        (grid if isinstance(axis, GridAxis) else random).append(axis)
    variants = tuple(_variant(n, overlay, f"{source}: variant '{n}'", base, controllers)
                     for n, overlay in (top.variants or {}).items())
    if variants:
        order.insert(0, VARIANT)
    if random and top.samples is None:
        raise SweepSpecError(f"{source}: random axes ({', '.join(a.key for a in random)}) need "
                             "samples = N at the top level")
    if top.samples is not None and not random:
        raise SweepSpecError(f"{source}: samples = {top.samples} but no axis has a distribution")
    spec = SweepSpec(name=top.name, base=base, controllers=controllers, grid=tuple(grid), random=tuple(random),
                     axis_order=tuple(order), samples=top.samples or 1, seed=top.seed, source=source, folder=folder,
                     variants=variants, study=top.study)
    check_sweep_size(spec)
    return spec
