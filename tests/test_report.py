"""The PDF report: builds from a small fast configuration, is a valid PDF with an outline, carries
summary.json's Table 1 numbers as text, renders the typed inputs it is given, and says so
plainly when a section's input is missing."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import pinocchio as pin
import pytest
from pypdf import PdfReader
from result_keys import (
    BENCH_JSON, CROSSCHECK, MODEL_SUMMARY, REALTIME_JSON, REPORT_DATA_TOP, SUMMARY_JSON, VERIFY_JSON, key_paths,
    realtime_paths,
)

from ospnn.analysis.verify import run_verify, verdict
from ospnn.core.config import load_config
from ospnn.reports import Unavailable, build_report
from ospnn.reports import build as report_build
from ospnn.reports.build import build_report_with_inputs, _optional, output_paths
from ospnn.reports.discussion import discussion
from ospnn.reports.inputs import config_toml
from ospnn.reports.pdf import FigureStore, render
from ospnn.reports.sections import fmt, parameter_tables
from ospnn.sim.metrics import AXES, PAPER_TABLE1, PAPER_TABLE2, AxisErrors, RunMetrics
from ospnn.sim.study import RealtimeComparison
from ospnn.symbolic.description import SHIPPED_ROBOTS, load_description

FAST = {"trajectory": {"duration": 3.0, "nn_duration": 6.0}}
BENCH = (0.3, 0.02)  # simulated seconds: compiled loop, Python reference
SECTIONS = [
    "1 Build: versions and configuration", "2 The model", "3 Property verification and Lyapunov bounds",
    "4 Simulation (§4.1)", "5 Real-time emulation (§4.2)", "6 Performance", "7 Discussion",
]


def _exploding_verify(config, **kwargs):
    raise RuntimeError("verification exploded")


def _outline_titles(reader: PdfReader) -> list[str]:
    out = []

    def walk(items):
        for item in items:
            if isinstance(item, list):
                walk(item)
            else:
                out.append(item.title)
    walk(reader.outline)
    return out


def _text(reader: PdfReader) -> str:
    return "\n".join(page.extract_text() for page in reader.pages)


def _section(text: str, start: str, end: str) -> str:
    body = text.split("\n" + start + "\n", 1)[1]
    return body.split("\n" + end + "\n", 1)[0]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "r.pdf"
    config = load_config(overrides=FAST)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(report_build, "run_verify", _exploding_verify)  # the report calls it; here it fails
        path, inputs = build_report_with_inputs(config, out, bench_seconds=BENCH, bench_repeats=1, bench_sweep=(4, 0.2),
                              realtime=Unavailable.not_requested("real-time emulation"), crosscheck_states=20)
    return path, inputs, PdfReader(path)


def test_report_is_a_valid_pdf_with_outline(built):
    path, inputs, reader = built
    assert path.is_file() and path.read_bytes().startswith(b"%PDF")
    assert len(reader.pages) >= 6  # title + contents, model, simulation with figures, performance
    titles = _outline_titles(reader)
    for s in SECTIONS:
        assert s in titles
    assert "4.1 Table 1: maximum position error" in titles
    # the table of contents is on the first page; bookmarks open in the viewer
    assert "Contents" in reader.pages[0].extract_text()
    assert reader.trailer["/Root"]["/PageMode"] == "/UseOutlines"
    # no temporary file left beside it
    assert sorted(p.name for p in path.parent.iterdir() if ".tmp" in p.name) == []


def test_table1_numbers_equal_summary_json(built):
    path, inputs, reader = built
    summary = json.loads((output_paths(path)["simulate"] / "summary.json").read_text())
    page = next(p.extract_text() for p in reader.pages if "Table 1 analogue." in p.extract_text())
    table1 = page.split("4.1 Table 1: maximum position error", 1)[1].split("Table 1 analogue.", 1)[0]
    for a in AXES:
        row = next(line for line in table1.splitlines() if line.startswith(a.upper() + " "))
        expected = []
        for c in ("id", "pdg", "nn"):
            m = summary["controllers"][c]
            expected += [f"{m['max_abs_error_mm'][a]:.2f}", f"{m['steady_max_abs_error_mm'][a]:.2f}",
                         f"{PAPER_TABLE1[c][a]:.1f}"]
        assert row.split()[1:] == expected


def test_missing_inputs_are_stated_in_their_sections(built):
    _, inputs, reader = built
    assert isinstance(inputs.analysis, Unavailable) and isinstance(inputs.realtime, Unavailable)
    text = _text(reader)
    analysis = _section(text, SECTIONS[2], SECTIONS[3])
    assert "Not available:" in analysis
    assert "run_verify raised RuntimeError: verification exploded" in analysis.replace("\n", " ")
    realtime = _section(text, SECTIONS[4], SECTIONS[5])
    assert "Not available: real-time emulation was not requested" in realtime.replace("\n", " ")
    # and the discussion repeats it instead of inventing results
    assert "No real-time emulation results in this report" in text.replace("\n", " ")


def test_versions_config_file_and_data_beside_the_pdf(built):
    path, inputs, reader = built
    paths = output_paths(path)
    config = load_config(paths["config"])
    assert config.digest() == inputs.config.digest() == load_config(overrides=FAST).digest()
    first = reader.pages[1].extract_text()
    assert inputs.config.digest() in first and paths["config"].name in first
    for name in ("casadi", "pin (Pinocchio)", "numpy", "control", "gcc"):
        assert name in first
    data = json.loads(paths["data"].read_text())
    assert data["config_digest"] == config.digest()
    assert data["analysis"] == {"not_available": inputs.analysis.reason}
    assert data["realtime"] == {"not_available": inputs.realtime.reason}
    for q in ("M", "C", "g", "aba", "J", "Jdot"):
        assert data["crosscheck"]["quantities"][q]["max_rel_error"] < 1e-10
    # the keys other tools read are those of before the results were typed
    assert set(data) == REPORT_DATA_TOP
    assert key_paths(data["study"]) == SUMMARY_JSON
    assert data["study"]["config"] == config.to_dict()
    assert key_paths(data["bench"]) == BENCH_JSON
    assert key_paths(data["model_summary"]) == MODEL_SUMMARY
    assert key_paths(data["crosscheck"]) == CROSSCHECK
    assert data["study"] == json.loads(json.dumps(inputs.study.to_dict()))


def test_figures_are_vector_graphics(built):
    _, _, reader = built
    figure_pages = [p for p in reader.pages if "Figure 1." in p.extract_text() or "Figure 6.1." in p.extract_text()]
    assert figure_pages
    for page in figure_pages:
        text = page.extract_text()
        assert "time (s)" in text or "wall time per control step (µs)" in text  # axis text is text, not pixels
        xobjects = page["/Resources"].get("/XObject", {})
        assert all(xobjects[k].get_object().get("/Subtype") != "/Image" for k in xobjects)


@pytest.fixture(scope="module")
def verified():
    """A real verification of the fast configuration (sampling only: quick)."""
    return run_verify(load_config(overrides=FAST), samples=30, starts=0, keep_signals=True)


def test_provided_inputs_are_rendered(built, verified, tmp_path):
    path, inputs, _ = built
    ctrls = {c: dataclasses.replace(m, velocity_rms_error=0.01 * (i + 1))
             for i, (c, m) in enumerate(inputs.study.controllers.items())}
    realtime = RealtimeComparison(
        estimators={"diff-lpf": dataclasses.replace(inputs.study, estimator="diff-lpf", controllers=ctrls)},
        paper_table2_mm=PAPER_TABLE2, config_digest=inputs.config.digest())
    # make P3 fail and halve one fraction, as a verification could report
    props = dict(verified.properties, P3=dataclasses.replace(verified.properties["P3"], holds=False))
    holds, failures = verdict(props)
    analysis = dataclasses.replace(verified, properties=props, holds=holds, failures=failures,
                                   lyapunov=dataclasses.replace(verified.lyapunov, fraction_Z_within_bZ=0.5))
    out = build_report(inputs.config, tmp_path / "provided.pdf", study=(inputs.study, inputs.runs),
                       bench=inputs.bench, analysis=analysis, realtime=realtime, crosscheck_states=5)
    text = _text(PdfReader(out)).replace("\n", " ")
    assert "Not available" not in text
    assert "Table 2 analogue, velocity from diff-lpf." in text
    assert "Properties verified to hold: P1, P2, P4; not holding: P3." in text
    assert "50.0 % have ‖Z̃‖ ≤ b_Z̃" in text
    assert "P3: friction exceeds its bound" in text  # the failure, in the verification's further results
    kv_at_rate = dict(verified.linear.kv_limits.vs_rate)[verified.linear.configured.rate_hz]
    assert "kv_max" in text and fmt(kv_at_rate) in text
    assert "Figure 3.1." in text  # the bounds figure from the verification's own series
    # the provided results are the report's data, with the keys of before
    data = json.loads(output_paths(out)["data"].read_text())
    assert key_paths(data["analysis"]) == VERIFY_JSON
    assert data["analysis"]["properties"]["P3"]["holds"] is False and data["analysis"]["holds"] is False
    assert data["analysis"]["lyapunov"]["fraction_Z_within_bZ"] == 0.5
    assert realtime_paths(data["realtime"]) == REALTIME_JSON
    assert [m["velocity_rms_error"] for m in data["realtime"]["estimators"]["diff-lpf"]["controllers"].values()] \
        == pytest.approx([0.01, 0.02, 0.03])


def test_optional_input_becomes_unavailable_with_its_exception():
    timings: dict = {}
    assert _optional("x", "f", lambda: 42, timings) == 42 and timings["x"] >= 0

    def fails():
        raise ValueError("no region")
    got = _optional("y", "ospnn.analysis.verify.run_verify", fails, timings)
    assert got == Unavailable("ospnn.analysis.verify.run_verify raised ValueError: no region") and "y" in timings
    assert Unavailable.not_requested("z").reason == "z was not requested for this report"


def _urdf_text(mass_link2: str) -> str:
    text = SHIPPED_ROBOTS["puma560"].read_text()
    assert text.count('<mass value="17.4"/>') == 1
    return text.replace('<mass value="17.4"/>', f'<mass value="{mass_link2}"/>')


def test_parameter_tables_are_those_of_the_loaded_model(tmp_path):
    """A modified URDF still named puma560 shows its own parameters, as Pinocchio reads them."""
    urdf = tmp_path / "modified.urdf"
    urdf.write_text(_urdf_text("21.25"))
    description = load_description(urdf)
    assert description.name == "puma560"
    out = render(parameter_tables(description), tmp_path / "tables.pdf", FigureStore(), title="t", footer="f")
    lines = [line.split() for line in _text(PdfReader(out)).splitlines()]
    reference = pin.buildModelFromUrdf(str(urdf))  # Pinocchio's own reading of the file

    def shown(x: float) -> str:
        return fmt(0.0 if abs(x) < 1e-12 else float(x), 6)

    for j in range(1, reference.njoints):
        rows = [fields for fields in lines if fields and fields[0] == reference.names[j]]
        kinematics, inertial, drives = rows  # one row per table, in the order of the tables
        assert kinematics[1] == reference.names[reference.parents[j]]
        assert kinematics[3:6] == [shown(x) for x in reference.jointPlacements[j].translation]
        body = reference.inertias[j]
        assert inertial[1:5] == [shown(body.mass), *(shown(x) for x in body.lever)]
        assert inertial[5:8] == [shown(body.inertia[k, k]) for k in range(3)]
        assert drives[1:3] == [fmt(math.degrees(reference.lowerPositionLimit[j - 1])),
                               fmt(math.degrees(reference.upperPositionLimit[j - 1]))]
    assert [fields[1] for fields in lines if fields and fields[0] == "joint2"][1] == "21.25"


def test_config_toml_round_trips():
    config = load_config(overrides={"controllers": {"nn": {"kappa": 0.05}}, "simulation": {"torque_limit": [100.0] * 6},
                                    "trajectory": {"plane": "yz"}})
    path_text = config_toml(config)
    import tomllib

    from ospnn.core.config import config_from_dict
    assert config_from_dict(tomllib.loads(path_text)).digest() == config.digest()
    assert config.digest() in path_text


def _metrics(x, y, z, steady=None) -> RunMetrics:
    whole = AxisErrors(x, y, z)
    return RunMetrics(max_abs_error_mm=whole, steady_max_abs_error_mm=AxisErrors(*(steady or (x, y, z))),
                      rms_error_mm=whole, max_orientation_error_deg=x, max_abs_torque_Nm=(1.0,) * 6,
                      velocity_rms_error=0.0, diverged=False, status="completed", detail="", t_end_s=1.0, wall_s=0.1)


def test_discussion_follows_the_numbers(built):
    _, inputs, _ = built
    study = dataclasses.replace(inputs.study, controllers={
        "id": _metrics(1.0, 5.0, 2.0), "pdg": _metrics(10.0, 20.0, 6.0), "nn": _metrics(2.0, 1.0, 4.0, (0.5, 0.5, 0.5))})
    text = " ".join(discussion(study, None, None, None, PAPER_TABLE1, PAPER_TABLE2))
    assert re.search(r"whole run: X: inverse dynamics 1\.00 mm \(next NN controller 2\.00 mm, 2\.0× larger\)", text)
    assert "Y: NN controller 1.00 mm" in text
    assert "last period: X: NN controller 0.50 mm" in text
    # paper: X NN, Y ID, Z NN; ours (whole run): X ID, Y NN, Z ID
    assert "(whole run) matches the paper's on 0 of 3 axes" in text
    assert "(last period) matches the paper's on 2 of 3 axes" in text
    # NN last period 0.5 vs ID 1, 5, 2: within 2x on every axis; PD + gravity 10/1, 20/5, 6/2
    assert "comparable to inverse dynamics holds here on 3 of 3 axes" in text
    assert "PD + gravity is 3.0–10.0× worse than inverse dynamics" in text
