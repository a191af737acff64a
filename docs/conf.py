"""Sphinx configuration of the frictionfem documentation site.

Build (from the repository root, after ``pip install -e ".[docs]"``)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

Warnings are errors (``-W``): a broken cross-reference, a page missing from the table of contents,
a docstring that does not parse, or a public function, class or method of ``frictionfem`` without a
docstring (checked by :func:`_require_docstring` below) fails the build.

The tutorial (``tutorial.md``, a Jupytext Markdown notebook) is executed during the build by
MyST-NB, so the site shows its figures (under a minute).  ``FRICTIONFEM_DOCS_EXECUTE=0`` skips the
execution (the page then shows the code without outputs); CI does that because it has just
executed the tutorial cell by cell with ``docs/run_tutorial.py``, which names a failing cell.
"""

from __future__ import annotations

import ast
import re
import inspect
import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))

import frictionfem  # noqa: E402

project = "frictionfem"
author = "the frictionfem authors"
copyright = "2026, the frictionfem authors"
release = version = frictionfem.__version__

extensions = [
    "myst_nb",                      # MyST Markdown pages and Jupytext notebooks (includes myst_parser)
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",          # the NumPy-style docstrings
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]

root_doc = "index"
exclude_patterns = [
    "_build", "Thumbs.db", ".DS_Store", "**/.ipynb_checkpoints",
    # included into the model pages (models/*.md), not pages of their own
    "config_keys*.md", "oned.md", "granular_forces.md", "granular_shear.md",
    "_generated/*.md",
]
templates_path = ["_templates"]

# -- MyST ------------------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "attrs_inline"]
myst_heading_anchors = 3
# the included repository files (README sections, docs/*.md) link source files such as
# `frictionfem/friction.py`: those links become links to the repository, not Sphinx documents
myst_url_schemes = ["http", "https", "mailto"]

# -- MyST-NB: the tutorial ---------------------------------------------------------------------
nb_execution_mode = "force" if os.environ.get("FRICTIONFEM_DOCS_EXECUTE", "1") != "0" else "off"
nb_execution_timeout = 600
nb_execution_raise_on_error = True      # a failing cell stops the build, naming the page and cell
nb_execution_show_tb = True
nb_execution_in_temp = False            # the notebook runs in docs/, as docs/run_tutorial.py runs it
nb_merge_streams = True

# -- autodoc / autosummary / napoleon ---------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
autosummary_ignore_module_all = True    # list every submodule, not only __all__
autodoc_default_options = {
    "members": True,
    "undoc-members": True,          # listed, so that _require_docstring sees (and refuses) them
    "show-inheritance": True,
    "member-order": "bysource",
}
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = False
autodoc_class_signature = "mixed"
autodoc_inherit_docstrings = True
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_use_param = False      # the "Parameters" types are free text (e.g. "float, in H"): not cross-references
napoleon_use_ivar = True
napoleon_preprocess_types = False

# every cross-reference must resolve (a broken :func:, :class:, {doc} link is an error), except
# those to other projects' objects: there is no network in CI to fetch their inventories
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|scipy|skfem|matplotlib|typer|click|pyvista|meshio|numba|joblib|distributed|dask)(\..*)?"),
    (r"py:.*", r"(pathlib|os|collections|typing|dataclasses|enum|types|io|abc|concurrent|subprocess)(\..*)?"),
    (r"py:.*", r"(builtins\.)?(str|int|float|bool|bytes|dict|list|tuple|set|frozenset|object|type|callable|None|Ellipsis|NoneType|Any|Callable|Iterable|Iterator|Mapping|Sequence|ValueError|TypeError|RuntimeError|KeyError|UserWarning|Exception|OSError)"),
    (r"py:.*", r"<typer\..*"),
    (r"py:.*", r".*Annotated"),
    (r"py:.*", r"(.*\.)?_\w+"),                  # private names are not in the reference
    (r"py:.*", r".*\s.*"),                       # free text in a type field ("float, in H")
    (r"py:.*", r"\d+|repr|len|eq\."),
    # the section classes of each model's config, generated at import by the schema framework
    (r"py:class", r"frictionfem\.[\w.]*config\.[A-Z]\w*"),
    # not in its module's __all__ (so not in the reference), but the return type of paper_laws()
    (r"py:class", r"frictionfem\.granular\.forces\.PaperLaws"),
]

suppress_warnings = [
    "myst.header",                  # the included README sections start below H1
    "config.cache",                 # unpicklable values in conf.py (the hook below)
    "ref.python",                   # "more than one target found": the first one is taken
]

# -- HTML -----------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"frictionfem {release}"
html_static_path = []
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": True,
}


# -- the docstring rule -------------------------------------------------------------------------------

_ABS = re.compile(r"(?<![|\\`])\|(?=[^|\s`])([^|`\n]{1,40}?)(?<=[^|\s`])\|(?![|_])")


_TYPE_LIKE = re.compile(r"^[a-z][\w.\-\[\]]*( (of|or|to|and) [a-z][\w.\-\[\]]*)*$")


def _prepare(app, what, name, obj, options, lines):
    """Before napoleon: keep the docstrings' plain-text conventions from being read as markup.

    * absolute values are written |v| (never an RST substitution): escape the bars;
    * an attribute or property docstring whose first line is "Some words: meaning" is prose, not
      napoleon's "type: meaning" (whose type would become a cross-reference): its colon becomes a dash;
    * a section underline (``----``) shorter than its title is lengthened to it.
    """
    for i, line in enumerate(lines):
        if i and len(set(line.strip())) == 1 and line.strip()[0] in "-=~^" and len(line.strip()) >= 3:
            title = lines[i - 1].rstrip()
            if title.strip() and len(line.rstrip()) < len(title):
                lines[i] = line.strip()[0] * len(title)
        stripped = line.strip()
        if "|" in line and not (stripped.startswith("|") and stripped.endswith("|")) and not stripped.startswith("+"):
            lines[i] = _ABS.sub(r"\\|\1\\|", line)
    if what in ("attribute", "property", "data") and lines and ": " in lines[0]:
        head = lines[0].split(": ", 1)[0].strip()
        if " " in head and not _TYPE_LIKE.match(head):
            lines[0] = lines[0].replace(": ", " — ", 1)


def _resolve_short(app, env, node, contnode):
    """Resolve a Python reference written by its short or module-relative name (``:func:`gw.F_n```,
    ``:meth:`replace```) when exactly one documented frictionfem object ends with it."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "").lstrip("~.")
    if not target or target.startswith("frictionfem."):
        return None
    dom = env.get_domain("py")
    module = node.get("py:module")
    if module and target.isupper() and module in sys.modules and hasattr(sys.modules[module], target):
        return contnode     # an undocumented constant of the module itself: shown as code, not linked
    cands = [n for n in dom.objects if n.endswith("." + target)]
    kinds = {"meth": ("method",), "func": ("function",), "class": ("class", "exception"),
             "exc": ("exception",), "data": ("data",), "attr": ("attribute", "property")}.get(node.get("reftype"))
    for keep in (lambda n: not dom.objects[n].aliased, lambda n: kinds is None or dom.objects[n].objtype in kinds):
        if len(cands) > 1 and any(keep(n) for n in cands):
            cands = [n for n in cands if keep(n)]
    if len(cands) != 1:
        return None
    from sphinx.util.nodes import make_refnode
    obj = dom.objects[cands[0]]
    return make_refnode(app.builder, node["refdoc"], obj.docname, obj.node_id, contnode, cands[0])


def _skip_reexported_class(app, what, name, obj, skip, options):
    """A class is documented once, in the module that defines it (not again where it is re-exported)."""
    if what == "module" and inspect.isclass(obj) and getattr(obj, "__module__", "").startswith("frictionfem"):
        current = app.env.temp_data.get("autodoc:module") or app.env.ref_context.get("py:module")
        if current and obj.__module__ != current:
            return True
    return None


def _require_docstring(app, what, name, obj, options, lines):
    """Warn (an error under ``-W``) when a public frictionfem function, class or method has no docstring."""
    if not name.startswith("frictionfem") or what not in ("function", "class", "method", "property", "module"):
        return
    short = name.rsplit(".", 1)[-1]
    if short.startswith("_"):
        return
    doc = inspect.getdoc(obj) if what != "module" else (obj.__doc__ or "")
    if what == "property" and isinstance(obj, property):
        doc = obj.__doc__
    if not (doc or "").strip() and not any(line.strip() for line in lines):
        from sphinx.util import logging
        logging.getLogger(__name__).warning(f"public {what} {name} has no docstring", type="frictionfem",
                                            subtype="docstring")


# -- the studies table, generated from the scripts' docstrings -----------------------------------

def _write_studies_table() -> None:
    out = DOCS / "_generated"
    out.mkdir(exist_ok=True)
    rows = ["| script | what it answers |", "|---|---|"]
    for path in sorted((ROOT / "studies").glob("*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        para = " ".join(doc.strip().split("\n\n")[0].split()).replace("|", "\\|")
        rows.append(f"| `studies/{path.name}` | {para} |")
    text = "\n".join(rows) + "\n"
    target = out / "studies_table.md"
    if not target.exists() or target.read_text(encoding="utf-8") != text:
        target.write_text(text, encoding="utf-8")


_write_studies_table()


def setup(app):
    app.connect("autodoc-process-docstring", _require_docstring)
    app.connect("autodoc-process-docstring", _prepare, priority=100)     # before napoleon (500)
    app.connect("missing-reference", _resolve_short)
    app.connect("autodoc-skip-member", _skip_reexported_class)
    return {"parallel_read_safe": True}
