"""The generated pages of the documentation site: the API reference and the figure gallery.

``python docs/generate.py [OUT]`` writes them into ``OUT`` (default ``docs/_generated``);
``docs/conf.py`` runs it on every build, so neither page is kept by hand:

* ``api/``: one page per module of the ``uavcb`` package, found by walking the package (a new
  module gets its page without an edit here), grouped by the layers of ``docs/design.md``;
* ``gallery.md``: every PNG under ``results/`` that git tracks, grouped by study in the order of
  the registry :data:`uavcb.studies.STUDIES`, each with a caption made from the study's
  registered description and the figure's file name, the ``uavcb reproduce`` command that wrote
  it and links to its CSV (and the study's resolved config, where committed).
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent
"""The repository."""
RESULTS = ROOT / "results"
"""The committed results: ``<out>/<preset>/<study>/<figure>.png`` with ``<figure>.csv``."""
REPRODUCTION = ROOT / "docs" / "reproduction.md"
"""Where the commands of results written to a folder other than ``results/`` are given."""

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Physics and scenario", ("uavcb.physics", "uavcb.scenario")),
    ("Environment and adapters", ("uavcb.env", "uavcb.integrations")),
    ("Policies and learners", ("uavcb.policies", "uavcb.algos", "uavcb.registry")),
    ("Baselines and references", ("uavcb.baselines", "uavcb.optimise")),
    ("Runs and evaluation", ("uavcb.presets", "uavcb.runs", "uavcb.evaluate")),
    ("Studies", ("uavcb.experiments", "uavcb.studies")),
    ("Figures, tables, errors and the command line", ("uavcb.plotting", "uavcb.tables")),
)
"""Sections of the API index, top to bottom as ``docs/design.md`` lists the layers; a module
of the package that no prefix here names goes in the last section."""


def modules() -> list[str]:
    """Every module of the ``uavcb`` package (from its files: nothing is imported), in order."""
    package = ROOT / "uavcb"
    names = []
    for path in package.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return sorted(names)


def section_of(module: str) -> str:
    """The :data:`LAYERS` section title of ``module`` (the last one when none names it)."""
    for title, prefixes in LAYERS:
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return title
    return LAYERS[-1][0]


def module_page(module: str) -> str:
    """The reST page of one module: its docstring and every public member it defines.

    Members a package re-exports are documented once, in the module that defines them
    (``:ignore-module-all:``); references through the package resolve there (``docs/conf.py``).
    """
    is_package = (ROOT.joinpath(*module.split(".")) / "__init__.py").exists()
    lines = [module, "=" * len(module), "", f".. automodule:: {module}", "   :members:"]
    lines += ["   :ignore-module-all:", "   :show-inheritance:", ""]
    if is_package:
        children = [m for m in modules() if m.rpartition(".")[0] == module]
        if children:
            lines += [".. rubric:: Modules", "", ".. toctree::", "   :maxdepth: 1", ""]
            lines += [f"   {child}" for child in children] + [""]
    return "\n".join(lines)


def api_pages(out: Path) -> None:
    """Write ``out/api/<module>.rst`` for every module and the index ``out/api/index.rst``."""
    api = out / "api"
    shutil.rmtree(api, ignore_errors=True)
    api.mkdir(parents=True)
    names = modules()
    for module in names:
        (api / f"{module}.rst").write_text(module_page(module))
    title = "API reference"
    lines = [title, "=" * len(title), ""]
    lines += ["Generated from the docstrings: one page per module, grouped by layer (imports"]
    lines += ["point down this list; :doc:`/design` is the map).", ""]
    tops = [m for m in names if m.count(".") <= 1]  # a package's page lists its modules
    for section, _ in LAYERS:
        entries = [m for m in tops if section_of(m) == section]
        lines += [section, "-" * len(section), "", ".. toctree::", "   :maxdepth: 1", ""]
        lines += [f"   {m}" for m in entries] + [""]
    (api / "index.rst").write_text("\n".join(lines))


def committed_figures() -> list[Path]:
    """The PNGs under ``results/`` that git tracks (every PNG there outside a git checkout)."""
    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z", "--", "results"],
            cwd=ROOT,
            capture_output=True,
            check=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return sorted(RESULTS.rglob("*.png"))
    return sorted(ROOT / name for name in listed.split("\0") if name.endswith(".png"))


def reproduction_commands() -> Iterator[str]:
    """Every ``uavcb reproduce ...`` command quoted in docs/reproduction.md (one per span)."""
    text = REPRODUCTION.read_text(encoding="utf-8")
    for span in re.findall(r"`(uavcb reproduce [^`]+)`", text):
        yield " ".join(span.split())


def command_for(study: str, preset: str, out: Path) -> str:
    """The ``uavcb reproduce`` command that wrote ``out/<preset>/<study>/``.

    For ``results/`` it is the study at its preset; for another folder, the command
    docs/reproduction.md gives with ``--out`` that folder.

    Raises:
        ValueError: a folder other than ``results/`` that docs/reproduction.md gives no command
            for.
    """
    folder = out.relative_to(ROOT).as_posix()
    if folder == "results":
        return f"uavcb reproduce {study} --preset {preset}"
    for command in reproduction_commands():
        words = command.split()
        if words[2] == study and f"--out {folder}" in command and f"--preset {preset}" in command:
            return command
    raise ValueError(f"docs/reproduction.md gives no command writing {folder}/{preset}/{study}")


def caption(description: str, stem: str, preset: str) -> str:
    """A figure's caption: its study's registered description, its file name in words and the
    preset that made it."""
    return f"{description[0].upper()}{description[1:]}: {stem.replace('_', ' ')} ({preset} preset)."


def declared_in(study: object) -> str:
    """The module of :mod:`uavcb.studies` that declares ``study`` (the registry's instance)."""
    for name, module in sorted(sys.modules.items()):
        if name.startswith("uavcb.studies.") and any(
            value is study for value in vars(module).values()
        ):
            return name
    raise ValueError(f"no module of uavcb.studies declares {study!r}")


def gallery_page() -> str:
    """The MyST page of every committed figure (see the module docstring)."""
    from uavcb.studies import STUDIES

    by_study: dict[str, list[tuple[Path, str]]] = {name: [] for name in STUDIES}
    for png in committed_figures():
        study, preset = png.parent.name, png.parent.parent.name
        if study not in STUDIES:
            raise ValueError(f"{png.relative_to(ROOT)}: no registered study {study!r}")
        by_study[study].append((png, preset))
    lines = ["# Figure gallery", ""]
    lines += ["Every figure committed under `results/`, by study in the registry's order"]
    lines += ["(`uavcb.studies.STUDIES`). Each was written by the command under it, with its data"]
    lines += ["as the CSV of the same name; docs/reproduction.md discusses what they show.", ""]
    lines += ["This page is generated by `docs/generate.py` on every build.", ""]
    for name, figures in by_study.items():
        if not figures:
            continue
        study = STUDIES[name]
        description = f"{study.description[0].upper()}{study.description[1:]}"
        lines += [f"## {name}", "", f"{description} ({{mod}}`{declared_in(study)}`).", ""]
        for png, preset in figures:
            relative = png.relative_to(ROOT).as_posix()
            csv = png.with_suffix(".csv")
            config = png.parent / f"{name.replace('-', '_')}_config.json"
            lines += [f"### {relative.removeprefix('results/')}", ""]
            lines += [f":::{{figure}} ../../{relative}", f":alt: {png.stem}", ""]
            lines += [caption(study.description, png.stem, preset), ":::", ""]
            lines += ["```", command_for(name, preset, png.parent.parent.parent), "```", ""]
            links = []
            if csv.exists():
                links.append(
                    f"data: {{download}}`{csv.name} <../../{csv.relative_to(ROOT).as_posix()}>`"
                )
            if config.exists():
                path = config.relative_to(ROOT)
                links.append(
                    f"resolved config: {{download}}`{config.name} <../../{path.as_posix()}>`"
                )
            if links:
                lines += ["; ".join(links), ""]
    return "\n".join(lines)


def leaderboard_module() -> ModuleType:
    """``docs/leaderboard.py``, loaded from beside this file (it is also a script of its own)."""
    spec = importlib.util.spec_from_file_location(
        "leaderboard", Path(__file__).with_name("leaderboard.py")
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _field_rows(config: object, prefix: str = "") -> list[str]:
    from uavcb.fields import documented_fields

    return [
        f"| `{prefix}{key}` | `{value!r}` | {doc.replace('|', '/')} |"
        for key, value, doc in documented_fields(config)
    ]


def configuration_page() -> str:
    """Every key a ``key=value`` override of ``uavcb train`` can set: the run, scenario and env
    keys (as for every algorithm), then each learner's ``learner.*`` keys, with the default
    (the registry preset's) and the field's one-line doc, read from the config dataclasses."""
    from uavcb.registry import ALGORITHMS
    from uavcb.runs import build_config

    header = ["| key | default | meaning |", "|---|---|---|"]
    rows = [
        row
        for row in _field_rows(build_config("hatrpo-ucb", None, []))
        if not row.startswith("| `learner.")
    ]
    lines = [
        "# Configuration reference",
        "",
        "Every key of `uavcb train --algo ALGO [--preset P] [key=value ...]`, generated from the",
        "config dataclasses' field docstrings (`uavcb.fields`); `--show-config` prints the same",
        "for a resolved config. The run, scenario and env keys below are HATRPO-UCB's registry",
        "preset (an algorithm's preset may set some env keys otherwise: `--show-config` tells).",
        "",
        "## Run, scenario and env",
        "",
        *header,
        *rows,
    ]
    for name, spec in ALGORITHMS.items():
        if not spec.trainable:
            continue
        learner = build_config(name, None, []).learner
        lines += ["", f"## `learner.*` of {name}", "", *header, *_field_rows(learner, "learner.")]
    return "\n".join(lines) + "\n"


def _attribute_docs(cls: type) -> dict[str, str]:
    """Class attribute (``name = value``) -> the docstring below it, and property -> its doc."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body if isinstance(tree.body[0], ast.ClassDef) else []
    docs = {
        node.targets[0].id: " ".join(after.value.value.split())
        for node, after in zip(body, body[1:], strict=False)
        if isinstance(node, ast.Assign)
        and isinstance(node.targets[0], ast.Name)
        and isinstance(after, ast.Expr)
        and isinstance(after.value, ast.Constant)
    }
    for name, value in vars(cls).items():
        if isinstance(value, property) and value.__doc__:
            docs[name] = " ".join(value.__doc__.split())
    return docs


def _linear(index_at: Callable[[int], int]) -> str:
    """``a N + b`` of an index that is linear in N, read from N = 2 and N = 3."""
    low, high = index_at(2), index_at(3)
    slope, offset = high - low, low - 2 * (high - low)
    text = {0: "", 1: "N"}.get(slope, f"{slope}N")
    if offset or not text:
        text = f"{text} + {offset}" if text else str(offset)
    return text.replace("+ -", "- ")


def _layout_rows(cls: type, names: list[str]) -> list[str]:
    """Table rows ``| index | name | meaning |`` of the named entries and slices of ``cls``."""
    docs = _attribute_docs(cls)
    rows = []
    for name in names:
        entry = getattr(cls(2), name)
        if isinstance(entry, slice):
            start = _linear(lambda n, name=name: getattr(cls(n), name).start)
            last = _linear(lambda n, name=name: getattr(cls(n), name).stop - 1)
            index = f"{start} .. {last}"
        else:
            index = str(entry)
        rows.append(f"| {index} | `{name}` | {docs[name].replace('|', '/')} |")
    return rows


def layouts_page() -> str:
    """The observation, global state and info layouts index by index, read from the layout
    classes (``uavcb.env.features``) and the info schema (``uavcb.env.schema``)."""
    from uavcb.env import features, schema

    header = ["| index | name | meaning |", "|---|---|---|"]
    enhanced = ["theta", "phi", "to_reference", "to_origin", "weight", "others", "reference"]
    plain = " ".join(features.observation_dim.__doc__.split("``plain``:")[1].split())
    lines = [
        "# Observation, state and info layouts",
        "",
        "Generated from the layout classes of `uavcb.env.features` and the info schema of",
        "`uavcb.env.schema` (N agents; every entry normalised as the module docstring of",
        "`uavcb.env.features` says; the `Box` bounds are `uavcb.env.schema`'s).",
        "",
        "## Enhanced observation (paper Eq. 10), agent i, `EnhancedLayout`",
        "",
        *header,
        *_layout_rows(features.EnhancedLayout, enhanced),
        "",
        f"Size O = {_linear(lambda n: features.EnhancedLayout(n).size)}. The plain observation:",
        f"{plain}",
        "",
        "A preference-conditioned env (`EnvConfig.preference.conditioned`, e.g. `hatrpo-ucb-pc`)",
        "appends one entry to every observation and global state: the task's energy preference",
        "as `log_4(s)` (`features.preference_feature`).",
        "",
        "## Global state of agent i, `StateLayout`",
        "",
        "EP (`global_state=ep`) is the first rows; agent-specific (`agent_specific`, what",
        "HATRPO-UCB's critic reads) adds agent i's rows; FP (`fp`) is every agent's observation",
        "in index order.",
        "",
        *header,
        *_layout_rows(features.StateLayout, ["uavs", "reference", "own", "others"]),
        "",
        f"Sizes: EP {_linear(lambda n: features.StateLayout(n).environment_size)}, "
        f"agent-specific {_linear(lambda n: features.StateLayout(n).agent_specific_size)}.",
        "",
        "## Info",
        "",
        "The core env's step `info` (`UVAAEnv.step`: `[B]` for the swarm, `[B, N, ...]` per",
        "agent) and every adapter's per-agent info (PettingZoo, TorchRL) share these keys; an",
        "adapter repeats the swarm's values for every agent, and gives the start keys at reset",
        "(the outcome keys are NaN there).",
        "",
        "| key | shape per agent | meaning |",
        "|---|---|---|",
        *(
            f"| `{key}` | `{shape}` | {schema.INFO_DOCS[key]} |"
            for key, shape in schema.INFO_SHAPES.items()
        ),
    ]
    return "\n".join(lines) + "\n"


def main(out: Path) -> None:
    """Write the API pages, the gallery, the leaderboard, the configuration reference and the
    layouts into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    api_pages(out)
    (out / "gallery.md").write_text(gallery_page(), encoding="utf-8")
    (out / "leaderboard.md").write_text(leaderboard_module().page(), encoding="utf-8")
    (out / "configuration.md").write_text(configuration_page(), encoding="utf-8")
    (out / "layouts.md").write_text(layouts_page(), encoding="utf-8")


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "_generated")
