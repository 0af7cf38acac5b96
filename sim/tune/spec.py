"""The tuning spec: an equal budget for every controller, the search spaces, the training and
held-out sets (``sim/specs/tune/<name>.toml``, or any TOML file of the same tables).

A spec (validated by pydantic; a problem is one :class:`TuneSpecError` line naming the spec and
the key)::

    name = "paper"
    controllers = ["id", "pdg", "nn"]
    budget = 40            # finished trials per controller (the same for every one)
    batch = 4              # trials asked per controller before any is told (the parallel width)
    seed = 0               # the sampler's seed, the same for every controller
    startup_trials = 8     # random trials before the TPE sampler models the objective
    duration = 20.0        # s: every training and held-out run of every controller

    [torque_limits]        # N m per joint while tuning; other robots: the URDF's effort limits
    puma560 = [100.0, 180.0, 90.0, 25.0, 20.0, 20.0]

    [[training]]           # configuration overlays, each one run per trial
    label = "paper circle"
    [[training]]
    label = "small fast circle"
    trajectory = { radius = 0.05, period = 2.0 }

    [[held_out]]           # the best trial of each controller, re-run on these
    label = "2 kg payload"
    plant = { payload = { mass = 2.0 } }

    [[space.nn]]           # one dimension of the NN's search
    key = "controllers.nn.kv"
    entries = "position"   # "all", "position" (0-2), "orientation" (3-5) or a list of indices
    low = 0.1              # factors of the reference gain (relative = true, the default) ...
    high = 10.0
    log = true             # ... sampled on a log scale

A space's reference gains are the model-derived ones of :mod:`ospnn.sim.gains` (the same rule
for every robot and controller), so a new arm's first trials are near gains that track.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ospnn.core.cache import content_key
from ospnn.core.config import Config, ConfigError, flatten
from ospnn.core.errors import OspnnError
from ospnn.sim.sweep.spec import read_spec_file
from ospnn.symbolic.problem import CONTROLLERS

SPECS_DIR = Path(__file__).parent.parent / "specs" / "tune"
"""The shipped tuning specs (``ospnn tune <name>`` runs ``sim/specs/tune/<name>.toml``)."""
DEFAULT_SPEC = "paper"
"""The spec ``ospnn tune`` runs without one: the paper's comparison."""

TUNABLE_KEYS: Mapping[str, tuple[str, ...]] = {
    "id": ("controllers.id.kp", "controllers.id.kv"),
    "pdg": ("controllers.pdg.kp", "controllers.pdg.kv", "controllers.pdg.ki"),
    "nn": ("controllers.nn.kv", "controllers.nn.lam", "controllers.nn.lam_i", "controllers.nn.F",
           "controllers.nn.G", "controllers.nn.kappa"),
}
"""Per controller, the keys a space may tune: run-time parameters of its loop (a trial compiles
nothing); the posture gains of a redundant arm stay the model-derived ones for every controller."""
AXIS_ENTRIES: Mapping[str, tuple[int, ...]] = {"position": (0, 1, 2), "orientation": (3, 4, 5)}
"""Named groups of a per-axis gain's six entries."""
OVERLAY_SECTIONS = ("trajectory", "plant", "model_error", "friction")
"""What a training or held-out entry may change: the task and the plant, never the controllers."""


class TuneSpecError(OspnnError, ValueError):
    """A tuning spec (or its use with a configuration) is invalid: one line naming the spec and the key."""


class _Table(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Dimension(_Table):
    """One dimension of a controller's search: some entries of one gain, tied together."""

    key: str
    """The gain's configuration key (one of :data:`TUNABLE_KEYS` for the controller)."""
    entries: str | list[int] = "all"
    """Which entries the dimension sets (one value for all of them): ``"all"``, ``"position"``,
    ``"orientation"`` or a list of indices; a scalar key (``kappa``) has one."""
    low: float
    """Lower end: a factor of the reference gain with ``relative``, else the value itself."""
    high: float
    """Upper end, above ``low``."""
    log: bool = True
    """Sample on a log scale (needs low > 0)."""
    relative: bool = True
    """``low`` and ``high`` are factors of the reference (model-derived) gain."""

    @model_validator(mode="after")
    def _range(self):
        if not self.low < self.high:
            raise ValueError(f"low = {self.low:g} must be below high = {self.high:g}")
        if self.log and self.low <= 0:
            raise ValueError(f"log = true needs low > 0, got low = {self.low:g}")
        return self

    @property
    def name(self) -> str:
        """The trial parameter's name: ``controllers.nn.kv[position]``."""
        entries = self.entries if isinstance(self.entries, str) else ",".join(str(i) for i in self.entries)
        return f"{self.key}[{entries}]"

    def indices(self, size: int) -> tuple[int, ...]:
        """The entries of a gain of ``size`` values (1 for a scalar) this dimension sets."""
        if size == 1:
            return (0,)
        if self.entries == "all":
            return tuple(range(size))
        if isinstance(self.entries, str):
            return AXIS_ENTRIES[self.entries]
        return tuple(self.entries)


class Case(_Table):
    """One training or held-out run: a label and a configuration overlay."""

    model_config = ConfigDict(frozen=True, extra="allow")
    label: str

    def overlay(self) -> dict:
        return {k: v for k, v in (self.model_extra or {}).items()}


class _TopLevel(_Table):
    name: str | None = None
    description: str = ""
    controllers: list[str] = Field(default_factory=lambda: list(CONTROLLERS))
    budget: int = Field(ge=1)
    batch: int = Field(default=4, ge=1)
    seed: int = Field(default=0, ge=0)
    startup_trials: int = Field(default=8, ge=1)
    duration: float = Field(default=20.0, gt=0)
    torque_limits: dict[str, list[float]] = Field(default_factory=dict)
    training: list[Case] = Field(min_length=1)
    held_out: list[Case] = Field(default_factory=list)
    space: dict[str, list[Dimension]]

    @field_validator("controllers")
    @classmethod
    def _controllers(cls, value):
        if not value:
            raise ValueError("needs at least one controller")
        for c in value:
            if c not in TUNABLE_KEYS:
                raise ValueError(f"unknown controller {c!r} (known: {', '.join(TUNABLE_KEYS)})")
        if len(set(value)) != len(value):
            raise ValueError(f"repeats a controller: {value!r}")
        return value


@dataclass(frozen=True)
class TuneSpec:
    """A validated tuning spec (see the module docstring)."""

    name: str
    description: str
    controllers: tuple[str, ...]
    budget: int
    """Finished trials per controller: the same for every controller."""
    batch: int
    seed: int
    startup_trials: int
    duration: float
    """Every run's length (s): training and held-out, every controller."""
    torque_limits: Mapping[str, tuple[float, ...]]
    training: tuple[Case, ...]
    held_out: tuple[Case, ...]
    space: Mapping[str, tuple[Dimension, ...]]
    source: str = ""
    """Where the spec came from (a path, or the shipped name)."""
    data: Mapping = field(default_factory=dict, compare=False, repr=False)
    """The spec as read (for the database's record)."""

    def with_budget(self, budget: int | None) -> TuneSpec:
        """This spec with another per-controller budget (``--budget``); None keeps the spec's."""
        if budget is None:
            return self
        if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
            raise TuneSpecError(f"--budget must be a whole number of trials of at least 1, got {budget!r}")
        from dataclasses import replace

        return replace(self, budget=budget)

    def digest(self) -> str:
        """What the trials depend on (everything but the budget): resuming needs the same."""
        return content_key("ospnn-tune-spec", {k: v for k, v in self.data.items() if k != "budget"})


def load_tune_spec(path: str | Path | None = None) -> TuneSpec:
    """Read and validate a tuning spec file, or a shipped one by name (default ``paper``).

    Raises
    ------
    TuneSpecError
        Missing or not TOML; an unknown key or controller; a space key that is not a run-time
        parameter of its controller, low >= high, log with low <= 0, bad entries; a budget
        below 1; an empty training set; an overlay that changes the controllers.
    """
    data, path, _ = read_spec_file(DEFAULT_SPEC if path is None else path, "tuning spec", shipped=SPECS_DIR,
                                   error=TuneSpecError)
    return tune_spec_from_dict(data, str(path), name=path.stem)


def tune_spec_from_dict(data: Mapping, source: str = "tuning spec", *, name: str | None = None) -> TuneSpec:
    """Validate a tuning spec's tables (see :func:`load_tune_spec`)."""
    if not isinstance(data, Mapping):
        raise TuneSpecError(f"{source} must be a table, got {data!r}")
    known = list(_TopLevel.model_fields)
    for key in data:
        if key not in known:
            raise TuneSpecError(f"{source}: unknown key '{key}' (known: {', '.join(known)})")
    try:
        top = _TopLevel.model_validate(dict(data))
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        text = str(err.get("ctx", {}).get("error") or err["msg"])
        raise TuneSpecError(f"{source}: '{where}': {text}" + ("" if "ctx" in err else f", got {err.get('input')!r}")) from None
    for c in top.controllers:
        dims = top.space.get(c)
        if not dims:
            raise TuneSpecError(f"{source}: no [[space.{c}]]: every tuned controller needs a search space")
        names = [d.name for d in dims]
        if len(set(names)) != len(names):
            raise TuneSpecError(f"{source}: space.{c} repeats a dimension ({', '.join(names)})")
        for i, d in enumerate(dims):
            where = f"{source}: space.{c}[{i}] ('{d.key}')"
            if d.key not in TUNABLE_KEYS[c]:
                raise TuneSpecError(f"{where}: not a run-time gain of the {c} controller (tunable: "
                                    f"{', '.join(TUNABLE_KEYS[c])})")
            if isinstance(d.entries, str) and d.entries not in ("all", *AXIS_ENTRIES):
                raise TuneSpecError(f"{where}: entries = {d.entries!r} is not 'all', 'position', 'orientation' "
                                    "or a list of indices")
    for extra in set(top.space) - set(top.controllers):
        raise TuneSpecError(f"{source}: space.{extra} is for a controller not in controllers = {top.controllers}")
    for kind, cases in (("training", top.training), ("held_out", top.held_out)):
        labels = [c.label for c in cases]
        if len(set(labels)) != len(labels):
            raise TuneSpecError(f"{source}: {kind} repeats a label ({', '.join(labels)})")
        for case in cases:
            for section in case.overlay():
                if section not in OVERLAY_SECTIONS:
                    raise TuneSpecError(f"{source}: {kind} '{case.label}': '{section}' cannot change in a "
                                        f"{kind} run (only {', '.join(OVERLAY_SECTIONS)})")
            try:
                Config().updated(case.overlay(), f"{source}: {kind} '{case.label}'")
            except ConfigError as exc:
                raise TuneSpecError(str(exc)) from None
    return TuneSpec(
        name=top.name or name or "tune", description=top.description, controllers=tuple(top.controllers),
        budget=top.budget, batch=top.batch, seed=top.seed, startup_trials=top.startup_trials, duration=top.duration,
        torque_limits={k: tuple(v) for k, v in top.torque_limits.items()}, training=tuple(top.training),
        held_out=tuple(top.held_out), space={c: tuple(top.space[c]) for c in top.controllers}, source=source,
        data=dict(data))


def check_space(spec: TuneSpec, config: Config) -> None:
    """Every dimension's entries exist in the configuration's gains (six per axis, four per network)."""
    values = flatten(config.to_dict())
    for c, dims in spec.space.items():
        for i, d in enumerate(dims):
            v = values[d.key]
            size = len(v) if isinstance(v, (list, tuple)) else 1
            bad = [j for j in d.indices(size) if not 0 <= j < size]
            if bad:
                raise TuneSpecError(f"{spec.source}: space.{c}[{i}] ('{d.key}'): entries {bad} outside the "
                                    f"gain's {size} values")
