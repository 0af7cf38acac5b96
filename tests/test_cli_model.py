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


def test_cache_command_counts_entries_and_bytes(tmp_path, monkeypatch, capsys):
    root = tmp_path / "cache"
    monkeypatch.setenv("OSPNN_CACHE_DIR", str(root))
    sizes = {"native": [10, 0], "codegen": [1000, 24, 7], "derived": []}
    for kind, files in sizes.items():
        for k, size in enumerate(files):
            entry = root / kind / f"entry{k}" / "sub"
            entry.mkdir(parents=True)
            (entry / "f.bin").write_bytes(b"x" * size)
    (root / "derived").mkdir()
    assert main(["cache", "--json"]) == 0
    usage = json.loads(capsys.readouterr().out)
    assert usage["folder"] == str(root)
    assert usage["kinds"] == {k: {"entries": len(v), "bytes": sum(v)} for k, v in sorted(sizes.items())}
    assert usage["total_bytes"] == 1041
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert f"cache folder: {root}" in out and "codegen" in out and "total" in out


def test_cache_default_folder_follows_xdg(tmp_path, monkeypatch, capsys):
    # the one default every entry point uses: $OSPNN_CACHE_DIR, else $XDG_CACHE_HOME/ospnn
    monkeypatch.delenv("OSPNN_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert main(["cache", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["folder"] == str(tmp_path / "ospnn")
