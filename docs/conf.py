"""Sphinx configuration of ospnn's documentation (built by ``make docs``; see docs/README.md).

Environment:

* ``OSPNN_DOCS_GALLERY=0`` builds the gallery pages without running the examples (their code,
  no figures): the suite's fast build. Default: run them (``make docs``).
* ``OSPNN_EXAMPLE_SIZE=tiny`` shrinks every example's durations and sizes (the suite runs the
  examples that way); unset, the examples run at their documented size.
* ``OSPNN_DOCS_INTERSPHINX=1`` links to NumPy, pandas, Python, ... through intersphinx. Off by
  default: it needs the network, and the build must not.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))

import ospnn  # noqa: E402  (the installed package: `pip install -e '.[docs]'`)

project = "ospnn"
author = "the ospnn authors"
copyright = "the ospnn authors, BSD-3-Clause"
release = version = ospnn.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "sphinx_design",
    "sphinx_gallery.gen_gallery",
    "ospnn_docs",  # docs/_ext/ospnn_docs.py: the configuration and command-line references
]
if os.environ.get("OSPNN_DOCS_INTERSPHINX") == "1":
    extensions.append("sphinx.ext.intersphinx")
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable", None),
        "pandas": ("https://pandas.pydata.org/docs", None),
        "casadi": ("https://web.casadi.org/python-api", None),
    }

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "README.md", "gallery/**/*.ipynb", "gallery/**/*.py", "gallery/**/*.zip",
                    "gallery/**/*.json", "gallery/**/*.md5"]
templates_path = ["_templates"]
# Every cross-reference must resolve (a broken one fails the -W build), except those into other
# projects' documentation, which only intersphinx could resolve and the build does not fetch.
nitpicky = True
_EXTERNAL = ("numpy", "np", "pandas", "pd", "matplotlib", "pydantic", "casadi", "ca", "pinocchio", "pin",
             "dask", "distributed", "optuna", "sqlite3", "pathlib", "collections", "typing", "dataclasses",
             "argparse", "contextlib", "control", "reportlab", "scipy", "enum", "ctypes", "datetime")
nitpick_ignore_regex = [
    ("py:.*", rf"({'|'.join(_EXTERNAL)})(\..*)?"),
    ("py:.*", r"(int|float|str|bool|bytes|dict|list|tuple|set|object|None|type|Exception|ValueError|"
              r"RuntimeError|KeyError|OSError|TypeError|Path|Mapping|Sequence|Iterator|Callable|Any)"),
]

# ---------------------------------------------------------------- MyST (the guide pages)
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist", "attrs_block"]
myst_heading_anchors = 3

# ---------------------------------------------------------------- API reference
autosummary_generate = True
autosummary_imported_members = False
autosummary_ignore_module_all = False
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True, "member-order": "bysource"}
autodoc_typehints = "none"  # numpydoc shows the documented types; signatures stay readable
autodoc_member_order = "bysource"
add_module_names = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# A public object of the reference without a docstring fails the build (-W): checked by
# docs/_ext/ospnn_docs.py on what autodoc found (numpydoc's GL08 reads only __doc__, so it
# would miss attribute docstrings and report every documented dataclass field with a default).

# ---------------------------------------------------------------- gallery
_run_gallery = os.environ.get("OSPNN_DOCS_GALLERY", "1") != "0"
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples" / "gallery"),
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",
    "plot_gallery": _run_gallery,
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "image_scrapers": ("ospnn_docs.figure_scraper", "matplotlib"),  # ours first: pyplot figures still have their manager
    "abort_on_example_error": True,
    "show_memory": False,
    "min_reported_time": 1,
    "reset_modules": ("matplotlib",),
    "copyfile_regex": "",
}

# ---------------------------------------------------------------- HTML
html_theme = "pydata_sphinx_theme"
html_title = "ospnn"
html_static_path = ["_static"]
html_css_files = ["ospnn.css"]
html_theme_options = {
    "navbar_align": "left",
    "show_toc_level": 2,
    "navigation_with_keys": False,
    # the gallery's pages without the right-hand column: their code needs the width
    "secondary_sidebar_items": {"index": ["page-toc"], "guide/**": ["page-toc"], "api/**": ["page-toc"],
                                "gallery/**": []},
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
    "use_edit_page_button": False,
}
html_sidebars = {"index": []}
html_show_sourcelink = False
