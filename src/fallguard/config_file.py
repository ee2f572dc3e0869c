"""Reading configuration files: one TOML reader and one typed table-to-dataclass step.

Every configuration of fallguard (depth path, pipeline, rules, tracking) is a dataclass
whose defaults are the documented values. A user file overrides some fields; this module
turns its tables into those dataclasses with one-line `InputError`s for a missing or
unreadable file, an unknown key, or a value of the wrong type.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from fallguard.errors import InputError

T = TypeVar("T")


def read_toml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """The parsed TOML document at ``path``; ``what`` names it in error messages."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, f"{what} not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(path, f"cannot read the {what} ({exc})") from None


def _coerce(name: str, value: Any, default: Any, source: str, section: str) -> Any:
    """``value`` checked against the type of the field's default (TOML has no tuples)."""
    where = f"[{section}] {name}" if section else name
    if default is None:  # optional fields (paths): a string or nothing
        if value is None or isinstance(value, str):
            return value
        raise InputError(source, f"{where} must be a string, got {type(value).__name__}")
    expected = type(default)
    # bool is an int in Python: accept it only where the field is a bool.
    if isinstance(value, bool) != (expected is bool):
        raise InputError(source, f"{where} must be {expected.__name__}, got {value!r}")
    if expected is float and isinstance(value, int):
        return float(value)
    if expected is tuple and isinstance(value, list):
        return tuple(value)
    if not isinstance(value, expected):
        raise InputError(source, f"{where} must be {expected.__name__}, got {value!r}")
    return value


def dataclass_from_table(
    kind: type[T], values: dict[str, Any], source: str, section: str = "", base: T | None = None
) -> T:
    """``base`` (default: ``kind()``) with the fields named in ``values`` replaced.

    Unknown names and values whose type differs from the field default's are InputErrors
    naming ``source`` and ``section``.
    """
    if not isinstance(values, dict):
        raise InputError(source, f"[{section}] must be a table")
    base = base if base is not None else kind()
    known = {f.name: f for f in dataclasses.fields(kind)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - set(known))
    if unknown:
        label = f"[{section}] " if section else ""
        raise InputError(source, f"unknown {label}key(s) {', '.join(unknown)}")
    changes = {
        name: _coerce(name, value, getattr(base, name), source, section)
        for name, value in values.items()
    }
    return dataclasses.replace(base, **changes)  # type: ignore[type-var]
