"""A sweep's plan: every (point, controller) resolved to a configuration and keyed, before anything runs."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from ospnn.codegen.layout import LoopStructure
from ospnn.core.cache import content_key
from ospnn.core.config import Config, ConfigError, config_from_dict, merge, nested
from ospnn.core.errors import SizeError
from ospnn.sim.compiled import ShortRunError, check_run
from ospnn.sim.sweep.errors import SweepSpecError
from ospnn.sim.sweep.spec import STRUCTURAL_KEYS, VARIANT, ZERO_STRUCTURAL_KEYS, SweepSpec


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run (picklable, small)."""

    run_key: str
    controller: str
    config: Mapping
    """The resolved configuration, ``Config.to_dict()``."""


@dataclass(frozen=True)
class SweepRun:
    """One (point, controller) of a sweep, as the client plans it."""

    run_key: str
    controller: str
    point: int
    """Index of the point in :meth:`SweepSpec.points`."""
    values: Mapping
    """Axis key -> value at this point (spec order)."""
    config: Config | None
    """The resolved configuration; None when the point's values make it invalid."""
    invalid: str = ""
    """Why the configuration is invalid (the :class:`ConfigError`), else empty."""

    def task(self) -> RunTask:
        """The run as a worker's task (the resolved configuration as a dictionary)."""
        assert self.config is not None
        return RunTask(self.run_key, self.controller, self.config.to_dict())


def run_key(config: Config, controller: str) -> str:
    """The identity of a run: a hash of the resolved configuration and the controller."""
    return content_key("ospnn-sweep-run", config.to_dict(), controller)


def run_structure(config: Config, controller: str) -> tuple:
    """What one compiled loop serves: robot, frame and :class:`~ospnn.codegen.layout.LoopStructure`."""
    return (config.model.robot, config.model.frame, LoopStructure.of(config, controller))


@dataclass(frozen=True)
class SweepPlan:
    """A spec's runs, resolved and keyed, before anything runs."""

    spec: SweepSpec
    runs: tuple[SweepRun, ...]
    points: int
    structures: int
    """Distinct compiled loops the sweep needs (robot, frame and :class:`LoopStructure`)."""
    notes: tuple[str, ...]
    """One line per structural grid axis (each value is one more compiled loop)."""

    def describe(self) -> str:
        """The plan in one line: points, controllers, runs and compiled loops."""
        s = self.spec
        shape = " x ".join([*([f"{len(s.variants)} variants"] if s.variants else []),
                            *(f"{len(a.values)} ({a.key})" for a in s.grid),
                            *([f"{s.samples} draws ({', '.join(s.random_keys)})"] if s.random else [])]) or "1"
        controllers = f"{plural(len(s.controllers), 'controller')} ({', '.join(s.controllers)})"
        if any(v.controllers != s.controllers for v in s.variants):
            controllers = "controllers by variant (" + "; ".join(
                f"{v.name}: {', '.join(v.controllers)}" for v in s.variants) + ")"
        lines = [f"sweep {s.name}: {plural(self.points, 'point')} [{shape}] x {controllers} = "
                 f"{plural(len(self.runs), 'run')}; {plural(self.structures, 'compiled loop')}", *self.notes]
        invalid = sum(1 for r in self.runs if r.config is None)
        if invalid:
            lines.append(f"{invalid} runs have an invalid configuration (recorded with status 'invalid')")
        return "\n".join(lines)


def plural(count: int, noun: str) -> str:
    """``"1 run"``, ``"2 runs"``."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def plan_sweep(spec: SweepSpec) -> SweepPlan:
    """Resolve every point's configuration and key every run.

    A point whose drawn values make the configuration invalid becomes runs with status
    ``invalid`` (grid values were checked one by one with the spec; a combination can still
    conflict, e.g. a filter cut-off above the Nyquist frequency of a swept rate); so does a run
    too short to mean anything or with too many steps (:func:`ospnn.sim.compiled.check_run`).

    Raises
    ------
    SweepSpecError
        Two points resolve to the same configuration (their rows would be one).
    """
    base = spec.base.to_dict()
    runs, seen, structures = [], {}, set()
    points = 0
    for index, values in enumerate(spec.points()):
        points += 1
        variant = spec.variant(values.get(VARIANT))
        changes: dict = dict(variant.changes) if variant is not None else {}
        for key, value in values.items():
            if key != VARIANT:
                changes = merge(changes, nested(key, list(value) if isinstance(value, tuple) else value))
        where = f"{spec.source}: point {index} ({', '.join(f'{k} = {v!r}' for k, v in values.items())})"
        config, invalid = None, ""
        try:
            config = config_from_dict(merge(base, changes), where)
        except ConfigError as exc:
            invalid = str(exc)
        for controller in (variant.controllers if variant is not None else spec.controllers):
            run_config, why = config, invalid
            if config is not None:
                try:  # too short to mean anything, or too many steps: a row saying so, nothing run
                    check_run(config, controller)
                except (ShortRunError, SizeError) as exc:
                    run_config, why = None, f"{where}: {exc}"
            if run_config is not None:
                key = run_key(run_config, controller)
                structures.add(run_structure(run_config, controller))
            else:
                key = content_key("ospnn-sweep-invalid", base, values, controller)
            if key in seen:
                raise SweepSpecError(f"{where}: the same run as point {seen[key]} ({controller})")
            seen[key] = index
            runs.append(SweepRun(key, controller, index, values, run_config, why))
    notes = tuple(
        f"structural axis '{a.key}' ({(STRUCTURAL_KEYS | ZERO_STRUCTURAL_KEYS)[a.key]}): allowed as a grid axis "
        f"only, one compiled loop per value ({len(a.values)} values)" for a in spec.grid if a.structural)
    return SweepPlan(spec, tuple(runs), points, len(structures), notes)
