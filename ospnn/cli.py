"""The ``ospnn`` command line: ``ospnn model``, ``ospnn simulate``, ``ospnn bench``.

Exit status: 0 on success, 2 on bad input (a configuration, model or pose error, printed as
one line naming the offending value), 1 when a run diverged or a check failed.
"""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_model(args) -> int:
    from ospnn.config import load_config
    from symbolic.summary import model_summary, format_summary

    config = load_config(args.config)
    summary = model_summary(robot=args.urdf, config=config)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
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
    return parser


def main(argv: list[str] | None = None) -> int:
    from ospnn.config import ConfigError
    from symbolic import ModelError, ModelInputError, SingularPoseError
    from symbolic.native import NativeBuildError

    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ConfigError, ModelError, ModelInputError, SingularPoseError) as exc:
        print(f"ospnn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except NativeBuildError as exc:
        print(f"ospnn {args.command}: native component: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
