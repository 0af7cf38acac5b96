"""The PDF report: builds from a small fast configuration, is a valid PDF with an outline, carries
summary.json's Table 1 numbers as text, and says so plainly when a section's input is missing."""

from __future__ import annotations

import json
import re

import pytest
from pypdf import PdfReader

from ospnn.core.config import Config, load_config
from ospnn.reports import AUTO, build_report, main_report
from ospnn.reports.build import _build, output_paths
from ospnn.reports.discussion import discussion
from ospnn.reports.inputs import config_toml, resolve
from ospnn.sim.metrics import AXES, PAPER_TABLE1, PAPER_TABLE2

FAST = {"trajectory": {"duration": 3.0, "nn_duration": 6.0}}
BENCH = (0.3, 0.02)  # simulated seconds: compiled loop, Python reference
SECTIONS = [
    "1 Build: versions and configuration", "2 The model", "3 Property verification and Lyapunov bounds",
    "4 Simulation (§4.1)", "5 Real-time emulation (§4.2)", "6 Performance", "7 Discussion",
]


def _exploding_verify(config):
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
    path, inputs = _build(config, out, bench_seconds=BENCH, bench_repeats=1, analysis=_exploding_verify,
                          realtime=None, crosscheck_states=20)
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
    _, _, reader = built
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
    for name in ("casadi", "pin (Pinocchio)", "numpy", "control", "gcc", "ospnn commit"):
        assert name in first
    data = json.loads(paths["data"].read_text())
    assert data["config_digest"] == config.digest()
    assert data["analysis"] == {"not_available": inputs.analysis.reason}
    for q in ("M", "C", "g", "aba", "J", "Jdot"):
        assert data["crosscheck"]["quantities"][q]["max_rel_error"] < 1e-10


def test_figures_are_vector_graphics(built):
    _, _, reader = built
    figure_pages = [p for p in reader.pages if "Figure 1." in p.extract_text() or "Figure 6.1." in p.extract_text()]
    assert figure_pages
    for page in figure_pages:
        text = page.extract_text()
        assert "time (s)" in text or "wall time per control step (µs)" in text  # axis text is text, not pixels
        xobjects = page["/Resources"].get("/XObject", {})
        assert all(xobjects[k].get_object().get("/Subtype") != "/Image" for k in xobjects)


def test_provided_inputs_are_rendered(built, tmp_path):
    path, inputs, _ = built
    ctrls = {c: dict(m, velocity_rms_error=0.01 * (i + 1)) for i, (c, m) in enumerate(inputs.study["controllers"].items())}
    realtime = {"estimators": {"diff-lpf": {"controllers": ctrls}}, "paper_table2_mm": PAPER_TABLE2}
    analysis = {
        "region": {"name": "default", "note": "a test region"},
        "properties": {p: {"holds": p != "P3", "bound": 1.5} for p in ("P1", "P2", "P3", "P4")},
        "lyapunov": {"ZM": 10.0, "wM": 2.0, "Kv_m": 5.0, "kappa": 0.03, "br": 0.55, "bZ": 12.0,
                     "fraction_r_within_br": 1.0, "fraction_Z_within_bZ": 0.5,
                     "fraction_Vdot_negative_outside": 0.25},
        "linear": {"id_loop": {"stable": True, "poles": [0.9, 0.8]},
                   "sweep": [{"rate_hz": 100.0, "kv_max": 85.0}, {"rate_hz": 1000.0, "kv_max": 852.0}]},
    }
    out = build_report(inputs.config, tmp_path / "provided.pdf", study=(inputs.study, inputs.runs),
                       bench=inputs.bench, analysis=analysis, realtime=realtime, crosscheck_states=5)
    text = _text(PdfReader(out)).replace("\n", " ")
    assert "Not available" not in text
    assert "Table 2 analogue, velocity from diff-lpf." in text
    assert "Properties verified to hold: P1, P2, P4; not holding: P3." in text
    assert "50.0 % have ‖Z̃‖ ≤ b_Z̃" in text
    assert "kv_max" in text and "852" in text


def test_optional_input_guard(monkeypatch):
    got = resolve(AUTO, "analysis.no_such_module", "run_verify", lambda fn: fn(None), "x")
    assert not got.available and "cannot be imported" in got.reason
    got = resolve(AUTO, "ospnn.core.config", "no_such_function", lambda fn: fn(None), "x")
    assert not got.available and "has no no_such_function()" in got.reason
    got = resolve(lambda c: 42, "m", "f", lambda fn: fn(None), "x")
    assert not got.available and "returned int" in got.reason
    assert resolve({"a": 1}, "m", "f", lambda fn: fn(None), "x").value == {"a": 1}


def test_config_toml_round_trips():
    config = load_config(overrides={"controllers": {"nn": {"kappa": 0.05}}, "simulation": {"torque_limit": [100.0] * 6},
                                    "trajectory": {"plane": "yz"}})
    path_text = config_toml(config)
    import tomllib

    from ospnn.core.config import config_from_dict
    assert config_from_dict(tomllib.loads(path_text)).digest() == config.digest()
    assert config.digest() in path_text


def test_discussion_follows_the_numbers():
    def metrics(x, y, z, steady=None):
        s = steady or (x, y, z)
        return {"max_abs_error_mm": dict(zip(AXES, (x, y, z))), "steady_max_abs_error_mm": dict(zip(AXES, s)),
                "max_orientation_error_deg": x, "diverged": False}
    study = {"controllers": {"id": metrics(1.0, 5.0, 2.0), "pdg": metrics(10.0, 20.0, 6.0),
                             "nn": metrics(2.0, 1.0, 4.0, (0.5, 0.5, 0.5))}}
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


def test_main_report_refuses_a_bad_configuration(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controllers.nn]\nkappa = -1.0\n")
    assert main_report(str(bad), str(tmp_path / "x.pdf")) == 2
    assert "controllers.nn.kappa" in capsys.readouterr().err
    assert not (tmp_path / "x.pdf").exists()


def test_default_output_is_git_ignored():
    from ospnn.reports import DEFAULT_OUT

    assert DEFAULT_OUT.parent.name == "out" and DEFAULT_OUT.parent.parent.name == "reports"
    assert "reports/out/" in (DEFAULT_OUT.parents[2] / ".gitignore").read_text()
    assert isinstance(Config(), Config)
