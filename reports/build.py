"""``ospnn report``: run (or reuse) everything the report needs and write one PDF.

Inputs, in order: the model summary, the cross-checks against Pinocchio's numerics, the
property verification (``ospnn.analysis.verify.run_verify``, optional), the simulation study
(``ospnn.sim.study.run_study``), the real-time emulation (``ospnn.sim.study.run_realtime``, optional) and
the benchmark (``ospnn.sim.bench.run_bench``). Optional inputs that are missing or fail make their
section say "Not available: <reason>"; everything else failing is an error.

Beside ``<name>.pdf`` the build writes ``<name>.config.toml`` (the full resolved
configuration), ``<name>.data.json`` (every number in the report) and ``<name>-simulate/``
(the study's summary.json, logs and quick-look figures).
"""

from __future__ import annotations

import datetime as _dt
import inspect
import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ospnn.core import progress
from ospnn.core.cache import write_atomic
from ospnn.core.config import Config, load_config, with_scenario
from ospnn.reports.inputs import AUTO, REPO_ROOT, Optional_, config_toml, crosscheck, resolve, versions

DEFAULT_OUT = REPO_ROOT / "reports" / "out" / "ospnn-report.pdf"
TITLE = "Operational-space NN adaptive motion control of the PUMA 560: ospnn report"


@dataclass
class ReportInputs:
    """Everything the sections render."""

    config: Config
    date: str
    versions: dict
    config_diffs: list
    paths: dict
    model_summary: dict
    crosscheck: dict
    study: dict
    runs: dict
    bench: dict
    bench_repeats: int
    analysis: Optional_
    realtime: Optional_
    realtime_runs: dict = field(default_factory=dict)
    """{estimator: {controller: run-like (t, e, diag)}} from the emulation's logs, when it wrote them."""
    timings: dict = field(default_factory=dict)


def output_paths(out_pdf: Path) -> dict[str, Path]:
    out_pdf = Path(out_pdf).resolve()
    return {
        "pdf": out_pdf,
        "config": out_pdf.with_name(out_pdf.stem + ".config.toml"),
        "data": out_pdf.with_name(out_pdf.stem + ".data.json"),
        "simulate": out_pdf.with_name(out_pdf.stem + "-simulate"),
        "realtime": out_pdf.with_name(out_pdf.stem + "-realtime"),
    }


def _accepts(fn, name: str) -> bool:
    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


OBSERVER_LABEL = "model-observer-restored-gains"


def _call_verify(fn, config: Config):
    """Call run_verify on the default region, with its time series for the plots when it offers them."""
    return fn(config, keep_signals=True) if _accepts(fn, "keep_signals") else fn(config)


def _call_realtime(fn, config: Config, out_dir: Path, extra: dict | None = None):
    """Call run_realtime, asking for its logs in ``out_dir`` (and the extra configurations)
    when it accepts those arguments."""
    kwargs = {}
    if _accepts(fn, "out_dir"):
        kwargs["out_dir"] = out_dir
    if extra and _accepts(fn, "extra"):
        kwargs["extra"] = extra
    return fn(config, **kwargs)


def _load_runs(folder: Path, value: dict) -> dict:
    """The logs (``<estimator>/<controller>.npz``) the emulation wrote, as run-like records."""
    runs: dict = {}
    for est in (value.get("estimators") or {}):
        for log in sorted((folder / est).glob("*.npz")) if (folder / est).is_dir() else ():
            with np.load(log) as z:
                if {"t", "e", "diag"} <= set(z.files):
                    runs.setdefault(est, {})[log.stem] = SimpleNamespace(t=z["t"], e=z["e"], diag=z["diag"])
    order = {"id": 0, "pdg": 1, "nn": 2}
    return {e: dict(sorted(r.items(), key=lambda kv: order.get(kv[0], 9))) for e, r in runs.items()}


def _diffs(config: Config) -> list[tuple[str, str]]:
    from ospnn.reports.sections import flatten, fmt

    ours = dict(flatten(config.to_dict()))
    default = dict(flatten(Config().to_dict()))
    return [(k, f"{fmt(v)} ({fmt(default.get(k))})") for k, v in ours.items() if v != default.get(k)]


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return f"<{type(obj).__name__}>"  # runs, figures: not data


def _strip(value):
    """An optional input's dict without its run objects and figures (those are not data)."""
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in ("runs", "figures") and not str(k).startswith("_")}
    return value


def collect(config: Config, out_pdf: Path, *, bench_seconds, bench_repeats, bench, study, analysis, realtime,
            crosscheck_states, controllers) -> ReportInputs:
    from ospnn.sim.bench import run_bench
    from ospnn.sim.study import run_study
    from ospnn.symbolic.model import load_model
    from ospnn.symbolic.summary import model_summary

    paths = output_paths(out_pdf)
    timings: dict[str, float] = {}

    def timed(label, fn):
        start = time.perf_counter()
        with progress.step(label):
            value = fn()
        timings[label] = time.perf_counter() - start
        return value

    summary = timed("model summary", lambda: model_summary(None, config))
    model = load_model(config=config)
    checks = timed(f"cross-checks against Pinocchio ({crosscheck_states} states)",
                   lambda: crosscheck(model, crosscheck_states))
    ana = resolve(analysis, "ospnn.analysis.verify", "run_verify", lambda fn: _call_verify(fn, config),
                  "property verification")
    if ana.seconds is not None:
        timings["property verification"] = ana.seconds
    if study is None:
        study_summary, runs = timed("simulation study (§4.1)",
                                    lambda: run_study(config, controllers, paths["simulate"]))
    else:
        study_summary, runs = study
    runs_here = realtime is AUTO or callable(realtime)
    if runs_here and paths["realtime"].is_dir():
        shutil.rmtree(paths["realtime"])  # logs of an earlier build must not be mistaken for this one's
    # §4.2 runs the realtime scenario (sensing and the gains it forces) over this configuration,
    # then the observer scenario with the NN gains it allows
    realtime_config = with_scenario(config, "realtime")
    observer = {OBSERVER_LABEL: with_scenario(config, "realtime-observer")}
    rt = resolve(realtime, "ospnn.sim.study", "run_realtime",
                 lambda fn: _call_realtime(fn, realtime_config, paths["realtime"], observer),
                 "real-time emulation")
    if rt.seconds is not None:
        timings["real-time emulation"] = rt.seconds
    rt_runs = _load_runs(paths["realtime"], rt.value) if rt.available and runs_here else {}
    if bench is None:
        bench = timed("benchmark", lambda: run_bench(config, bench_seconds[0], bench_seconds[1], bench_repeats))
    return ReportInputs(
        config=config,
        date=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        versions=versions(),
        config_diffs=_diffs(config),
        paths=paths,
        model_summary=summary,
        crosscheck=checks,
        study=study_summary,
        runs=runs,
        bench=bench,
        bench_repeats=bench_repeats,
        analysis=ana,
        realtime=rt,
        realtime_runs=rt_runs,
        timings=timings,
    )


def write_report(inp: ReportInputs) -> Path:
    """Write the configuration, the data and the PDF (each atomically)."""
    from ospnn.reports import pdf
    from ospnn.reports.sections import story

    paths = inp.paths
    write_atomic(paths["config"], config_toml(inp.config))
    start = time.perf_counter()
    with progress.step("laying out the PDF"):
        flow, store = story(inp)
        commit = inp.versions["ospnn commit"].split()[0][:10]
        footer = f"ospnn report · configuration {inp.config.digest()} · commit {commit} · {inp.date}"
        pdf.render(flow, paths["pdf"], store, title=TITLE, footer=footer)
    inp.timings["PDF layout"] = time.perf_counter() - start
    data = {
        "date": inp.date,
        "versions": inp.versions,
        "config_digest": inp.config.digest(),
        "config_file": paths["config"],
        "model_summary": inp.model_summary,
        "crosscheck": inp.crosscheck,
        "analysis": _strip(inp.analysis.value) if inp.analysis.available else {"not_available": inp.analysis.reason},
        "study": inp.study,
        "realtime": _strip(inp.realtime.value) if inp.realtime.available else {"not_available": inp.realtime.reason},
        "bench": inp.bench,
        "timings_s": inp.timings,
    }
    write_atomic(paths["data"], json.dumps(data, indent=2, default=_jsonable))
    return paths["pdf"]


def _build(config: Config | None = None, out_pdf: str | Path = DEFAULT_OUT, *,
           bench_seconds: tuple[float, float] | None = None, bench_repeats: int = 3, bench: dict | None = None,
           study: tuple[dict, dict] | None = None, analysis=AUTO, realtime=AUTO, crosscheck_states: int = 50,
           controllers=None) -> tuple[Path, ReportInputs]:
    from ospnn.sim.bench import COMPILED_SECONDS, REFERENCE_SECONDS
    from ospnn.symbolic.problem import CONTROLLERS

    config = config if config is not None else Config()
    start = time.perf_counter()
    inp = collect(
        config, Path(out_pdf),
        bench_seconds=bench_seconds or (COMPILED_SECONDS, REFERENCE_SECONDS), bench_repeats=bench_repeats,
        bench=bench, study=study, analysis=analysis, realtime=realtime, crosscheck_states=crosscheck_states,
        controllers=controllers or CONTROLLERS,
    )
    path = write_report(inp)
    progress.report(f"report written in {time.perf_counter() - start:.1f} s: {path}")
    return path, inp


def build_report(config: Config | None = None, out_pdf: str | Path = DEFAULT_OUT, *,
                 bench_seconds: tuple[float, float] | None = None, bench_repeats: int = 3, bench: dict | None = None,
                 study: tuple[dict, dict] | None = None, analysis=AUTO, realtime=AUTO, crosscheck_states: int = 50,
                 controllers=None) -> Path:
    """Build the report PDF; return its path.

    ``config``: the configuration (default: the defaults). ``bench_seconds``: (compiled, Python
    reference) simulated seconds of the benchmark (default ``ospnn.sim.bench``'s), ``bench_repeats`` its
    repeats; ``bench`` / ``study``: precomputed results (``run_bench``'s dict, ``run_study``'s
    (summary, runs)) to reuse instead of running. ``analysis`` / ``realtime``: ``AUTO`` (import
    ``ospnn.analysis.verify.run_verify`` / ``ospnn.sim.study.run_realtime`` if present and run them), a
    callable taking the configuration, the result dict itself, or ``None`` (not requested); a
    missing or failing input makes its section say so. ``crosscheck_states``: random states of
    the Pinocchio cross-check. ``controllers``: which controllers the study runs (default all).
    """
    return _build(config, out_pdf, bench_seconds=bench_seconds, bench_repeats=bench_repeats, bench=bench,
                  study=study, analysis=analysis, realtime=realtime, crosscheck_states=crosscheck_states,
                  controllers=controllers)[0]


def main_report(config_path: str | None = None, out: str | None = None) -> int:
    """``ospnn report [--config FILE] [--out FILE]``: build the PDF and print where it is.

    Exit status 0 when written, 1 when written but a simulation run diverged, 2 on bad input.
    """
    from ospnn.core.config import ConfigError
    from ospnn.sim.scenario import ScenarioError
    from ospnn.symbolic import ModelError, ModelInputError, SingularPoseError

    try:
        config = load_config(config_path)
        path, inp = _build(config, Path(out) if out else DEFAULT_OUT)
    except (ConfigError, ModelError, ModelInputError, SingularPoseError, ScenarioError) as exc:
        print(f"ospnn report: error: {exc}", file=sys.stderr)
        return 2
    print(f"report: {path}")
    print(f"configuration: {inp.paths['config']}")
    print(f"data: {inp.paths['data']}")
    diverged = [c for c, m in inp.study["controllers"].items() if m.get("diverged")]
    if diverged:
        print(f"note: diverged runs: {', '.join(diverged)} (reported in the PDF)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(prog="python -m ospnn.reports.build", description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None, help="TOML configuration file")
    parser.add_argument("--out", default=None, help=f"output PDF (default {DEFAULT_OUT})")
    args = parser.parse_args()
    sys.exit(main_report(args.config, args.out))
