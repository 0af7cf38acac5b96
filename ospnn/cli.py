"""The ``ospnn`` command line: ``ospnn model``, ``ospnn simulate``, ``ospnn bench``.

Exit status: 0 on success, 2 on bad input (a configuration, model or pose error, printed as
one line naming the offending value), 1 when a run diverged or a check failed.
"""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_model(args) -> int:
    from ospnn.core.config import load_config
    from ospnn.symbolic.summary import model_summary, format_summary

    config = load_config(args.config)
    summary = model_summary(robot=args.urdf, config=config)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
    return 0


def _cmd_report(args) -> int:
    from ospnn.reports import main_report

    return main_report(args.config, args.out)


def _cmd_verify(args) -> int:
    from ospnn.analysis.verify import main_verify

    return main_verify(args)


def _cmd_native(args) -> int:
    from ospnn.symbolic import native

    binary = native.ensure_built()
    print(binary)
    return 0


def _cmd_simulate(args) -> int:
    from ospnn.core.config import load_config
    from ospnn.sim.metrics import PAPER_TABLE1, PAPER_TABLE2, table1_text
    from ospnn.sim.study import REALTIME_ESTIMATORS, run_realtime, run_study

    overrides = {"sensing": {"estimator": args.estimator}} if args.estimator not in (None, "all") else None
    config = load_config(args.config, overrides)
    controllers = ("id", "pdg", "nn") if args.controller == "all" else (args.controller,)
    realtime = config.sensing.estimator != "ideal" or args.estimator == "all"
    paper, title = (PAPER_TABLE2, "Table 2") if realtime else (PAPER_TABLE1, "Table 1")
    if args.estimator == "all":
        result = run_realtime(config, REALTIME_ESTIMATORS, controllers, args.out)
        summaries = result["estimators"]
    else:
        summary, _ = run_study(config, controllers, args.out)
        summaries = {config.sensing.estimator: summary}
    diverged = False
    for est, summary in summaries.items():
        label = f"{title} analogue" + (f", velocity estimator {est}" if realtime else "")
        print(table1_text(summary["controllers"], paper, label))
        vel = ", ".join(f"{c} {m['velocity_rms_error']:.4f}" for c, m in summary["controllers"].items())
        print(f"velocity RMS error (rad/s): {vel}")
        diverged |= any(m["diverged"] for m in summary["controllers"].values())
    print(f"outputs in {args.out}")
    return 1 if diverged else 0



def _cmd_bench(args) -> int:
    from ospnn.core.config import load_config
    from ospnn.sim.bench import format_bench, run_bench

    result = run_bench(load_config(args.config))
    print(json.dumps(result, indent=2) if args.json else format_bench(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ospnn",
        description="Operational-space NN adaptive motion control: models, simulation, analysis.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="derive (or load) the symbolic model and print its summary")
    p.add_argument("--urdf", default=None, help="URDF file (default: the configured robot, puma560)")
    p.add_argument("--config", default=None, help="TOML configuration file")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=_cmd_model)

    p = sub.add_parser("simulate", help="the simulation study of section 4.1 (Table 1, Figs. 1-2)")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name (realtime)")
    p.add_argument("--controller", default="all", choices=("id", "pdg", "nn", "all"))
    p.add_argument("--estimator", default=None,
                   choices=("ideal", "diff-lpf", "kalman", "model-observer", "all"),
                   help="velocity estimator (default: the configuration's); 'all' compares the "
                        "three real-time estimators")
    p.add_argument("--out", default="out/simulate", help="output folder (default out/simulate)")
    p.set_defaults(run=_cmd_simulate)

    p = sub.add_parser("bench", help="benchmark the compiled loop against the Python reference")
    p.add_argument("--config", default=None, help="TOML configuration file")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(run=_cmd_bench)

    p = sub.add_parser("report", help="build the PDF report (default reports/out/ospnn-report.pdf)")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name")
    p.add_argument("--out", default=None, help="output PDF (default reports/out/ospnn-report.pdf)")
    p.set_defaults(run=_cmd_report)

    p = sub.add_parser("verify", help="properties P1-P4, Lyapunov bounds (56-57), linear analyses")
    p.add_argument("--config", default=None, help="TOML configuration file or a shipped scenario name")
    p.add_argument("--region", default="default", choices=("default", "box"),
                   help="the tube the default trajectory sweeps, or a joint box away from singularities")
    p.add_argument("--json", default=None, help="write the results as JSON to this file")
    p.add_argument("--out", default="out/verify", help="folder for the plots (default out/verify)")
    p.add_argument("--samples", type=int, default=None, help="samples of the region (default 2000)")
    p.add_argument("--seed", type=int, default=None, help="sampling seed (default 0)")
    p.set_defaults(run=_cmd_verify)

    p = sub.add_parser("native", help="build the native component now (otherwise built on first use)")
    p.set_defaults(run=_cmd_native)
    return parser


def main(argv: list[str] | None = None) -> int:
    from ospnn.core.config import ConfigError
    from ospnn.symbolic import ModelError, ModelInputError, SingularPoseError
    from ospnn.symbolic.native import NativeBuildError
    from ospnn.sim.scenario import ScenarioError
    from ospnn.codegen.pipeline import CodegenError

    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ConfigError, ModelError, ModelInputError, SingularPoseError, ScenarioError) as exc:
        print(f"ospnn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (NativeBuildError, CodegenError) as exc:
        print(f"ospnn {args.command}: build: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
