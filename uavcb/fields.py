"""The documented fields of the typed configs: every key, its value and its one-line doc.

Every config of the project is a dataclass whose fields carry a docstring (with the unit) right
below them; :func:`documented_fields` reads them back, so ``uavcb train --show-config`` and
``uavcb reproduce STUDY --show-config`` list every key a ``key=value`` override can set.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
from typing import Any

__all__ = ["documented_fields", "field_docs", "format_fields"]


_FIELD_DOCS: dict[type, dict[str, str]] = {}
"""Parsed field docs by class (the sources do not change while a process runs)."""


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> the docstring below it, for the dataclass ``cls`` and its bases (one line,
    whitespace collapsed; fields without one are left out)."""
    if cls in _FIELD_DOCS:
        return _FIELD_DOCS[cls]
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, after in zip(body, body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                docs[node.target.id] = " ".join(after.value.value.split())
    _FIELD_DOCS[cls] = docs
    return docs


def documented_fields(config: Any, prefix: str = "") -> list[tuple[str, Any, str]]:
    """``(dotted key, value, doc)`` of every leaf field of the dataclass ``config``, nested
    dataclasses flattened into dotted keys (``scenario.channel.carrier_frequency_hz``)."""
    docs = field_docs(type(config))
    rows: list[tuple[str, Any, str]] = []
    for item in dataclasses.fields(config):
        value = getattr(config, item.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            rows.extend(documented_fields(value, f"{prefix}{item.name}."))
        else:
            rows.append((f"{prefix}{item.name}", value, docs.get(item.name, "")))
    return rows


def format_fields(config: Any) -> str:
    """Every key of ``config`` as ``key = value  # doc`` lines, aligned."""
    rows = [(key, repr(value), doc) for key, value, doc in documented_fields(config)]
    width = min(56, max(len(f"{key} = {value}") for key, value, _ in rows))
    return "\n".join(
        f"{f'{key} = {value}':<{width}}  # {doc}" if doc else f"{key} = {value}"
        for key, value, doc in rows
    )
