"""Sphinx extension of ospnn's documentation: pages generated from the code, never written twice.

* ``.. ospnn-config::`` — the configuration reference: every key of
  :class:`ospnn.core.config.Config`, section by section, with its type, default, unit and
  meaning, all read from the pydantic models (the field docstrings are the meanings; the unit is
  the one the docstring states). Each key is a ``confval`` target, so a guide page links a key
  with ``{confval}`\\`controllers.nn.kappa\\``` and a key that does not exist fails the build.
* ``.. ospnn-cli::`` — the command-line reference: ``ospnn --help`` and every command's help,
  from :func:`ospnn.cli.build_parser`.

:func:`config_reference` is the generator (also used by ``tests/test_docs.py``, which checks
that every key of ``Config`` is on the built page).
"""

from __future__ import annotations

import math
import os
import re
import typing
from dataclasses import dataclass

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

_logger = logging.getLogger(__name__)

# ---------------------------------------------------------------- the configuration's keys


@dataclass(frozen=True)
class Key:
    """One key of the configuration reference."""

    key: str
    """Dotted key (``controllers.nn.kappa``; ``model.drives.<joint>.gear_ratio``)."""
    kind: str
    """Its type in words (``number``, ``list of 6 numbers``, ...)."""
    default: str
    """Its default as TOML would write it (or ``unset`` / ``{}``)."""
    unit: str
    """The unit its docstring states ('' when it states none in a recognisable form)."""
    meaning: str
    """The field's docstring."""


@dataclass(frozen=True)
class Section:
    """One section (TOML table) of the configuration."""

    key: str
    """Dotted key of the table (``controllers.nn``; ``model.drives.<joint>``)."""
    doc: str
    """The section class's docstring."""
    keys: tuple[Key, ...]
    """Its values (not its sub-tables)."""


_UNIT_TOKEN = re.compile(r"(?:kg|mm|m|s|rad|N|Hz|deg|1)(?:\^-?\d|[²³])?")
_PAREN = re.compile(r"\(([^()]*(?:\([^()]*\)[^()]*)*)\)")
_FOR_AXES = re.compile(r"(?P<unit>[\w/()^²³ ]+?) for (?:the )?(?:x, y, z|orientation axes)")
_THEN = re.compile(r"^Operational \w+(?: \w+)?: (?P<a>[\w/()^²³ ]+?),? (?:for x, y, z, )?then (?P<b>[\w/()^²³ ]+?)(?:[;.]|$| for)")


def _is_unit(text: str) -> bool:
    parts = [p for p in re.split(r"[ /()·]+", text) if p]
    return bool(parts) and any(c.isalpha() for c in text) and all(
        p == "or" or _UNIT_TOKEN.fullmatch(p) for p in parts)


def _clean_unit(text: str) -> str:
    return text.strip().replace("^2", "²").replace("^3", "³")


def unit_of(doc: str) -> str:
    """The unit a field's docstring states: the first parenthesised unit (``(rad/s)``), or
    ``A for x, y, z; B for the orientation axes`` / ``A, then B`` for the per-axis gains."""
    text = " ".join(doc.split())
    if text.startswith("Factor on"):
        return "1 (a factor)"
    per_axis = [u.split(": ")[-1] for u in _FOR_AXES.findall(text)]
    if len(per_axis) >= 2 and all(_is_unit(u) for u in per_axis[:2]):
        return f"{_clean_unit(per_axis[0])} (x, y, z); {_clean_unit(per_axis[1])} (orientation)"
    then = _THEN.search(text)
    if then and _is_unit(then["a"]) and _is_unit(then["b"]):
        return f"{_clean_unit(then['a'])} (x, y, z); {_clean_unit(then['b'])} (orientation)"
    for group in _PAREN.findall(text):
        candidate = re.split(r"[,;:]| [<>]=", group)[0].strip()
        if _is_unit(candidate):
            return _clean_unit(candidate)
    return ""


def _strip_annotated(tp):
    metadata = []
    while typing.get_origin(tp) is typing.Annotated:
        args = typing.get_args(tp)
        tp, metadata = args[0], [*metadata, *args[1:]]
    return tp, metadata


def _closure(func, name):
    code = getattr(func, "__code__", None)
    if code is None or name not in code.co_freevars:
        return None
    return func.__closure__[code.co_freevars.index(name)].cell_contents


def _checks(metadata) -> tuple[tuple[str, ...] | None, int | None]:
    """The choices (``_one_of``) and the length (``_length``) among a field's validators."""
    choices = length = None
    for item in metadata:
        func = getattr(item, "func", None)
        if func is None:
            continue
        choices = _closure(func, "options") or choices
        n = _closure(func, "n")
        length = n if isinstance(n, int) else length
    return choices, length


_SCALARS = {float: "number", int: "integer", bool: "true or false", str: "string"}


def kind_of(annotation, extra=()) -> str:
    """A field's type in words, from its annotation (and pydantic's metadata of the field)."""
    tp, metadata = _strip_annotated(annotation)
    choices, length = _checks([*extra, *metadata])
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        parts = [kind_of(a) for a in args if a is not type(None)]
        text = " or ".join(parts)
        if type(None) in args:
            text += " (optional)"
        return text
    if origin is tuple:
        inner = kind_of(args[0])
        count = f"{length} " if length else ""
        if inner.endswith(")"):
            return f"list of {count}values: {inner}"
        return f"list of {count}{inner}s"
    if origin is dict:
        return f"table of {kind_of(args[1])}s by name"
    if choices and tp is str:
        return "one of " + ", ".join(f'``"{c}"``' for c in choices)
    if tp in _SCALARS:
        return _SCALARS[tp]
    return getattr(tp, "__name__", str(tp))


def _toml_value(value) -> str:
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if value == math.pi / 4:
            return "0.7853981634 (π/4)"
        if value == -math.pi:
            return "-3.1415926536 (−π)"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _default(field) -> str:
    from pydantic_core import PydanticUndefined

    if field.default_factory is not None:
        value = field.default_factory()
    elif field.default is PydanticUndefined:
        return "(required)"
    else:
        value = field.default
    return _toml_value(value)


def config_sections() -> list[Section]:
    """Every section of :class:`ospnn.core.config.Config` in field order, with its keys."""
    from pydantic import BaseModel

    from ospnn.core.config import Config

    out: list[Section] = []

    def walk(cls, prefix: str) -> None:
        keys, subsections = [], []
        for name, field in cls.model_fields.items():
            key = f"{prefix}.{name}" if prefix else name
            tp, _ = _strip_annotated(field.annotation)
            if isinstance(tp, type) and issubclass(tp, BaseModel):
                subsections.append((tp, key))
                continue
            if typing.get_origin(tp) is dict:
                value_type, _ = _strip_annotated(typing.get_args(tp)[1])
                if isinstance(value_type, type) and issubclass(value_type, BaseModel):
                    keys.append(Key(key, f"table of ``[{key}.<joint>]`` tables", "{}", "",
                                    field.description or ""))
                    subsections.append((value_type, f"{key}.<joint>"))
                    continue
            doc = field.description or ""
            keys.append(Key(key, kind_of(field.annotation, field.metadata), _default(field), unit_of(doc), doc))
        if prefix:
            out.append(Section(prefix, _clean_doc(cls.__doc__ or ""), tuple(keys)))
        for sub, key in subsections:
            walk(sub, key)

    walk(Config, "")
    return out


def all_keys() -> list[str]:
    """Every dotted key of the reference (``model.drives.<joint>.gear_ratio`` for the drives)."""
    return [k.key for s in config_sections() for k in s.keys]


def _clean_doc(doc: str) -> str:
    import inspect

    return inspect.cleandoc(doc)


_LITERAL = re.compile(r"(``.+?``|:[\w:]+:`[^`]+`|`[^`]+`_?)")


def plain_bars(text: str) -> str:
    """A docstring line with its vertical bars made literal outside inline literals and roles.

    ospnn's docstrings write absolute values and norms as in print, ``|G|``, ``|q5|``, and use no
    reStructuredText substitutions; left alone, ``|G|`` would be read as one (an undefined
    substitution: an error). A line block or grid table (a line starting with ``|`` or ``+``) is
    kept as it is.
    """
    if text.lstrip().startswith(("| ", "+-", "+=")) or text.strip() == "|":
        return text
    return "".join(part if _LITERAL.fullmatch(part) else part.replace("|", "\\|")
                   for part in _LITERAL.split(text))


def _rst_text(text: str) -> str:
    return plain_bars(text)


def _process_docstring(app, what, name, obj, options, lines) -> None:
    if not any(line.strip() for line in lines) and name.startswith("ospnn"):
        # a public object of the reference without a docstring (its own, its attribute comment or,
        # for an override, the one it inherits): a warning, so the -W build fails on it
        _logger.warning("%s %s has no docstring", what, name, type="ospnn", subtype="docstring",
                        location=_location(obj))
    lines[:] = [plain_bars(line) for line in lines]


def _location(obj):
    import inspect

    try:
        return f"{inspect.getsourcefile(obj)}:{inspect.getsourcelines(obj)[1]}"
    except (TypeError, OSError):
        return None


def section_label(key: str) -> str:
    """The label of a section of the configuration reference: ``config-controllers-nn`` for
    ``controllers.nn`` (``{ref}`config-controllers-nn``` links to it)."""
    return "config-" + key.replace(".", "-").replace("<", "").replace(">", "")


def config_reference() -> str:
    """The configuration reference as reStructuredText (the body of ``.. ospnn-config::``)."""
    lines: list[str] = [".. currentmodule:: ospnn.core.config", ""]
    for section in config_sections():
        title = f"[{section.key}]"
        lines += [title, "~" * len(title), ""]
        lines += [_rst_text(line) for line in section.doc.splitlines()] + [""]
        for key in section.keys:
            lines += [f".. confval:: {key.key}", ""]
            facts = [f"**type** {key.kind}", f"**default** ``{key.default}``"]
            if key.unit:
                facts.append(f"**unit** {_rst_text(key.unit)}")
            lines += ["   " + " · ".join(facts), ""]
            for line in _clean_doc(key.meaning).splitlines():
                lines.append("   " + _rst_text(line))
            lines.append("")
    return "\n".join(lines)


class ConfigReference(SphinxDirective):
    """``.. ospnn-config::``: the generated configuration reference."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        container = nodes.container(classes=["ospnn-config"])
        text = config_reference()
        self.state.nested_parse(StringList(text.splitlines(), source="ospnn.core.config"), 0, container,
                                match_titles=True)
        # The sections' labels (config-<section>), registered here: MyST's eval-rst parses into a
        # document of its own, whose targets the standard domain would not see.
        std = self.env.get_domain("std")
        for section in container.findall(nodes.section):
            title = section[0].astext()
            if not (title.startswith("[") and title.endswith("]")):
                continue
            label = section_label(title[1:-1])
            section["ids"].insert(0, label)
            self.state.document.ids[label] = section
            std.labels[label] = (self.env.docname, label, title)
            std.anonlabels[label] = (self.env.docname, label)
        return container.children


# ---------------------------------------------------------------- the command line


def cli_help() -> list[tuple[str, str]]:
    """``(command, help text)`` for ``ospnn`` and each of its commands, 80 columns wide."""
    import argparse

    from ospnn.cli import build_parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "80"  # fits the page beside its table of contents
    try:
        parser = build_parser()
        out = [("ospnn", parser.format_help())]
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    out.append((f"ospnn {name}", sub.format_help()))
        return out
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


class CliReference(SphinxDirective):
    """``.. ospnn-cli::``: every command's ``--help``."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        out: list[nodes.Node] = []
        for command, text in cli_help():
            ident = nodes.make_id(f"cli {command}")
            section = nodes.section(ids=[ident])
            section += nodes.title(text=command)
            block = nodes.literal_block(text, text)
            block["language"] = "text"
            section += block
            out.append(section)
        return out


# ---------------------------------------------------------------- the gallery's figures


def figure_scraper(block, block_vars, gallery_conf, **kwargs):
    """sphinx-gallery scraper of the ``matplotlib.figure.Figure`` objects a code block left in the
    example's namespace (ospnn's figure functions return such figures, attached to no pyplot
    state, so they are safe in workers and reports; pyplot's own figures are the standard
    ``"matplotlib"`` scraper's). Each figure is saved once, after the block that made it."""
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst

    seen = block_vars.setdefault("ospnn_figures_seen", set())
    paths = []
    for value in list(block_vars["example_globals"].values()):
        if isinstance(value, Figure) and value.canvas.manager is None and id(value) not in seen:
            seen.add(id(value))
            path = next(block_vars["image_path_iterator"])
            value.savefig(path, dpi=110)
            paths.append(path)
    return figure_rst(paths, gallery_conf["src_dir"])


# ---------------------------------------------------------------- the API reference's module pages


def module_members(modname: str) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """``(documented, re-exported)`` of a public module: ``(name, autodoc directive)`` of each
    public function, class, exception and documented constant defined in it (its ``__all__``
    when it has one), and ``(name, canonical dotted path)`` of each name it re-exports."""
    import importlib
    import inspect

    from sphinx.pycode import ModuleAnalyzer

    module = importlib.import_module(modname)
    try:
        attr_docs = {name for (_, name) in ModuleAnalyzer.for_module(modname).find_attr_docs()}
    except Exception:  # a module without source
        attr_docs = set()
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n in vars(module) if not n.startswith("_")]
    documented, reexported = [], []
    for name in names:
        obj = getattr(module, name)
        if inspect.ismodule(obj):
            continue
        home = getattr(obj, "__module__", None)
        alias = typing.get_origin(obj) is not None  # a type alias such as tuple[float, ...]
        if alias and name in attr_docs:
            documented.append((name, "alias"))
        elif not alias and (inspect.isclass(obj) or inspect.isfunction(obj)):
            if home != modname:
                if getattr(module, "__all__", None) is not None:
                    reexported.append((name, f"{home}.{obj.__qualname__}"))
                continue
            kind = ("autoexception" if issubclass(obj, BaseException) else "autoclass") if inspect.isclass(obj) \
                else "autofunction"
            documented.append((name, kind))
        elif name in attr_docs:
            documented.append((name, "autodata"))
    return documented, reexported


class ModuleMembers(SphinxDirective):
    """``.. ospnn-module-members:: MODULE``: a summary table and the documentation of every
    public member defined in MODULE, and links to the names it re-exports from its submodules."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        import importlib

        modname = self.arguments[0]
        documented, reexported = module_members(modname)
        module = importlib.import_module(modname)
        lines: list[str] = []
        if reexported:
            lines += [".. rubric:: Importable from here", "",
                      f"``{modname}`` re-exports these names of its modules:", "",
                      ".. list-table::", "   :widths: 35 65", ""]
            for name, target in reexported:
                lines += [f"   * - :py:obj:`{name} <{target}>`", f"     - ``{target}``"]
            lines.append("")
        if documented:
            lines += [".. rubric:: Summary", "", ".. autosummary::", ""]
            lines += [f"   {name}" for name, kind in documented if kind != "alias"] + [""]
        docs = {}
        if any(kind == "alias" for _, kind in documented):
            from sphinx.pycode import ModuleAnalyzer

            docs = {n: d for (_, n), d in ModuleAnalyzer.for_module(modname).find_attr_docs().items()}
        for name, kind in documented:
            if kind == "alias":  # a type alias: autodata cannot format its signature
                lines += [f".. py:data:: {modname}.{name}", f"   :value: {getattr(module, name)!r}", ""]
                lines += ["   " + plain_bars(line) for line in docs.get(name, [])] + [""]
                continue
            lines.append(f".. {kind}:: {modname}.{name}")
            if kind == "autoclass" or kind == "autoexception":
                lines += ["   :members:", "   :show-inheritance:"]
            if kind == "autodata":
                value = getattr(module, name)
                if len(repr(value)) > 70:
                    lines.append("   :no-value:")
            lines.append("")
        self.env.note_dependency(getattr(module, "__file__", "") or "")
        container = nodes.container()
        self.state.nested_parse(StringList(lines, source=f"{modname} (members)"), 0, container, match_titles=False)
        return container.children


def _lookup(dotted: str):
    """The object a dotted path names, importing the longest module prefix (None if none)."""
    import importlib

    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        except Exception:  # an import that fails otherwise: not a reference to resolve here
            return None
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _resolve_alias(app, env, node, contnode):
    """A Python reference that Sphinx could not resolve as written, resolved as Python would:

    * ``ospnn.pkg.Name`` where ``Name`` is documented in the module that defines it
      (``ospnn.pkg.mod.Name``): a package's re-export;
    * a short name (``SweepSpec``, ``to_dict``, ``CONTROLLERS``) in a docstring of a module or
      class that imports or inherits it: the object that name is there.

    Anything else stays unresolved (and fails the nitpicky -W build).
    """
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "").lstrip("~.")
    module, cls = node.get("py:module"), node.get("py:class")
    candidates = [target] if target.startswith("ospnn.") else []
    if module and not target.startswith("ospnn."):
        if cls:
            candidates.append(f"{module}.{cls}.{target}")
        candidates.append(f"{module}.{target}")
    domain = env.get_domain("py")
    objects = domain.objects
    for candidate in candidates:
        obj = _lookup(candidate)
        if obj is None:
            continue
        home, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        names = []
        if isinstance(home, str) and isinstance(qual, str) and "<" not in qual:
            names.append(f"{home}.{qual}")
        # data (a tuple, a number): the documented name whose object is this one
        last = candidate.rsplit(".", 1)[-1]
        names += [n for n in objects if n.endswith("." + last) and _lookup(n) is obj]
        for name in names:
            if name in objects and name != node.get("reftarget"):
                new = node.deepcopy()
                new["reftarget"] = name
                ref = domain.resolve_xref(env, node.get("refdoc"), app.builder, "obj", name, new, contnode)
                if ref is not None:
                    return ref
    if not target.startswith("ospnn."):
        # a short name in a summary table (no class context): the one documented object of that
        # name in this module, else in the whole reference
        ending = "." + target
        local = [n for n in objects if n.endswith(ending) and module and n.startswith(module + ".")]
        anywhere = [n for n in objects if n.endswith(ending)]
        for found in (local, anywhere):
            if len(found) == 1:
                new = node.deepcopy()
                new["reftarget"] = found[0]
                return domain.resolve_xref(env, node.get("refdoc"), app.builder, "obj", found[0], new, contnode)
    return None


def _public_bases(app, name, obj, options, bases) -> None:
    """``Bases:`` lines name no private class: a private base (``_Section``) is replaced by its
    own bases, recursively."""
    out = []

    def add(base):
        if base.__name__.startswith("_") and base.__module__.startswith("ospnn"):
            for b in base.__bases__:
                add(b)
        elif base not in out:
            out.append(base)

    for base in bases:
        add(base)
    bases[:] = out


def setup(app):
    app.add_directive("ospnn-module-members", ModuleMembers)
    app.connect("missing-reference", _resolve_alias)
    app.connect("autodoc-process-bases", _public_bases)
    app.connect("autodoc-process-docstring", _process_docstring, priority=400)
    app.add_object_type("confval", "confval", objname="configuration value",
                        indextemplate="pair: %s; configuration value")
    app.add_directive("ospnn-config", ConfigReference)
    app.add_directive("ospnn-cli", CliReference)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
