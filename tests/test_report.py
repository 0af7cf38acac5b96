"""The PDF report: summary first (Tables 1 and 2 beside the paper's, the claims, a key figure), one
body section per question, the raw results in an appendix last; every figure placed; a missing
input stated in one line; builds for the PUMA and for a second robot."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
from pypdf import PdfReader
from conftest import synthetic_bench
from result_keys import (
    BENCH_JSON, CROSSCHECK, MODEL_SUMMARY, REALTIME_JSON, REPORT_DATA_TOP, SUMMARY_JSON, VERIFY_JSON, key_paths,
    realtime_paths,
)

from ospnn.analysis.claims import Claim
from ospnn.analysis.verify import verdict
from ospnn.core.config import load_config, with_scenario
from ospnn.analysis import findings as findings_module
from ospnn.analysis.findings import OBSERVER_LABEL, _optional, collect_findings
from ospnn.core.results import Unavailable
from ospnn.reports import comparison as rstudies
from ospnn.reports.build import output_paths, write_report
from ospnn.reports.discussion import discussion
from ospnn.reports.pdf import FigureStore, figure_block, para, render
from ospnn.reports.sections import fmt, num, parameter_tables, retuned_gains_line
from ospnn.sim.metrics import AXES, PAPER_TABLE1, PAPER_TABLE2, AxisErrors, RunMetrics
from ospnn.sim.tracking import RealtimeSummary
from ospnn.sim.comparison import STUDIES, StudyResult
from ospnn.symbolic.description import SHIPPED_ROBOTS, load_description

FAST = {"trajectory": {"duration": 3.0, "nn_duration": 6.0}}
BODY = [
    "1 The model", "2 Properties P1–P4", "3 Lyapunov bounds (55)–(57) and how tight they are",
    "4 The sampled inverse-dynamics loop", "5 Simulation (§4.1)", "6 Studies",
    "7 Real time (§4.2), every velocity estimator", "8 Performance", "9 Discussion",
]
OUTLINE = ["Summary", *BODY, "Appendix: raw results"]
STEADY = [f"steady_max_abs_error_mm_{a}" for a in "xyz"]


# ----------------------------------------------------------------------------- synthetic inputs


def _row(key, controller, level, **axes) -> dict:
    row = {"run_key": key, "controller": controller, **axes, "status": "completed", "diverged": False, "detail": "",
           "max_orientation_error_deg": 0.1, "wall_s": 0.5, "config_digest": "0123456789ab"}
    for i, a in enumerate("xyz"):
        row[f"steady_max_abs_error_mm_{a}"] = level * (1 + 0.1 * i)
        row[f"max_abs_error_mm_{a}"] = 2 * level * (1 + 0.1 * i)
        row[f"rms_error_mm_{a}"] = 0.5 * level
    return row


def _study(name, rows, axes) -> StudyResult:
    frame = pd.DataFrame(rows)
    done = int((frame["status"] == "completed").sum())
    return StudyResult(name=name, title=f"Study {name}", question=f"What does {name} change?",
                       db=Path(f"/nonexistent/{name}.sqlite"), frame=frame, axes=tuple(axes), runs=len(frame),
                       completed=done, wall_s=1.5, size=None)


def fake_studies(leave_out: str = "seeds") -> dict[str, StudyResult]:
    """Small synthetic studies of the shapes the real ones have (one left out)."""
    base = {"id": 0.4, "pdg": 3.0, "nn": 0.6}
    rows = [_row(f"p{m}{c}", c, base[c] * (1 + m), **{"plant.payload.mass": float(m)})
            for m in (0, 1, 2) for c in base]
    out = {"payload": _study("payload", rows, ["plant.payload.mass"])}
    rows = [_row(f"m{s}{k}{c}", c, base[c] * (1 + s * (k + 1)), **{"model_error.relative_std": s,
                                                                   "model_error.seed": k})
            for s in (0.1, 0.3) for k in range(3) for c in base]
    rows[-1].update(status="diverged at t = 2 s", diverged=True, steady_max_abs_error_mm_x=1e9)
    out["model-error"] = _study("model-error", rows, ["model_error.relative_std", "model_error.seed"])
    rows = [_row(f"a{v}", "nn", 0.6 * (i + 1), variant=v)
            for i, v in enumerate(("learning", "second-layer-only", "fixed-feedback"))]
    rows.append(_row("apdg", "pdg", 3.0, variant="learning"))
    out["ablation"] = _study("ablation", rows, ["variant"])
    rows = [_row(f"s{k}", "nn", 0.5 + 0.01 * k, **{"controllers.nn.seed": k}) for k in range(5)]
    out["seeds"] = _study("seeds", rows, ["controllers.nn.seed"])
    rows = [_row(f"r{v}{e}{c}", c, base[c] * 3, variant=v, **{"sensing.estimator": e})
            for v in ("exact", "payload-2kg") for e in ("diff-lpf", "kalman") for c in base]
    out["realtime"] = _study("realtime", rows, ["variant", "sensing.estimator"])
    out.pop(leave_out, None)
    return out


CLAIMS = (
    Claim("nn-near-id", "The NN controller tracks about as well as inverse dynamics.", "paper §4.1",
          "max over x, y, z of NN / inverse dynamics, last period <= 2", "1.4x (y)", True, {"ratio": 1.4}),
    Claim("pdg-worse", "PD + gravity is several times worse.", "paper §4.1, Table 1",
          "PD + gravity / inverse dynamics, last period >= 3", "2.1x (z)", False, {"ratio": 2.1}),
    Claim("observer", "The observer restores learning in real time.", "ours",
          "NN with the observer completes", "not available: study realtime missing", None, {}),
)


def _exploding_verify(config, **kwargs):
    raise RuntimeError("verification exploded")


def _outline(reader: PdfReader) -> list[tuple[int, str]]:
    """(level, title) of every outline entry, in order."""
    out = []

    def walk(items, level):
        for item in items:
            if isinstance(item, list):
                walk(item, level + 1)
            else:
                out.append((level, item.title))
    walk(reader.outline, 0)
    return out


def _page_of(reader: PdfReader, title: str) -> int:
    def walk(items):
        for item in items:
            if isinstance(item, list):
                found = walk(item)
                if found is not None:
                    return found
            elif item.title == title:
                return reader.get_destination_page_number(item)
        return None
    return walk(reader.outline)


def _text(reader: PdfReader, pages=None) -> str:
    pages = reader.pages if pages is None else [reader.pages[i] for i in pages]
    return "\n".join(page.extract_text() for page in pages)


def _section(text: str, start: str, end: str) -> str:
    body = text.split("\n" + start + "\n", 1)[1]
    return body.split("\n" + end + "\n", 1)[0]


def build_report_with_inputs(config, out, **parts):
    """The main job as ``ospnn report`` runs it: the findings, then the report; (pdf, ReportInputs)."""
    paths = output_paths(out)
    found = collect_findings(config, simulate_dir=paths["simulate"], realtime_dir=paths["realtime"],
                             studies_dir=paths["studies"], **parts)
    report = write_report(found, out)
    return report.paths["pdf"], report


def build_report(config, out, **parts):
    return build_report_with_inputs(config, out, **parts)[0]


def tiny_tuning(folder: Path) -> dict:
    """A real equal-budget tuning, tiny: the three controllers, 3 trials each of 0.5 s runs on the
    PUMA (ideal), one held-out case; the report's ``tuning`` part."""
    from ospnn.sim.tune import load_tune_spec, run_tune

    spec = dataclasses.replace(load_tune_spec(), budget=3, batch=3, startup_trials=3, duration=0.5,
                               held_out=load_tune_spec().held_out[2:3])
    result = run_tune(spec, load_config(), "ideal", db=folder / "puma560-ideal.sqlite", workers=2, show_progress=False)
    return {"puma560/ideal": result}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "r.pdf"
    config = load_config(overrides=FAST)
    tuning = tiny_tuning(tmp_path_factory.mktemp("tune"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(findings_module, "run_verify", _exploding_verify)  # the main job calls it; here it fails
        path, inputs = build_report_with_inputs(
            config, out, bench=synthetic_bench(), realtime=Unavailable.not_requested("real-time emulation"),
            crosscheck_states=20, studies=fake_studies(), claims=CLAIMS, tuning=tuning)
    return path, inputs, PdfReader(path)


def test_the_equal_budget_section_shows_the_tuning(built):
    """Its convergence figure, the training and held-out table with each controller's best trial's
    figures as the result holds them, the tuned gains beside the shipped and model-derived ones."""
    path, inputs, reader = built
    text = " ".join(_text(reader).split())
    t = inputs.findings.tuning["puma560/ideal"]
    assert "At equal tuning budget" in text and "Best of 3 trials per controller" in text
    assert "Figure 6.T1." in text and "Table 6.T1." in text and "Table 6.T2." in text
    for c, tc in t.controllers.items():
        if tc.best_mm is not None:
            assert f"{tc.best_mm:.3g}" in text or f"{tc.best_mm:.2f}" in text, c
    row = "puma560, ideal trials (failed) " + " ".join(f"{x.trials} ({x.failed})" for x in t.controllers.values())
    assert row in text
    data = json.loads(output_paths(path)["data"].read_text())
    assert set(data["tuning"]) == {"puma560/ideal"} and data["tuning"]["puma560/ideal"]["budget"] == 3


# ----------------------------------------------------------------------------- outline and summary


def test_outline_is_summary_first_body_then_appendix_last(built):
    path, inputs, reader = built
    assert path.is_file() and path.read_bytes().startswith(b"%PDF")
    top = [title for level, title in _outline(reader) if level == 0]
    assert top == OUTLINE
    assert _page_of(reader, "Summary") == 0
    # the body is about a dozen pages; the appendix starts on a page of its own, after it
    assert _page_of(reader, "Appendix: raw results") - _page_of(reader, "1 The model") <= 13
    assert reader.trailer["/Root"]["/PageMode"] == "/UseOutlines"
    contents = _text(reader, [0, 1])
    assert "Contents" in contents and "9 Discussion" in contents
    assert sorted(p.name for p in path.parent.iterdir() if ".tmp" in p.name) == []


def test_summary_holds_table1_and_the_claims(built):
    path, inputs, reader = built
    summary_json = json.loads((output_paths(path)["simulate"] / "summary.json").read_text())
    pages = _text(reader, [0, 1])
    table1 = pages.split("Table S1. §4.1 simulation against the paper's Table 1", 1)[1].split("Table S1.", 1)[0]
    for a in AXES:
        row = next(line for line in table1.splitlines() if line.startswith(a.upper() + " "))
        expected = []
        for c in ("id", "pdg", "nn"):
            m = summary_json["controllers"][c]
            expected += [f"{m['max_abs_error_mm'][a]:.2f}", f"{m['steady_max_abs_error_mm'][a]:.2f}",
                         f"{PAPER_TABLE1[c][a]:.1f}"]
        assert row.split()[1:] == expected
    flat = pages.replace("\n", " ")
    assert "Table S3." in flat and "1 hold, 1 fail, 1 undecided" in flat
    for claim in CLAIMS:
        assert claim.value.split()[0] in flat
    assert re.search(r"1\.4x \(y\)\s+holds", flat) and re.search(r"2\.1x \(z\)\s+fails", flat)
    # Table 2 needs the real-time emulation: the summary says it is missing, in one line
    assert "Not available: Table S2 (§4.2): real-time emulation was not requested for this report" in flat
    assert "Figure S1." in flat


def test_every_figure_is_placed_and_vector(built, tmp_path):
    _, inputs, reader = built
    text = _text(reader).replace("\n", " ")
    for label in ("Figure S1.", "Figure 1.1.", "Figure 5.1", "Figure 5.2", "Figure 8.1."):
        assert label in text
    for k, name in enumerate(STUDIES, start=1):  # one figure per study present, in the order of STUDIES
        if name in inputs.findings.studies:
            assert f"Figure 6.{k}." in text
    figure_pages = [p for p in reader.pages if "Figure 1.1." in p.extract_text() or "Figure 8.1." in p.extract_text()]
    assert figure_pages
    for page in figure_pages:
        page_text = page.extract_text()
        assert "x (m)" in page_text or "wall time per control period (µs)" in page_text  # axis text is text
        xobjects = page["/Resources"].get("/XObject", {})
        assert all(xobjects[k].get_object().get("/Subtype") != "/Image" for k in xobjects)
    # a figure the layout never places is an error, not a silent blank
    import matplotlib.figure
    store = FigureStore()
    figure_block(store, "lost", matplotlib.figure.Figure(figsize=(2, 1)), "lost")
    with pytest.raises(RuntimeError, match="figures not placed by the layout: \\['lost'\\]"):
        render([para("no figure here")], tmp_path / "x.pdf", store, title="t", footer="f")


def test_missing_inputs_are_stated_in_one_line(built):
    _, inputs, reader = built
    assert isinstance(inputs.findings.analysis, Unavailable) and isinstance(inputs.findings.realtime, Unavailable)
    text = _text(reader)
    reason = "Not available: ospnn.analysis.verify.run_verify raised RuntimeError: verification exploded"
    for start, end in zip(BODY[1:4], BODY[2:5]):
        section = " ".join(_section(text, start, end).split())
        assert section == reason
    realtime = " ".join(_section(text, BODY[6], BODY[7]).split())
    reason = "Not available: real-time emulation was not requested for this report"
    # a figure stamped on the same page extracts after the page's text: no further sentence of the section
    assert realtime.startswith(reason) and not re.search(r"[a-z]\. [A-Z]", realtime[len(reason):]), realtime
    # a study left out of the inputs: its subsection is the heading and one line
    k = STUDIES.index("seeds") + 1
    seeds = _section(text, f"6.{k} seeds", f"6.{k + 1} Study {STUDIES[k]}" if k < len(STUDIES) and
                     STUDIES[k] in inputs.findings.studies else f"6.{k + 1} {STUDIES[k]}")
    assert " ".join(seeds.split()) == "Not available: study 'seeds' is not in this report"
    # and the discussion repeats it instead of inventing results
    assert "No real-time emulation results in this report" in text.replace("\n", " ")


def test_numbers_carry_sensible_significant_figures(built):
    _, _, reader = built
    text = _text(reader)
    assert not re.findall(r"\d\.\d{7,}", text)  # no 3338.315104855495
    assert num(3338.315104855495) == "3338" and num(0.0123456) == "0.0123" and num(12.3456) == "12.3"
    assert num(2.5e7) == "2.50e+07" and num(None) == "–" and num(float("inf")) == "∞"


def test_versions_config_file_and_data_beside_the_pdf(built):
    path, inputs, reader = built
    paths = output_paths(path)
    config = load_config(paths["config"])
    assert config.digest() == inputs.findings.config.digest() == load_config(overrides=FAST).digest()
    assert inputs.findings.config.digest() in reader.pages[0].extract_text()
    appendix = _text(reader, range(_page_of(reader, "Appendix: raw results"), len(reader.pages)))
    assert paths["config"].name in appendix
    for name in ("casadi", "pin (Pinocchio)", "numpy", "control", "gcc", "controllers.nn.kappa"):
        assert name in appendix
    data = json.loads(paths["data"].read_text())
    assert data["config_digest"] == config.digest()
    assert data["analysis"] == {"not_available": inputs.findings.analysis.reason}
    assert data["realtime"] == {"not_available": inputs.findings.realtime.reason}
    for q in ("M", "C", "g", "aba", "J", "Jdot"):
        assert data["crosscheck"]["quantities"][q]["max_rel_error"] < 1e-10
    # the keys other tools read are those of before, plus the studies and the claims
    assert set(data) == REPORT_DATA_TOP | {"studies", "claims", "tuning"}
    assert key_paths(data["study"]) == SUMMARY_JSON
    assert data["study"]["config"] == config.to_dict()
    assert key_paths(data["bench"]) == BENCH_JSON
    assert key_paths(data["model_summary"]) == MODEL_SUMMARY
    assert key_paths(data["crosscheck"]) == CROSSCHECK
    assert data["claims"] == [json.loads(json.dumps(c.to_dict())) for c in CLAIMS]
    studies = data["studies"]
    assert set(studies) == set(inputs.findings.studies)
    me = studies["model-error"]
    assert (me["runs"], me["completed"], me["db"]) == (18, 17, "/nonexistent/model-error.sqlite")
    nn_03 = next(r for r in me["summary"] if r["controller"] == "nn" and r["model_error.relative_std"] == 0.3)
    # the diverged run is counted, not averaged: medians over the two completed seeds (1.4x, 1.9x of 0.6 mm, z axis)
    assert (nn_03["runs"], nn_03["completed"], nn_03["diverged"]) == (3, 2, 1)
    assert nn_03["median_steady_mm"] == pytest.approx(np.median([0.6 * 1.3 * 1.2, 0.6 * 1.6 * 1.2]))


# ----------------------------------------------------------------------------- given inputs


@pytest.fixture(scope="module")
def verified(default_verification):
    """A real verification: the suite's one at the defaults (conftest)."""
    return default_verification


def test_provided_inputs_are_rendered(built, verified, tmp_path):
    path, inputs, _ = built
    ctrls = {c: dataclasses.replace(m, velocity_rms_error=0.01 * (i + 1))
             for i, (c, m) in enumerate(inputs.findings.tracking.controllers.items())}
    realtime = RealtimeSummary(
        estimators={"diff-lpf": dataclasses.replace(inputs.findings.tracking, estimator="diff-lpf", controllers=ctrls),
                    OBSERVER_LABEL: dataclasses.replace(inputs.findings.tracking, estimator="model-observer", controllers=ctrls)},
        paper_table2_mm=PAPER_TABLE2, config_digest=inputs.findings.config.digest())
    props = dict(verified.properties, P3=dataclasses.replace(verified.properties["P3"], holds=False))
    holds, failures = verdict(props)
    analysis = dataclasses.replace(verified, properties=props, holds=holds, failures=failures,
                                   lyapunov=dataclasses.replace(verified.lyapunov, bounds=dataclasses.replace(
                                       verified.lyapunov.bounds, fraction_Z_within_bZ=0.5)))
    out = build_report(inputs.findings.config, tmp_path / "provided.pdf", tracking=(inputs.findings.tracking, inputs.findings.runs),
                       bench=inputs.findings.bench, analysis=analysis, realtime=realtime, crosscheck_states=5,
                       studies=fake_studies(leave_out="none"), claims=CLAIMS, tuning=inputs.findings.tuning)
    reader = PdfReader(out)
    text = _text(reader).replace("\n", " ")
    given = fake_studies(leave_out="none")
    missing = [n for n in STUDIES if n not in given]
    assert re.findall(r"Not available: study '([a-z-]+)' is not in this report", text) == missing
    assert text.count("Not available") == len(missing)
    summary = _text(reader, [0, 1])
    table2 = summary.split("Table S2. §4.2 real time (diff-lpf) against the paper's Table 2", 1)[1]
    x_row = next(line for line in table2.splitlines() if line.startswith("X "))
    assert x_row.split()[1:4] == [f"{ctrls['id'].max_abs_error_mm.x:.2f}", f"{ctrls['id'].steady_max_abs_error_mm.x:.2f}",
                                  f"{PAPER_TABLE2['id'].x:.1f}"]
    assert "P1, P2, P4 hold over the region 'default'; P3 fail" in text
    assert "holds for 50.0 %" in text  # b_Z̃, from the given fraction
    assert "Figure 3.1." in text and "Figure 4.1." in text and "Figure 4.2." in text  # bounds, Bode, Kv curve
    th = verified.theorem  # issue 20: the theorem where it can fail, with its figures
    assert "3.5 The theorem where it can fail" in text and all(f"Table 3.{k}." in text for k in (5, 6, 7, 8))
    assert f"Over the region ‖w‖ reaches {num(th.region.wM_region)}" in text
    assert ("a counterexample to (55)" if th.search.counterexample else "No counterexample in") in text
    linear = verified.linear
    assert f"GM {num(linear.id_loop.margins.gain_margin_db, 2)} dB" in text
    assert f"from {num(linear.kv_limits.no_filter_at_rate)} to {num(linear.kv_limit_realtime_filter)} 1/s" in text
    assert "Table 7.1." in text and "model-observer, retuned NN gains" in text
    assert "F 10× lower, G 5× lower, κ 3.3× higher" in text
    data = json.loads(output_paths(out)["data"].read_text())
    assert key_paths(data["analysis"]) == VERIFY_JSON
    assert data["analysis"]["properties"]["P3"]["holds"] is False and data["analysis"]["holds"] is False
    assert realtime_paths(data["realtime"]) == REALTIME_JSON


def test_the_report_builds_for_a_second_robot(built, tmp_path):
    """The UR5: its own title, parameter tables and pose picture, from its model."""
    _, inputs, _ = built
    config = load_config("ur5", overrides=FAST)
    unavailable = Unavailable.not_requested("this input")
    out, inp = build_report_with_inputs(config, tmp_path / "ur5.pdf", bench=inputs.findings.bench, analysis=unavailable,
                                        realtime=unavailable, studies=unavailable, claims=unavailable,
                                        tuning=unavailable, crosscheck_states=5, controllers=("id",))
    reader = PdfReader(out)
    text = _text(reader)
    assert "of the UR5" in reader.pages[0].extract_text().replace("\n", " ")
    assert "PUMA 560 at its nominal pose" not in text.replace("\n", " ")
    assert "The UR5 at its nominal pose" in text.replace("\n", " ")
    names = [inp.findings.description.pin_model.names[j] for j in range(1, inp.findings.description.pin_model.njoints)]
    assert all(name in text for name in names) and "shoulder" in " ".join(names)
    assert [title for level, title in _outline(reader) if level == 0] == OUTLINE


# ----------------------------------------------------------------------------- pieces


def test_study_summaries_and_answers():
    s = fake_studies()["payload"]
    rows = rstudies.summary_rows(s)
    assert [(r.group["plant.payload.mass"], r.controller) for r in rows][:3] == [(0.0, "id"), (0.0, "pdg"), (0.0, "nn")]
    assert rows[0].median_steady_mm == pytest.approx(0.4 * 1.2)  # worst axis: z
    assert rstudies.shape(s) == ("line", "plant.payload.mass")
    # the study's own answer, with verbs that follow the numbers (the fake NN triples: it does not "stay")
    assert rstudies.answer(s).startswith("From 0 to 2 kg, which no model knows of, inverse dynamics' worst-axis "
                                         "error in the last period grows from 0.48 mm to 1.44 mm")
    assert "the NN's grows from 0.72 mm to 2.16 mm." in rstudies.answer(s)
    assert "learns" not in rstudies.answer(s)
    assert rstudies.shape(fake_studies()["model-error"]) == ("box", "model_error.relative_std")
    assert rstudies.answer(fake_studies()["model-error"]).startswith(
        "Inverse dynamics loses accuracy: its median worst-axis error in the last period goes from 0.576 mm at 10 %")
    assert "1 of 18 runs did not complete or diverged" in rstudies.generic_answer(fake_studies()["model-error"])
    ablation = fake_studies()["ablation"]
    assert rstudies.shape(ablation) == ("bars", None)
    assert rstudies.answer(ablation) == (
        "Without learning (F = G = 0) the NN's fixed feedback Kv r alone reaches 2.16 mm; with only the second "
        "layers learning (G = 0) it reaches 1.44 mm, with both 0.72 mm, against PD + gravity's 3.6 mm.")
    assert rstudies.generic_answer(ablation).startswith(
        "Lowest median worst-axis error in the last period: NN (learning), 0.72 mm")
    realtime = fake_studies()["realtime"]
    assert rstudies.answer(realtime, {"nn": 0.5}).startswith("Yes. At the gains the real-time setting forces, the NN's "
                                                            "worst-axis error in the last period is 2.16 mm")
    assert rstudies.answer(realtime, {"nn": 2.0}).startswith("Not by 2x or more.")


def test_retuned_gains_line_says_how_the_observer_gains_differ():
    config = load_config()
    line = retuned_gains_line(config, with_scenario(config, "realtime-observer-retuned"))
    assert line.startswith("F 10× lower, G 5× lower, κ 3.3× higher")
    assert "on 1 of 6 entries" in line  # Kv changes on z only
    assert retuned_gains_line(config, config) == "the §4.1 gains"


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
    path_text = config.to_toml()
    import tomllib

    from ospnn.core.config import config_from_dict
    assert config_from_dict(tomllib.loads(path_text)).digest() == config.digest()
    assert config.digest() in path_text


def _metrics(x, y, z, steady=None) -> RunMetrics:
    whole = AxisErrors(x, y, z)
    return RunMetrics(max_abs_error_mm=whole, steady_max_abs_error_mm=AxisErrors(*(steady or (x, y, z))),
                      rms_error_mm=whole, max_orientation_error_deg=x, max_abs_torque_Nm=(1.0,) * 6,
                      velocity_rms_error=0.0, diverged=False, status="completed", detail="", t_end_s=1.0, wall_s=0.1)


def test_discussion_is_grouped_by_claim_and_follows_the_numbers(built):
    _, inputs, reader = built
    study = dataclasses.replace(inputs.findings.tracking, controllers={
        "id": _metrics(1.0, 5.0, 2.0), "pdg": _metrics(10.0, 20.0, 6.0), "nn": _metrics(2.0, 1.0, 4.0, (0.5, 3.0, 0.5))})
    inp = SimpleNamespace(findings=SimpleNamespace(
        tracking=study, realtime=Unavailable("no rt"), analysis=Unavailable("no verification"),
        studies=Unavailable("no studies"), claims=CLAIMS, bench=None))
    paragraphs = dict(discussion(inp))
    tracking = " ".join(paragraphs["Tracking in simulation (§4.1)"])
    # NN's worst last-period axis is y (3.0 mm) against ID's 5.0 mm there; PD + gravity's worst 20 mm
    assert "worst axis (y) reaches 3.0 mm against 5.0 mm for inverse dynamics on that axis (0.60×)" in tracking
    assert "PD + gravity reaches 20 mm." in tracking
    assert ("Claims: “The NN controller tracks about as well as inverse dynamics” holds; “PD + gravity is several "
            "times worse” does not hold.") in tracking
    assert "cannot be decided" in " ".join(paragraphs["Studies"])
    assert paragraphs["Theory (§3)"] == ["No property verification results in this report (no verification)."]
    # the real report's discussion fits on one page
    assert _page_of(reader, "Appendix: raw results") - _page_of(reader, "9 Discussion") <= 1


def test_realtime_table_notes_runs_that_stopped(built, tmp_path):
    _, inputs, _ = built
    stopped = dataclasses.replace(inputs.findings.tracking.controllers["pdg"], diverged=True, status="diverged",
                                  detail="torque blow-up", t_end_s=1.25)
    ctrls = dict(inputs.findings.tracking.controllers, pdg=stopped)
    realtime = RealtimeSummary(estimators={"kalman": dataclasses.replace(inputs.findings.tracking, controllers=ctrls)},
                                  paper_table2_mm=PAPER_TABLE2, config_digest=inputs.findings.config.digest())
    unavailable = Unavailable.not_requested("this input")
    out = build_report(inputs.findings.config, tmp_path / "stopped.pdf", tracking=(inputs.findings.tracking, inputs.findings.runs), bench=inputs.findings.bench,
                       analysis=unavailable, realtime=realtime, studies=unavailable, claims=unavailable, tuning=unavailable,
                       crosscheck_states=5)
    text = " ".join(_text(PdfReader(out)).split())
    assert "† PD + gravity with kalman diverged: torque blow-up (no error figures)." in text
    # its row of Table 7.1 says so in every error column: a stopped run's figures are not results
    assert "kalman PD + gravity " + "diverged † " * 7 + "t = 1.250 s" in text


def test_the_equal_budget_claims_are_one_sentence_per_kind():
    """The discussion's equal-budget paragraph: per kind of claim, the tuned pairs where it holds and
    where not, each with its ratio, computed from the claims (two robots tuned, two pairs not)."""
    from ospnn.analysis.claims import evaluate_claims

    fig = {}
    for robot, (nn, ident, pdg) in {"puma560": (1.0, 0.8, 6.0), "ur5": (3.0, 1.0, 4.0)}.items():
        prefix = f"tuned.{robot}.ideal"
        fig[f"{prefix}.budget"] = 24.0
        for c, worst in (("id", ident), ("pdg", pdg), ("nn", nn)):
            fig.update({f"{prefix}.{c}.worst": worst, f"{prefix}.{c}.completed": 1.0})
    tuned = [c for c in evaluate_claims(fig) if "-tuned-" in c.id]
    inp = SimpleNamespace(findings=SimpleNamespace(
        tracking=SimpleNamespace(controllers={}, paper_table1_mm=None), realtime=Unavailable("no rt"),
        analysis=Unavailable("no verification"), studies=Unavailable("no studies"), claims=tuned, bench=None))
    paragraphs = dict(discussion(inp))
    assert paragraphs["At equal tuning budget"] == [
        "With every controller tuned at the same budget, “the NN tracks within 2× of inverse dynamics” holds on "
        "puma560 ideal (1.25x); does not hold on ur5 ideal (3x); cannot be decided on puma560 realtime, panda ideal.",
        "With every controller tuned at the same budget, “PD + gravity is several times worse than the NN” holds "
        "on puma560 ideal (6x); does not hold on ur5 ideal (1.33x); cannot be decided on puma560 realtime, panda "
        "ideal."]  # the table's pairs are always listed (undecided when not tuned)
