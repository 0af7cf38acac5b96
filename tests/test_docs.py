"""The documentation (issue 23): the site builds with warnings as errors, the configuration
reference has every key, every gallery example runs at a tiny size, and the code blocks of the
README and the guide pages run (Python), load (TOML) or parse (the ``ospnn`` command lines).

The build here is the one ``make docs`` runs, with the gallery's pages made but its examples not
executed (``OSPNN_DOCS_GALLERY=0``): the examples run separately, as scripts, the way a user runs
them (``python examples/gallery/plot_<name>.py``), two at a time.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import textwrap
import tomllib
import typing
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
GALLERY = ROOT / "examples" / "gallery"
EXAMPLES = sorted(GALLERY.glob("plot_*.py"))
PAGES = [ROOT / "README.md", DOCS / "index.md", *sorted((DOCS / "guide").glob("*.md"))]
NOT_RUN = re.compile(r"^% not run by the tests: (?P<reason>.+)$")
"""The comment a guide page puts right before a Python block too long for the suite: it names
the gallery example that runs the same calls at a tiny size."""

def _env(**extra) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(MPLBACKEND="Agg", OSPNN_QUIET="1", **extra)
    return env


# ----------------------------------------------------------------------------- the site


@pytest.fixture(scope="session")
def built_site(tmp_path_factory):
    """The site built once, as ``make docs`` builds it but without running the examples."""
    pytest.importorskip("sphinx", reason="the docs extra (make test installs it: pip install -e '.[test,docs]')")
    out = tmp_path_factory.mktemp("docs")
    cmd = [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q", "-j", "2",
           "-d", str(out / "doctrees"), str(DOCS), str(out / "html")]
    proc = subprocess.run(cmd, cwd=out, env=_env(OSPNN_DOCS_GALLERY="0"), capture_output=True, text=True,
                          timeout=600)
    return proc, out / "html"


def test_the_site_builds_with_warnings_as_errors(built_site):
    """A broken cross-reference, a docstring that breaks the rendering or a public function
    without a docstring is a warning, and a warning fails the build (-W; nitpicky in conf.py)."""
    proc, html = built_site
    assert proc.returncode == 0, f"sphinx-build -W failed:\n{proc.stderr[-6000:]}"
    assert not proc.stderr.strip(), proc.stderr[-6000:]
    for page in ("index", "guide/index", "guide/configuration", "guide/cli", "api/index", "gallery/index"):
        assert (html / f"{page}.html").is_file(), page


def _config_keys() -> list[str]:
    """Every key of :class:`ospnn.core.config.Config`, from the pydantic models themselves (a table
    of sections by name, ``model.drives``, gives its entries as ``model.drives.<joint>.<key>``)."""
    from pydantic import BaseModel

    from ospnn.core.config import Config

    keys: list[str] = []

    def walk(cls, prefix):
        for name, field in cls.model_fields.items():
            key = f"{prefix}{name}"
            tp = field.annotation
            if isinstance(tp, type) and issubclass(tp, BaseModel):
                walk(tp, key + ".")
                continue
            keys.append(key)
            if typing.get_origin(tp) is dict:
                inner = typing.get_args(tp)[1]
                if isinstance(inner, type) and issubclass(inner, BaseModel):
                    walk(inner, key + ".<joint>.")

    walk(Config, "")
    return keys


def test_the_configuration_reference_has_every_key(built_site):
    """The page is generated from the models: every key of Config is on it, as an entry of its
    own (a ``confval`` target that the guide's ``{confval}`` references link to)."""
    _, html = built_site
    page = (html / "guide" / "configuration.html").read_text()
    keys = _config_keys()
    assert len(keys) > 60
    # the entry's anchor (Sphinx writes the < > of model.drives.<joint>.* as -) and its name as shown
    missing = [k for k in keys if f'id="confval-{re.sub("[<>]", "-", k)}"' not in page
               or k.replace("<", "&lt;").replace(">", "&gt;") not in page]
    assert not missing, f"keys of Config not on the configuration reference: {missing}"
    # with their defaults and meanings (the field docstrings)
    assert "10000.0" in page and "&quot;position-velocity&quot;" in page
    assert "Poses where cond(J) exceeds this are refused" in page


def test_the_command_line_reference_has_every_command(built_site):
    _, html = built_site
    page = (html / "guide" / "cli.html").read_text()
    from ospnn.cli import build_parser

    subparsers = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name in subparsers.choices:
        assert f"ospnn {name}" in page, name


def test_the_api_reference_documents_the_entry_points(built_site):
    _, html = built_site
    for module, name in (("ospnn.symbolic.model", "load_model"), ("ospnn.sim.tracking", "run_tracking"),
                         ("ospnn.sim.sweep.runner", "run_sweep"), ("ospnn.sim.sweep.database", "read_sweep"),
                         ("ospnn.sim.comparison", "run_studies"), ("ospnn.analysis.verify", "run_verify"),
                         ("ospnn.core.config", "Config"), ("ospnn.sim.export", "export_package")):
        page = (html / "api" / "generated" / f"{module}.html").read_text()
        assert f'id="{module}.{name}"' in page, (module, name)


def test_every_gallery_example_has_a_page(built_site):
    _, html = built_site
    index = (html / "gallery" / "index.html").read_text()
    for example in EXAMPLES:
        assert (html / "gallery" / f"{example.stem}.html").is_file(), example.name
        assert f"{example.stem}.html" in index, example.name


# ----------------------------------------------------------------------------- the gallery


def test_the_gallery_has_the_examples_the_issue_asks_for():
    names = {e.stem for e in EXAMPLES}
    assert len(EXAMPLES) >= 6
    for wanted in ("load_model", "fig1", "payload_sweep", "model_error", "verify_ur5", "own_urdf"):
        assert any(wanted in n for n in names), wanted


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_an_example_shrinks_and_guards_its_cluster(example):
    """Each example honours OSPNN_EXAMPLE_SIZE; one that starts a Dask cluster (a sweep, a study,
    a tuning) does it under ``if __name__ == "__main__":``, since Dask's worker processes import
    the script again."""
    source = example.read_text()
    assert 'os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"' in source
    lines = source.splitlines()
    for i, line in enumerate(lines):
        if any(call in line for call in ("run_sweep(", "run_studies(", "run_tune(")) and not line.lstrip().startswith("#"):
            block = next(ln for ln in reversed(lines[:i + 1]) if ln and not ln[0].isspace())
            assert block == 'if __name__ == "__main__":', f"{example.name}:{i + 1}: outside the __main__ guard"


@pytest.fixture(scope="session")
def example_runs():
    """Every example run as a script at the tiny size, two at a time (the machine has 2 cores)."""

    def run(example: Path):
        return subprocess.run([sys.executable, example.name], cwd=example.parent, capture_output=True, text=True,
                              env=_env(OSPNN_EXAMPLE_SIZE="tiny"), timeout=600)

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(EXAMPLES, pool.map(run, EXAMPLES)))


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_an_example_runs_at_the_tiny_size(example, example_runs):
    proc = example_runs[example]
    assert proc.returncode == 0, f"{example.name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    assert proc.stdout.strip(), f"{example.name} printed nothing"


# ----------------------------------------------------------------------------- code blocks of the pages


def _blocks(page: Path) -> list[tuple[str, str, str, int]]:
    """``(language, code, the line before the fence, line number)`` of each code block of a
    Markdown page: fenced blocks, and the indented blocks the README uses for its quick start."""
    lines = page.read_text().split("\n")
    out, i = [], 0
    while i < len(lines):
        line = lines[i]
        before = lines[i - 1].strip() if i else ""
        fence = re.match(r"^(```+)(\S*)", line)
        if fence:
            j = i + 1
            while not lines[j].startswith(fence.group(1)):
                j += 1
            out.append((fence.group(2), "\n".join(lines[i + 1:j]), before, i + 1))
            i = j + 1
            continue
        if line.startswith("    ") and line.strip() and not before and not lines[i - 1].lstrip().startswith(("*", "-")):
            j = i
            while j < len(lines) and (lines[j].startswith("    ") or not lines[j].strip()):
                j += 1
            out.append(("indented", textwrap.dedent("\n".join(lines[i:j])).strip("\n"), before, i + 1))
            i = j
            continue
        i += 1
    return out


ALL_BLOCKS = [(page, *block) for page in PAGES for block in _blocks(page)]


def _skip_reason(page, line_before):
    """The reason a Python block is not run, when the line before its fence says one (NOT_RUN)."""
    match = NOT_RUN.match(line_before)
    return match["reason"] if match else None


def _preceding_comment(page: Path, lineno: int) -> str:
    lines = page.read_text().split("\n")
    return lines[lineno - 2].strip() if lineno >= 2 else ""


def test_the_pages_have_code_blocks():
    languages = {block[1] for block in ALL_BLOCKS}
    assert {"python", "toml", "bash", "indented"} <= languages, languages


def test_the_python_blocks_run(tmp_path):
    """Each page's Python blocks, in order, in one namespace per page, in a fresh interpreter run
    from an empty folder (what they write lands there). A block the suite cannot afford is marked
    ``% not run by the tests: ...`` and names the gallery example that runs its calls."""
    pages: dict[Path, list[str]] = {}
    for page, lang, code, _, lineno in ALL_BLOCKS:
        if lang != "python":
            continue
        reason = _skip_reason(page, _preceding_comment(page, lineno))
        if reason:
            example = re.search(r"examples/gallery/(plot_\w+\.py)", reason)
            assert example and (GALLERY / example.group(1)).is_file(), \
                f"{page.name}:{lineno}: a block not run must name the gallery example that runs it: {reason}"
            source = (GALLERY / example.group(1)).read_text()
            calls = set(re.findall(r"\b(\w+)\(", code)) - {"print", "dict", "list", "str", "len"}
            missing = sorted(c for c in calls if f"{c}(" not in source)
            assert not missing, f"{page.name}:{lineno}: {example.group(1)} does not call {missing}"
            continue
        pages.setdefault(page, []).append(f"# {page.name}:{lineno}\n{code}\n")
    assert pages
    driver = tmp_path / "run_blocks.py"
    driver.write_text(textwrap.dedent("""
        import sys, traceback
        failed = 0
        for name, code in PAGES:
            try:
                exec(compile(code, name, "exec"), {"__name__": "__main__"})
            except Exception:
                failed += 1
                print(f"--- {name} failed:", file=sys.stderr)
                traceback.print_exc()
        sys.exit(1 if failed else 0)
    """).replace("PAGES", repr([(str(p.relative_to(ROOT)), "\n".join(c)) for p, c in pages.items()])))
    proc = subprocess.run([sys.executable, str(driver)], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-6000:]


def test_the_toml_blocks_load():
    """A TOML block is a configuration (loaded and validated as one) or a sweep spec (validated
    as one: its axes, variants and base)."""
    from ospnn.core.config import config_from_dict
    from ospnn.sim.sweep import spec_from_dict

    count = 0
    for page, lang, code, _, lineno in ALL_BLOCKS:
        if lang != "toml":
            continue
        data = tomllib.loads(code)
        where = f"{page.name}:{lineno}"
        if "axis" in data or "controllers" in data and isinstance(data["controllers"], list):
            spec_from_dict(data, where, folder=ROOT)
        else:
            config_from_dict(data, where)
        count += 1
    assert count >= 3


def _parser_options():
    from ospnn.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    options = {name: {s for a in sub._actions for s in a.option_strings} for name, sub in subparsers.choices.items()}
    return parser, options


def _make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([\w-]+):", text, re.M))


def test_the_command_lines_are_the_commands_there_are():
    """Every ``ospnn`` line of a shell block names a command and options that exist; a concrete
    one (a ``bash`` block, the README's quick start) parses as it is; ``make X`` names a target of
    the Makefile (outside a block that changed folder first, as the export's package does)."""
    parser, options = _parser_options()
    targets = _make_targets()
    checked = 0
    for page, lang, code, _, lineno in ALL_BLOCKS:
        if lang not in ("bash", "text", "indented", "console"):
            continue
        changed_folder = False
        for offset, raw in enumerate(code.splitlines()):
            line = raw.split("  #")[0].split(" # ")[0].strip().removeprefix("$ ")
            where = f"{page.name}:{lineno + offset + 1}: {raw.strip()}"
            if line.startswith("cd "):
                changed_folder = True
            if line.startswith("make ") and not changed_folder:
                target = line.split()[1]
                assert target in targets, f"{where}: no Makefile target {target!r}"
                checked += 1
            if not line.startswith("ospnn "):
                continue
            words = shlex.split(line)
            command = words[1]
            assert command in options, f"{where}: no command {command!r}"
            for flag in re.findall(r"(?<![\w-])(--[a-z][\w-]*)", line):
                assert flag in options[command], f"{where}: {command} has no option {flag}"
            if lang in ("bash", "indented"):
                try:
                    parser.parse_args(words[1:])
                except SystemExit:
                    pytest.fail(f"{where}: does not parse")
            checked += 1
    assert checked >= 15


def test_the_readme_is_a_front_page():
    """One screen and a half: what ospnn is, the picture, the quick start, what you get, links."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 60
    assert "    make report    # set up .venv, build the native component, run the main job\n" \
           "    make test      # set up .venv, build the native component, run the test suite\n" in text
    for link in re.findall(r"\]\(((?:docs|examples)/[^)#]+)\)", text):
        assert (ROOT / link).exists(), link
