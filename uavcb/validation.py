"""Validation of config dataclasses: each check raises ``ValueError`` naming the field.

Used by every config's ``__post_init__`` so that a bad value gives one line such as
``max_kl must be > 0, got -1``.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from typing import Any

__all__ = [
    "InputError",
    "check_choice",
    "check_positive",
    "check_non_negative",
    "check_int",
    "check_unit",
    "check_widths",
    "is_number",
]


class InputError(ValueError):
    """Bad input from the user (a config value, a file, a name): the command line reports it as
    one line, exit status 2. Internal errors are never of this type."""


def is_number(value: Any) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def check_choice(config: Any, name: str, allowed: Collection[str]) -> None:
    """``config.name`` is one of ``allowed``."""
    value = getattr(config, name)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {sorted(allowed)}, got {value!r}")


def check_positive(config: Any, *names: str) -> None:
    """Each ``config.name`` is a finite number > 0."""
    for name in names:
        value = getattr(config, name)
        if not (is_number(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def check_non_negative(config: Any, *names: str) -> None:
    """Each ``config.name`` is a finite number >= 0."""
    for name in names:
        value = getattr(config, name)
        if not (is_number(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def check_unit(config: Any, *names: str) -> None:
    """Each ``config.name`` lies in [0, 1]."""
    for name in names:
        value = getattr(config, name)
        if not (is_number(value) and 0 <= value <= 1):
            raise ValueError(f"{name} must be in [0, 1], got {value!r}")


def check_int(config: Any, *names: str, minimum: int = 1) -> None:
    """Each ``config.name`` is an integer >= ``minimum``."""
    for name in names:
        value = getattr(config, name)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
            raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def check_widths(config: Any, name: str) -> None:
    """``config.name`` is a non-empty sequence of positive layer widths."""
    value = getattr(config, name)
    if not value or not all(isinstance(w, int) and w >= 1 for w in value):
        raise ValueError(f"{name} must be positive integer widths, got {value!r}")
