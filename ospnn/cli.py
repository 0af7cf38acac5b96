"""The ``ospnn`` command line, the only place arguments are parsed.

Commands: ``model``, ``simulate``, ``bench``, ``verify``, ``report``, ``sweep``, ``study``, ``export``,
``native``, ``cache``
(``ospnn <command> --help``); also ``python -m ospnn``.

Exit status: 0 on success; 1 when a run diverged or a checked property fails (a result, printed
as such); 2 on an expected error (:class:`ospnn.core.errors.OspnnError`: a configuration, model,
scenario, region, output-path or build error), printed as one line
``ospnn <command>: error: <message>`` naming the offending value, without a traceback.
Output paths are checked before any long computation starts; so is the robot, for the
commands that need its operational-space terms (exactly 6 joints), and so are the runs' lengths
and sizes (:func:`ospnn.sim.compiled.check_run`). Once every argument is validated, the output
folders are created and written to once (:func:`create_folder`), still before the long work: an
output that cannot be written is refused at once, not after the computation.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import sys
from pathlib import Path

from ospnn.core.config import ESTIMATORS
from ospnn.core.errors import OspnnError, OutputPathError
from ospnn.core.files import make_folder, os_reason
from ospnn.symbolic.problem import CONTROLLERS

DEFAULT_REPORT = "out/report/ospnn-report.pdf"  # ospnn.reports.build.DEFAULT_OUT (kept light for --help)


# ----------------------------------------------------------------------------- checks before work


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists (the folder a mkdir -p would start in)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _writable_folder(folder: Path, option: str, value: str) -> None:
    if not folder.is_dir():
        raise OutputPathError(f"{option} {value}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
        raise OutputPathError(f"{option} {value}: cannot write in the folder {folder}: "
                              + ("read-only file system (EROFS)" if read_only else "permission denied (EACCES)"))


def output_folder(value: str, option: str) -> Path:
    """Check that ``value`` is usable as an output folder (existing, or creatable); return it.

    Creates nothing, so a command refused later leaves no folder behind; :func:`create_folder`
    creates it once every argument is checked.

    Raises
    ------
    OutputPathError
        ``value`` is an existing file, or the closest existing ancestor is a file or not
        writable, or the path cannot even be looked at (a name too long); the message names
        ``option`` and the path.
    """
    path = Path(value)
    try:
        if path.exists() and not path.is_dir():
            raise OutputPathError(f"{option} {value}: {path} exists and is a file, not a folder")
        _writable_folder(_nearest_existing(path), option, value)
    except OSError as exc:
        raise OutputPathError(f"{option} {value}: {os_reason(exc)}") from None
    return path


def output_file(value: str, option: str, *, create_parents: bool) -> Path:
    """Check that ``value`` is usable as an output file; return it.

    ``create_parents``: missing folders above it will be created (their closest existing
    ancestor must be a writable folder); otherwise its folder must already exist.

    Raises
    ------
    OutputPathError
        ``value`` is an existing folder, its folder is missing (``create_parents=False``), a
        file or not writable, or the path cannot even be looked at; the message names
        ``option`` and the path.
    """
    path = Path(value)
    try:
        if path.is_dir():
            raise OutputPathError(f"{option} {value}: {path} is a folder, not a file")
        parent = Path(os.path.abspath(path)).parent
        if not create_parents and not parent.exists():
            raise OutputPathError(f"{option} {value}: the folder {parent} does not exist")
        _writable_folder(_nearest_existing(parent), option, value)
    except OSError as exc:
        raise OutputPathError(f"{option} {value}: {os_reason(exc)}") from None
    return path


def create_folder(path: str | Path, option: str, value: str | None = None) -> Path:
    """Create an output folder checked by :func:`output_folder` and write to it once.

    Called when every argument has been validated and before the long work starts.

    Raises
    ------
    ospnn.core.errors.WriteError
        The folder cannot be created or written in (a pseudo file system, a full or read-only
        disk, a dangling symbolic link in the way); the message names ``option`` and the path.
    """
    return make_folder(path, f"{option} {value if value is not None else path}")


def create_parent(path: str | Path, option: str, value: str | None = None) -> Path:
    """:func:`create_folder` for the folder of an output file (the file itself is written whole, later)."""
    return create_folder(Path(os.path.abspath(path)).parent, option, value if value is not None else str(path))


def _require_task_joints(config):
    """Refuse a robot with fewer joints than task rows from its description alone (a URDF parse); return it."""
    from ospnn.symbolic.description import load_description
    from ospnn.symbolic.model import require_operational_space

    description = load_description(config.model.robot, config.model.frame, config.friction,
                                   locked_joints=config.model.locked_joints, task=config.model.task,
                                   drives=config.model.drives)
    require_operational_space(description)
    return description


def _check_runs(config, nv: int, controllers, *, nn_state: bool = False) -> None:
    """Refuse runs too short to mean anything or too large to hold, before any is built
    (``nn_state``: the NN's run also logs its state, as ``verify`` runs it)."""
    from ospnn.sim.compiled import check_run

    for controller in controllers:
        check_run(config, controller, nv=nv)
    if nn_state:
        check_run(config, "nn", nv=nv, log_state=True)


def _bounded_size(make, option: str, size: int | None):
    """``make()`` (the studies' specs at ``size``), a size above the limit named by its option."""
    from ospnn.sim.sweep import SweepSizeError

    try:
        return make()
    except SweepSizeError as exc:
        raise SweepSizeError(f"{option} {size}: {exc}") from None


def _check_workers(args) -> None:
    """``--workers`` that cannot make a local cluster, or that do not apply, refused first."""
    from ospnn.sim.sweep import check_workers

    check_workers(args.workers, args.scheduler)


# ----------------------------------------------------------------------------- commands


def _cmd_model(args) -> int:
    from ospnn.core.config import load_config
    from ospnn.symbolic.summary import format_summary, model_summary

    config = load_config(args.config)
    summary = model_summary(robot=args.urdf, config=config)
    if args.json:
        print(json.dumps(summary.to_dict(), indent=2))
    else:
        print(format_summary(summary))
    return 0


def _cmd_simulate(args) -> int:
    from ospnn.core.config import load_config
    from ospnn.sim.metrics import PAPER_TABLE1, PAPER_TABLE2, table1_text
    from ospnn.sim.tracking import REALTIME_ESTIMATORS, run_realtime, run_tracking

    overrides = {"sensing": {"estimator": args.estimator}} if args.estimator not in (None, "all") else None
    config = load_config(args.config, overrides)
    out = output_folder(args.out, "--out")
    description = _require_task_joints(config)
    controllers = CONTROLLERS if args.controller == "all" else (args.controller,)
    _check_runs(config, description.nv, controllers)
    create_folder(out, "--out", args.out)
    realtime = config.sensing.estimator != "ideal" or args.estimator == "all"
    paper, title = (PAPER_TABLE2, "Table 2") if realtime else (PAPER_TABLE1, "Table 1")
    if args.estimator == "all":
        result = run_realtime(config, REALTIME_ESTIMATORS, controllers, out)
        summaries = result.estimators
    else:
        summary, _ = run_tracking(config, controllers, out)
        summaries = {config.sensing.estimator: summary}
    diverged = False
    designs = {s.gain_design.describe() for s in summaries.values() if s.gain_design is not None}
    for line in sorted(designs):
        print(line)
    for est, summary in summaries.items():
        label = f"{title} analogue" + (f", velocity estimator {est}" if realtime else "")
        print(table1_text(summary.controllers, paper, label))
        vel = ", ".join(f"{c} {m.velocity_rms_error:.4f}" for c, m in summary.controllers.items())
        print(f"velocity RMS error (rad/s): {vel}")
        diverged |= summary.any_diverged
    print(f"outputs in {out}")
    return 1 if diverged else 0


def _cmd_bench(args) -> int:
    from ospnn.core.config import load_config
    from ospnn.sim.bench import BenchDiverged, format_bench, run_bench

    config = load_config(args.config)
    _require_task_joints(config)
    from ospnn.sim.compiled import check_structure

    for controller in CONTROLLERS:  # the bench times runs of its own lengths: only what every run builds
        check_structure(config, controller)
    try:
        result = run_bench(config)
    except BenchDiverged as exc:
        print(f"ospnn bench: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result.to_dict(), indent=2) if args.json else format_bench(result))
    return 0


def _cmd_verify(args) -> int:
    from ospnn.analysis.figures import verify_figures
    from ospnn.analysis.theorem import REGION_STARTS, SEARCH_STARTS, check_starts
    from ospnn.analysis.verify import DEFAULT_SAMPLES, format_verify, run_verify, to_json
    from ospnn.core.cache import write_atomic
    from ospnn.core.config import load_config

    config = load_config(args.config)
    check_starts(args.region_starts, "--region-starts")
    check_starts(args.search_starts, "--search-starts")
    json_path = output_file(args.json, "--json", create_parents=False) if args.json else None
    out_dir = output_folder(args.out, "--out") if args.out else None
    description = _require_task_joints(config)
    _check_runs(config, description.nv, (), nn_state=True)
    if json_path:
        create_parent(json_path, "--json", args.json)
    if out_dir:
        create_folder(out_dir, "--out", args.out)
    result = run_verify(config, region=args.region,
                        samples=DEFAULT_SAMPLES if args.samples is None else args.samples,
                        seed=0 if args.seed is None else args.seed, keep_signals=True,
                        region_starts=REGION_STARTS if args.region_starts is None else args.region_starts,
                        search_starts=SEARCH_STARTS if args.search_starts is None else args.search_starts)
    print(format_verify(result), end="")
    if json_path:
        write_atomic(json_path, to_json(result) + "\n")
        print(f"JSON in {json_path}")
    if out_dir:
        paths = verify_figures(result, out_dir)
        print(f"plots in {out_dir}: {', '.join(p.name for p in paths)}")
    if not result.holds:
        for failure in result.failures:
            print(f"ospnn verify: property fails: {failure}", file=sys.stderr)
        return 1
    return 0


def _cmd_report(args) -> int:
    from ospnn.analysis.findings import collect_findings
    from ospnn.core.config import load_config
    from ospnn.reports.build import DEFAULT_OUT, output_paths, write_report

    config = load_config(args.config)
    value = args.out or str(DEFAULT_OUT)
    out = output_file(value, "--out", create_parents=True)
    for kind, path in output_paths(out).items():  # the files and folders written beside the PDF
        if kind in ("config", "data"):
            output_file(str(path), f"--out {value}: the report's {kind} file", create_parents=True)
        elif kind != "pdf":
            output_folder(str(path), f"--out {value}: the report's {kind} folder")
    if args.study_size is not None and args.study_size < 1:
        from ospnn.sim.comparison import StudyError

        raise StudyError(f"--study-size {args.study_size}: must be at least 1")
    description = _require_task_joints(config)
    _check_report_runs(config, description.nv, args.study_size)
    paths = output_paths(out)
    create_parent(out, "--out", value)
    if args.tune_budget is not None and args.tune_budget < 0:
        from ospnn.sim.tune import TuneSpecError

        raise TuneSpecError(f"--tune-budget {args.tune_budget}: must be 0 (skip the tuning) or more")
    for kind in ("simulate", "realtime", "studies", "tune"):
        create_folder(paths[kind], f"--out {value}: the report's {kind} folder", str(paths[kind]))
    findings = collect_findings(config, simulate_dir=paths["simulate"], realtime_dir=paths["realtime"],
                                studies_dir=paths["studies"], study_size=args.study_size, tune_dir=paths["tune"],
                                tune_budget=args.tune_budget)
    report = write_report(findings, out)
    print(f"report: {report.paths['pdf']}")
    print(f"configuration: {report.paths['config']}")
    print(f"data: {report.paths['data']}")
    diverged = [c for c, m in findings.tracking.controllers.items() if m.diverged]
    if diverged:
        print(f"note: diverged runs: {', '.join(diverged)} (reported in the PDF)", file=sys.stderr)
        return 1
    return 0


def _check_report_runs(config, nv: int, study_size: int | None) -> None:
    """The report's runs: the §4.1 study's (and the NN's with its state, for the Lyapunov
    analysis), the §4.2 emulation's, and the studies' sizes."""
    from ospnn.core.config import with_scenario
    from ospnn.sim.comparison import study_specs

    _check_runs(config, nv, CONTROLLERS, nn_state=True)
    _check_runs(with_scenario(config, "realtime"), nv, CONTROLLERS)
    _bounded_size(lambda: study_specs(config, size=study_size), "--study-size", study_size)


def _cmd_sweep(args) -> int:
    from ospnn.sim.figures import sweep_figures
    from ospnn.sim.sweep import default_db, inspect_database, load_spec, plan_sweep, plural, read_sweep, run_sweep

    spec = load_spec(args.spec)
    _check_workers(args)
    db_value = args.db or str(default_db(spec))
    db = output_file(db_value, "--db", create_parents=True)
    plot_dir = output_folder(args.plot, "--plot") if args.plot else None
    _require_task_joints(spec.base)
    inspect_database(db, spec, args.resume)  # read-only: another program's file, or another spec's, refused as found
    create_parent(db, "--db", db_value)
    if plot_dir is not None:
        create_folder(plot_dir, "--plot", args.plot)
    plan = plan_sweep(spec)
    print(plan.describe(), flush=True)
    result = run_sweep(plan, db, workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    where = args.scheduler or plural(result.workers, "local worker")
    print(f"{plural(result.recorded, 'run')} recorded, {result.skipped} already in the database, on {where} "
          f"in {result.wall_s:.1f} s")
    print("rows by status: " + ", ".join(f"{s} {n}" for s, n in sorted(result.statuses.items())))
    print(f"results in {result.db} (table runs; ospnn.sim.sweep.read_sweep or pandas.read_sql)")
    if plot_dir is not None:
        paths = sweep_figures(read_sweep(result.db), plot_dir)
        print(f"figures in {plot_dir}: {len(paths)} files")
    return 0 if result.all_completed else 1


def _cmd_tune(args) -> int:
    from ospnn.core.config import load_config
    from ospnn.sim.tune import load_tune_spec, read_trials, run_tune, tune_text, write_figures, write_tuned
    from ospnn.sim.tune.driver import check_tune_arguments
    from ospnn.sim.tune.trials import robot_key

    spec = load_tune_spec(args.spec).with_budget(args.budget)
    _check_workers(args)
    check_tune_arguments(args.setting, args.workers)
    config = load_config(args.config)
    out = output_folder(args.out, "--out")
    description = _require_task_joints(config)
    robot = robot_key(config, description)
    db_value = args.db or str(Path(args.out) / f"{robot}-{args.setting}.sqlite")
    db = output_file(db_value, "--db", create_parents=True)
    create_folder(out, "--out", args.out)
    create_parent(db, "--db", db_value)
    result = run_tune(spec, config, args.setting, db=db, resume=args.resume, workers=args.workers,
                      scheduler=args.scheduler)
    files = write_tuned(result, out, args.command_line)
    figures = write_figures(result, read_trials(db), out)
    print(tune_text(result))
    print(f"{result.trials_run} trials run now, in {result.wall_s:.1f} s; trials in {db} (table trials; "
          "ospnn.sim.tune.read_trials or pandas.read_sql)")
    print(f"tuned scenarios: {', '.join(str(p) for p in files)}")
    print(f"figures: {', '.join(str(p) for p in figures)}")
    return 0 if all(t.best_trial is not None for t in result.controllers.values()) else 1


def _cmd_study(args) -> int:
    from ospnn.core.cache import write_atomic
    from ospnn.core.config import load_config
    from ospnn.sim.comparison import STUDIES, StudyError, run_studies, study_spec, study_specs
    from ospnn.sim.figures import sweep_figures
    from ospnn.sim.sweep import plan_sweep

    if args.name == "list":
        for name in STUDIES:
            spec = study_spec(name)
            plan = plan_sweep(spec)
            size = f", size {spec.size}" if spec.size is not None else ""
            print(f"{name:15s} {spec.study.get('title', '')}: {len(plan.runs)} runs{size}")
        print(f"{'claims':15s} every study, the Lyapunov analysis and the claims table")
        return 0
    if args.name not in (*STUDIES, "all", "claims"):
        raise StudyError(f"unknown study {args.name!r} (known: {', '.join(STUDIES)}, all, claims, list)")
    _check_workers(args)
    if args.size is not None and args.size < 1:
        raise StudyError(f"--size {args.size}: must be at least 1")
    config = load_config(args.config)
    out = output_folder(args.out, "--out")
    description = _require_task_joints(config)
    names = (args.name,) if args.name in STUDIES else STUDIES
    if args.name in STUDIES and args.size is not None and study_spec(args.name).size is None:
        raise StudyError(f"--size {args.size}: study {args.name} has no size (it applies to "
                         f"{', '.join(n for n in STUDIES if study_spec(n).size is not None)})")
    _bounded_size(lambda: study_specs(config, names, args.size), "--size", args.size)
    if args.name == "claims":
        _check_runs(config, description.nv, (), nn_state=True)
    create_folder(out, "--out", args.out)
    results = run_studies(config, out, names, size=args.size, workers=args.workers, scheduler=args.scheduler)
    incomplete = 0
    for name, result in results.items():
        figures = sweep_figures(result.frame, out / name)
        summary = result.to_dict()
        write_atomic(out / f"{name}.json", json.dumps(summary, indent=2) + "\n")
        print(f"{name}: {result.completed} of {result.runs} runs completed; rows in {result.db}, "
              f"summary {out / (name + '.json')}, {len(figures)} figures in {out / name}")
        incomplete += result.runs - result.completed
    if args.name == "claims":
        from ospnn.analysis.claims import claim_figures, evaluate_claims, format_claims
        from ospnn.analysis.verify import run_verify
        from ospnn.core.results import to_data

        from ospnn.sim.tune.driver import load_tune_result

        verified = run_verify(config)
        tune_dir = Path(args.tune_dir)
        tunes = {p.stem: load_tune_result(p) for p in sorted(tune_dir.glob("*.sqlite"))} if tune_dir.is_dir() else {}
        if not tunes:
            print(f"note: no tuning databases in {tune_dir} (ospnn tune --out {tune_dir}): the equal-budget claims "
                  "are undecided", file=sys.stderr)
        figures = claim_figures(None, results, verified.lyapunov, verified.theorem, tunes)
        claims = evaluate_claims(figures)
        print(format_claims(claims))
        path = out / "claims.json"
        write_atomic(path, json.dumps(to_data({"claims": claims, "figures": figures}), indent=2) + "\n")
        print(f"claims in {path}")
        return 0 if all(c.holds is not False for c in claims) else 1
    # a run that did not complete is a result of the study (recorded, plotted), not a failure
    if incomplete:
        print(f"note: {incomplete} runs did not complete (their status is in the database)", file=sys.stderr)
    return 0


def _cmd_export(args) -> int:
    from ospnn.codegen.export import ExportSpec, check_output
    from ospnn.core.config import load_config
    from ospnn.sim.compiled import check_structure
    from ospnn.sim.export import check_export, export_package

    config = load_config(args.config)
    # the one-line refusals (unknown controller, estimator, ...) before anything long
    spec = ExportSpec(args.controller, args.estimator or config.sensing.estimator, args.real, args.reference,
                      args.name or "")
    out = output_folder(args.out, "--out")
    check_output(out)
    description = _require_task_joints(config)
    check_structure(config, spec.controller)
    check_export(config, spec, nv=description.nv)
    made = [p for p in (out, *Path(os.path.abspath(out)).parents) if not os.path.lexists(p)]  # deepest first
    create_folder(out, "--out", args.out)
    try:
        result = export_package(config, spec, out)
    except BaseException:
        for folder in made:  # a failed export leaves no folder it made behind (rmdir: only empty ones)
            with contextlib.suppress(OSError):
                os.rmdir(folder)
        raise
    if result.gain_design is not None:
        print(result.gain_design.describe())
    check = "bit-identical" if result.check_rtol == 0 else f"within {result.check_rtol:g} of each joint's peak torque"
    print(f"{spec.prefix}: {spec.controller} controller, {spec.estimator} estimator, {spec.real}, "
          f"{spec.reference} reference: {len(result.files)} files in {result.folder}")
    print(f"cd {result.folder} && make && make check   # replays {result.samples} samples of the compiled loop, "
          f"{check}")
    for note in result.notes:
        print(f"note: {note}")
    return 0


def _cmd_native(args) -> int:
    from ospnn.symbolic import native

    print(native.ensure_built())
    return 0


def cache_usage() -> dict:
    """The cache folder and, per kind of entry (its top-level folders), entries and bytes."""
    from ospnn.core.cache import cache_root

    root = cache_root()
    kinds = {}
    for kind in sorted(p for p in root.iterdir() if p.is_dir()):
        kinds[kind.name] = {"entries": sum(1 for e in kind.iterdir() if not e.name.startswith(".")), "bytes": _tree_bytes(kind)}
    return {"folder": str(root), "kinds": kinds, "total_bytes": sum(k["bytes"] for k in kinds.values())}


def _tree_bytes(folder: Path) -> int:
    total = 0
    for dirpath, _, files in os.walk(folder):
        for name in files:
            try:
                total += os.lstat(os.path.join(dirpath, name)).st_size
            except FileNotFoundError:  # removed by a concurrent build meanwhile
                pass
    return total


def _cmd_cache(args) -> int:
    usage = cache_usage()
    if args.json:
        print(json.dumps(usage, indent=2))
        return 0
    print(f"cache folder: {usage['folder']}")
    print(f"{'kind':<12}{'entries':>8}{'size (MiB)':>13}")
    for kind, k in usage["kinds"].items():
        print(f"{kind:<12}{k['entries']:>8}{k['bytes'] / 2**20:>13.1f}")
    print(f"{'total':<12}{sum(k['entries'] for k in usage['kinds'].values()):>8}"
          f"{usage['total_bytes'] / 2**20:>13.1f}")
    return 0


# ----------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The ``ospnn`` argument parser: every command and option (the command-line reference
    of the documentation is generated from it).
    """
    parser = argparse.ArgumentParser(
        prog="ospnn",
        description="Operational-space NN adaptive motion control: models, simulation, analysis.",
        epilog="exit status: 0 success, 1 a run diverged or a property fails, 2 bad input",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="derive (or load) the symbolic model and print its summary")
    p.add_argument("--urdf", default=None, help="URDF file (default: the configured robot, puma560)")
    p.add_argument("--config", default=None, help="TOML configuration file")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=_cmd_model)

    p = sub.add_parser("simulate", help="the simulation study of section 4.1 (Table 1, Figs. 1-2)")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name (realtime)")
    p.add_argument("--controller", default="all", choices=(*CONTROLLERS, "all"))
    p.add_argument("--estimator", default=None,
                   choices=(*ESTIMATORS, "all"),
                   help="velocity estimator (default: the configuration's); 'all' compares the "
                        "three real-time estimators")
    p.add_argument("--out", default="out/simulate", help="output folder (default out/simulate)")
    p.set_defaults(run=_cmd_simulate)

    p = sub.add_parser("bench", help="benchmark the compiled loop: run-time parameters against baked, "
                                       "compiles after a change, the Python reference and MuJoCo (if installed)")
    p.add_argument("--config", default=None, help="TOML configuration file")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(run=_cmd_bench)

    p = sub.add_parser("report", help=f"build the PDF report (default {DEFAULT_REPORT})")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name")
    p.add_argument("--out", default=None,
                   help=f"output PDF (default {DEFAULT_REPORT} in the current directory)")
    p.add_argument("--study-size", type=int, default=None, metavar="N",
                   help="draws or seeds of the studies that have them (default: the shipped sizes, 50 and 10)")
    p.add_argument("--tune-budget", type=int, default=None, metavar="N",
                   help="finished trials per controller of the equal-budget tuning (default 24; 0 skips it); "
                        "it resumes from its databases beside the PDF")
    p.set_defaults(run=_cmd_report)

    p = sub.add_parser("verify", help="properties P1-P4, Lyapunov bounds (56-57), linear analyses")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name")
    p.add_argument("--region", default="default", choices=("default", "box"),
                   help="the tube the default trajectory sweeps, or a joint box away from singularities")
    p.add_argument("--json", default=None, help="write the results as JSON to this file (its folder must exist)")
    p.add_argument("--out", default="out/verify", help="folder for the plots (default out/verify)")
    p.add_argument("--samples", type=int, default=None, help="samples of the region (default 2000)")
    p.add_argument("--seed", type=int, default=None, help="sampling seed (default 0)")
    p.add_argument("--region-starts", type=int, default=None,
                   help="IPOPT starts of the maximisation of ||w|| over the region (default 12)")
    p.add_argument("--search-starts", type=int, default=None,
                   help="IPOPT starts of the counterexample search under the theorem's assumptions (default 100)")
    p.set_defaults(run=_cmd_verify)

    p = sub.add_parser("sweep", help="run a family of simulations (grid and random axes) on Dask, rows in SQLite",
                       description="Run every (point, controller) of a sweep spec on a local Dask cluster "
                                   "(default: one worker process per core) or an existing one, recording one "
                                   "SQLite row per finished run. Exit 1 when some run did not complete.")
    p.add_argument("spec", help="sweep spec (TOML), or a shipped example name (kappa, model-scale) or a study (ospnn study list)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the existing Dask cluster at this scheduler address (tcp://host:port)")
    p.add_argument("--db", default=None, help="SQLite file (default: <spec name>.sqlite beside the spec)")
    p.add_argument("--resume", action="store_true", help="skip the runs already in the database")
    p.add_argument("--plot", default=None, metavar="DIR", help="write figures of the results into this folder")
    p.set_defaults(run=_cmd_sweep)

    p = sub.add_parser("tune", help="tune every controller at an equal budget (Optuna on Dask, trials in SQLite)",
                       description="Give every controller of a tuning spec the same search: the same number of "
                                   "finished trials, sampler, seed, batches and training runs, over gains relative "
                                   "to the model-derived ones, torque limits on; then re-run each one's best trial "
                                   "on the held-out cases. Writes <robot>-<setting>-<controller>.toml tuned "
                                   "scenarios (load with --config) and figures into --out. Exit 1 when a "
                                   "controller has no completed trial. Errors in mm, SI elsewhere.")
    p.add_argument("spec", nargs="?", default=None,
                   help="tuning spec (TOML) or a shipped name (default: paper, the paper's comparison)")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name (the robot)")
    p.add_argument("--setting", default="ideal", choices=("ideal", "realtime"),
                   help="ideal: §4.1 (true joint states); realtime: §4.2's quantised encoders, delay and estimator")
    p.add_argument("--budget", type=int, default=None, help="finished trials per controller (default: the spec's)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the existing Dask cluster at this scheduler address (tcp://host:port)")
    p.add_argument("--db", default=None, help="SQLite file of the trials (default: <out>/<robot>-<setting>.sqlite)")
    p.add_argument("--resume", action="store_true", help="go on from the trials already in the database")
    p.add_argument("--out", default="out/tune", help="folder of the tuned scenarios and figures (default out/tune)")
    p.set_defaults(run=_cmd_tune)

    p = sub.add_parser("study", help="run a study of the comparison (payload, model error, matched gains, "
                                     "ablation, seeds, friction input, real time) or the claims table",
                       description="Run a shipped study (a sweep spec with a [study] table) on Dask, resuming "
                                   "what --out already holds; 'all' runs every study, 'claims' every study and "
                                   "the Lyapunov analysis, then prints the claims table (exit 1 when a claim "
                                   "fails); 'list' lists them. Errors are in mm, SI elsewhere.")
    p.add_argument("name", help="a study name, all, claims or list")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name")
    p.add_argument("--out", default="out/studies", help="folder of the databases, summaries and figures "
                                                      "(default out/studies)")
    p.add_argument("--size", type=int, default=None,
                   help="draws or seeds of the studies that have a size (model-error, seeds, friction-input)")
    p.add_argument("--tune-dir", default="out/tune", metavar="DIR",
                   help="claims: the equal-budget claims from the tuning databases here (ospnn tune --out; "
                        "default out/tune), read without running")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the existing Dask cluster at this scheduler address (tcp://host:port)")
    p.set_defaults(run=_cmd_study)

    p = sub.add_parser("export", help="write a controller and its velocity estimator as a standalone C99 package",
                       description="Write the controller (with its velocity estimator) as a self-contained C99 "
                                   "package: the API, CasADi's generated sources of the simulation loop's own "
                                   "Functions, the configuration's parameters, a Makefile and CMakeLists.txt, a "
                                   "C++17 wrapper, and a replay of a compiled-loop run that `make check` compares "
                                   "with no Python. See the README.md it writes.")
    p.add_argument("--controller", required=True, metavar="ID", help=f"one of {', '.join(CONTROLLERS)}")
    p.add_argument("--estimator", default=None, metavar="NAME",
                   help=f"velocity estimator, one of {', '.join(ESTIMATORS)} (default: the configuration's)")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name (realtime)")
    p.add_argument("--real", default="double", metavar="TYPE", help="double (default) or float")
    p.add_argument("--reference", default="builtin", metavar="KIND",
                   help="builtin (the configuration's circle, from t; default) or external (the caller supplies "
                        "the desired x, xdot, xddot each sample)")
    p.add_argument("--name", default=None, help="package name: files and C symbols ospnn_<name>_* "
                                                "(default <controller>_<estimator>)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: new, empty, or an earlier export (replaced atomically)")
    p.set_defaults(run=_cmd_export)

    p = sub.add_parser("native", help="build the native component now (otherwise built on first use)")
    p.set_defaults(run=_cmd_native)

    p = sub.add_parser("cache", help="print the cache folder and its size per kind of entry")
    p.add_argument("--json", action="store_true", help="print the figures as JSON (bytes)")
    p.set_defaults(run=_cmd_cache)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; return its exit status (see the module docstring)."""
    args = build_parser().parse_args(argv)  # a usage error exits 2 here, printed by argparse
    args.command_line = "ospnn " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    try:
        return args.run(args)
    except OspnnError as exc:
        # one line, whatever the message carries (a tool's stderr, a compiler's output)
        message = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        print(f"ospnn {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ospnn {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
