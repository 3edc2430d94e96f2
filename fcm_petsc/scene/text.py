"""TOML text of the values a scene holds: for writing a scene back and for error messages.

``toml_value`` writes a value as TOML (or describes one TOML cannot hold), ``shown`` cuts it to
a length fit for a one-line message; strings stay on one line (control characters escaped).
"""
from __future__ import annotations

import re
from typing import Any

from ..errors import one_line

#: characters of a value quoted in an error message
MAX_SHOWN = 60


def is_text(value: Any) -> bool:
    """True for a string that can be written as UTF-8 (no lone surrogates)."""
    if not isinstance(value, str):
        return False
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def kind_of(value: Any) -> str:
    """The TOML name of ``value``'s type."""
    kinds = ((bool, "boolean"), (str, "string"), (int, "integer"), (float, "float"),
             (list, "array"), (dict, "table"))
    return next((name for cls, name in kinds if isinstance(value, cls)), type(value).__name__)


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}


def toml_string(s: str) -> str:
    """A TOML basic string; control and line-break characters escaped, so it stays on one line."""
    def escape(ch: str) -> str:
        if ch in _ESCAPES:
            return _ESCAPES[ch]
        if ord(ch) < 0x20 or ord(ch) == 0x7F or ch in "\x85\u2028\u2029":
            return f"\\u{ord(ch):04x}"
        return ch
    return '"' + "".join(map(escape, s)) + '"'


def toml_key(key: Any) -> str:
    """A key as TOML writes it: bare when it can be, quoted otherwise."""
    if isinstance(key, str):
        return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else toml_string(key)
    return repr(key)


def toml_value(value: Any) -> str:
    """``value`` as TOML (for the types a scene holds), or a one-line description of it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, int):
        return str(value) if value.bit_length() <= 64 else f"<{value.bit_length()}-bit integer>"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return one_line(repr(value))


def shown(value: Any) -> str:
    """``value`` for an error message, cut to `MAX_SHOWN` characters."""
    text = toml_value(value)
    return text if len(text) <= MAX_SHOWN else text[:MAX_SHOWN - 3] + "..."
