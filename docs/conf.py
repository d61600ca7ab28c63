"""Sphinx configuration of the uavcb documentation site (``make docs``; warnings are errors).

The markdown pages are MyST; the API reference (``_generated/api/``) and the figure gallery
(``_generated/gallery.md``) are written by ``docs/generate.py`` at the start of every build.
"""

from __future__ import annotations

import importlib
import os
import sys
import typing
from pathlib import Path
from typing import Any

from docutils import nodes
from sphinx.addnodes import pending_xref
from sphinx.application import Sphinx
from sphinx.environment import BuildEnvironment

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # the package of this checkout, installed or not
sys.path.insert(0, str(DOCS))
os.environ.setdefault("UAVCB_NUM_THREADS", "1")

import generate  # noqa: E402  (docs/generate.py, found through the path set above)

import uavcb  # noqa: E402

project = "uavcb"
author = "uavcb contributors"
release = version = uavcb.__version__
copyright = "uavcb contributors"  # noqa: A001  (Sphinx's name)

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "myst_parser"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "derive.py", "generate.py", "leaderboard.py", "conf.py"]
html_theme = "furo"
html_title = f"uavcb {release}"

# The docstrings are Google style with reST roles.
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_class_signature = "separated"
autodoc_default_options = {"exclude-members": "__init__, __new__, __post_init__"}
autoclass_content = "class"
# No table-of-contents entry per documented object: the sidebar lists pages and their
# sections, and the build stays under a minute (the per-object entries made the navigation
# tree of every page the largest cost).
toc_object_entries = False

# MyST: headings get anchors (the pages link to them: `assumptions.md#...`).
myst_heading_anchors = 4
myst_enable_extensions = ["colon_fence"]

# Every cross-reference must resolve, except those to outside libraries: no inventories of
# theirs are fetched (the build is offline), so a `torch.Tensor` in a signature has no target.
nitpicky = True
OUTSIDE = (
    "torch", "numpy", "np", "scipy", "matplotlib", "omegaconf", "gymnasium", "pettingzoo",
    "torchrl", "tensordict", "benchmarl", "momaland", "ray", "submitit", "cma", "pymoo", "tqdm",
    "hydra", "collections", "typing", "pathlib", "enum", "dataclasses", "logging", "argparse",
    "concurrent", "contextlib", "os", "subprocess", "types", "abc", "json",
)  # fmt: skip
nitpick_ignore_regex = [(r"py:.*", rf"({'|'.join(OUTSIDE)})(\..*)?")]


def _generate(app: Sphinx) -> None:
    generate.main(DOCS / "_generated")


def _lookup(name: str) -> tuple[Any, str] | None:
    """The object a dotted ``name`` names, and the canonical name of its innermost class,
    function or module with the rest of ``name`` appended (``None`` when nothing is found)."""
    parts = name.split(".")
    for split in range(len(parts) - 1, 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        canonical, rest = obj.__name__, []
        for attribute in parts[split:]:
            if not hasattr(obj, attribute):
                return None
            obj = getattr(obj, attribute)
            home, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
            if isinstance(home, str) and isinstance(qualname, str):
                canonical, rest = f"{home}.{qualname}", []
            else:
                rest.append(attribute)
        return obj, ".".join([canonical, *rest])
    return None


def _canonical(env: BuildEnvironment, target: str, module: str | None) -> str | None:
    """Where ``target`` (a dotted name, or a name relative to ``module``) is documented:
    references through a package's re-export (``uavcb.env.UVAAEnv``) or through a name a
    module imports (``PALETTE`` in a module that imports it) resolve to the entry of the
    module that defines the object."""
    documented = env.get_domain("py").objects  # type: ignore[attr-defined]
    for name in ([f"{module}.{target}"] if module else []) + [target]:
        found = _lookup(name)
        if found is None:
            continue
        obj, canonical = found
        if canonical in documented:
            return canonical
        last = target.rpartition(".")[2]
        for candidate in documented:  # data (no __module__): the documented name of the object
            if candidate.rpartition(".")[2] == last:
                other = _lookup(candidate)
                if other is not None and other[0] is obj:
                    return candidate
        return canonical
    return None


def _resolve_reexports(
    app: Sphinx, env: BuildEnvironment, node: pending_xref, contnode: nodes.TextElement
) -> nodes.Element | None:
    if node.get("refdomain") != "py":
        return None
    target = str(node.get("reftarget", "")).lstrip("~.")
    # The module the reference is written in; for the fields napoleon makes (Raises:, ...)
    # Sphinx records none, and the page's name is the module's (``_generated/api/<module>``).
    module = node.get("py:module") or str(node.get("refdoc", "")).rpartition("/")[2]
    if not target or not module.startswith("uavcb"):
        return None
    canonical = _canonical(env, target, module)
    if canonical is None or canonical == target:
        return None
    if not canonical.startswith("uavcb"):
        return contnode  # an outside library's object imported by uavcb: no inventory, no link
    retyped = node.deepcopy()
    retyped["reftarget"] = canonical
    retyped["refspecific"] = False
    return env.get_domain("py").resolve_xref(
        env, node["refdoc"], app.builder, node["reftype"], canonical, retyped, contnode
    )


def _napoleon_except_attributes(app: Sphinx) -> None:
    """Napoleon for functions, classes and modules, not for attribute docstrings: those are
    prose here (``\"\"\"Per method: ...\"\"\"``), and napoleon reads an attribute docstring's
    words before its first colon as the attribute's type (a cross-reference to nothing)."""
    from sphinx.ext.napoleon import _process_docstring

    for listener in list(app.events.listeners["autodoc-process-docstring"]):
        if listener.handler is _process_docstring:
            app.disconnect(listener.id)

    def process(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]):
        if what not in ("attribute", "data", "property"):
            _process_docstring(app, what, name, obj, options, lines)

    app.connect("autodoc-process-docstring", process)


def _public_bases(app: Sphinx, name: str, obj: Any, options: Any, bases: list[Any]) -> None:
    """Show a class's public bases only: a private base (``_FixedPolicy[FormationConfig]``) is
    not documented, so the class lists that base's own public bases instead (none there)."""
    index = 0
    while index < len(bases):
        base = typing.get_origin(bases[index]) or bases[index]
        if isinstance(base, type) and base.__name__.startswith("_"):
            public = [b for b in base.__bases__ if b not in (object, typing.Generic)]
            bases[index : index + 1] = public or [object]
        else:
            index += 1


def setup(app: Sphinx) -> None:
    app.connect("autodoc-process-bases", _public_bases)
    app.connect("builder-inited", _generate)
    app.connect("builder-inited", _napoleon_except_attributes)
    app.connect("missing-reference", _resolve_reexports)
