"""``ospnn report``'s output: one PDF of the findings, with the configuration and every number beside it.

:func:`write_report` renders a :class:`~ospnn.analysis.findings.Findings` (computed by
:func:`ospnn.analysis.findings.collect_findings`: the report renders, it does not compute).
Beside ``<name>.pdf`` it writes ``<name>.config.toml`` (the full resolved configuration) and
``<name>.data.json`` (every number in the report); the main job writes the §4.1 run's outputs to
``<name>-simulate/``, the §4.2 emulation's to ``<name>-realtime/`` and the studies' databases to
``<name>-studies/`` (:func:`output_paths`).
"""

from __future__ import annotations

import datetime as _dt
import json
import time
from dataclasses import dataclass
from pathlib import Path

from ospnn.analysis.findings import Findings
from ospnn.core import progress
from ospnn.core.cache import write_atomic
from ospnn.core.results import Unavailable, to_data
from ospnn.reports.provenance import versions

DEFAULT_OUT = Path("out") / "report" / "ospnn-report.pdf"
"""Default output, relative to the current directory (like ``out/simulate`` and ``out/verify``)."""
TITLE = "Operational-space NN adaptive motion control: ospnn report"


@dataclass(frozen=True)
class ReportInputs:
    """What the sections render: the findings, and when and with what the report was built."""

    findings: Findings
    """Everything computed."""
    date: str
    """Build time (UTC), as printed."""
    versions: dict
    """Component -> version (:func:`ospnn.reports.provenance.versions`)."""
    paths: dict
    """The output files (:func:`output_paths`)."""


def output_paths(out_pdf: Path) -> dict[str, Path]:
    """The report's files and folders: ``pdf``, ``config``, ``data``, ``simulate``, ``realtime``, ``studies``,
    ``tune`` (the equal-budget tuning's databases, tuned scenarios and figures)."""
    out_pdf = Path(out_pdf).resolve()
    return {
        "pdf": out_pdf,
        "config": out_pdf.with_name(out_pdf.stem + ".config.toml"),
        "data": out_pdf.with_name(out_pdf.stem + ".data.json"),
        "simulate": out_pdf.with_name(out_pdf.stem + "-simulate"),
        "realtime": out_pdf.with_name(out_pdf.stem + "-realtime"),
        "studies": out_pdf.with_name(out_pdf.stem + "-studies"),
        "tune": out_pdf.with_name(out_pdf.stem + "-tune"),
    }


def report_data(inp: ReportInputs, timings: dict) -> dict:
    """The report's ``.data.json``: every number it shows, each part's JSON structure."""
    from ospnn.reports.comparison import study_data

    f = inp.findings
    studies = f.studies if isinstance(f.studies, Unavailable) else {name: study_data(s) for name, s in f.studies.items()}
    return to_data({
        "date": inp.date,
        "versions": inp.versions,
        "config_digest": f.config.digest(),
        "config_file": inp.paths["config"],
        "model_summary": f.model_summary,
        "crosscheck": f.crosscheck,
        "analysis": f.analysis,
        "study": f.tracking,
        "realtime": f.realtime,
        "bench": f.bench,
        "studies": studies,
        "tuning": f.tuning,
        "claims": f.claims,
        "timings_s": timings,
    })


def write_report(findings: Findings, out_pdf: str | Path = DEFAULT_OUT) -> ReportInputs:
    """Write the configuration, the data and the PDF of ``findings`` (each atomically).

    Returns
    -------
    ReportInputs
        What was rendered, with the output paths (``paths["pdf"]``, ``["config"]``, ``["data"]``).
    """
    from ospnn.reports import pdf
    from ospnn.reports.sections import robot_name, story

    start = time.perf_counter()
    inp = ReportInputs(findings=findings, date=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                       versions=versions(), paths=output_paths(Path(out_pdf)))
    paths = inp.paths
    write_atomic(paths["config"], findings.config.to_toml())
    layout = time.perf_counter()
    with progress.step("laying out the PDF"):
        flow, store = story(inp)
        commit = inp.versions.get("ospnn commit")  # absent when not run from a checkout
        build = f"commit {commit.split()[0][:10]}" if commit else f"ospnn {inp.versions.get('ospnn', '')}".strip()
        footer = f"ospnn report · configuration {findings.config.digest()} · {build} · {inp.date}"
        pdf.render(flow, paths["pdf"], store, title=TITLE.replace("control:", f"control of the {robot_name(inp)}:"),
                   footer=footer)
    timings = {**findings.timings, "PDF layout": time.perf_counter() - layout}
    write_atomic(paths["data"], json.dumps(report_data(inp, timings), indent=2))
    progress.report(f"report written in {time.perf_counter() - start:.1f} s: {paths['pdf']}")
    return inp
