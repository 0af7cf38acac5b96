"""``ospnn model``: the summary, as text and JSON, and exit status 2 on bad input."""

from __future__ import annotations

import json

from ospnn.cli import main


def test_model_json(capsys):
    assert main(["model", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["robot"] == "puma560" and summary["nv"] == 6
    assert [j["name"] for j in summary["joints"]] == [f"joint{i}" for i in range(1, 7)]
    assert summary["joints"][1]["lower_deg"] == -45.0
    for name in ("M", "C", "aba", "Mx", "Bx"):
        assert summary["instructions"][name] > 0
    assert summary["cache"]["status"] in ("hit", "miss")


def test_model_text(capsys):
    assert main(["model"]) == 0
    out = capsys.readouterr().out
    assert "SX instructions per Function" in out and "joint6" in out


def test_model_bad_urdf_exits_2(capsys, tmp_path):
    assert main(["model", "--urdf", str(tmp_path / "none.urdf")]) == 2
    assert "no URDF file at" in capsys.readouterr().err
