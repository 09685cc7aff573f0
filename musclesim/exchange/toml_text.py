"""A small TOML writer for the model files the exchange modules generate.

Writes what musclesim's model TOML holds: sections of scalars (str, bool, int, float), lists of
numbers and inline tables. Floats are written with ``repr`` (they read back exactly); strings
and keys as TOML basic strings, with ``--`` escaped as ``-\\u002d`` so that the text may sit
inside an XML comment (where ``--`` is not allowed).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _string(s: str) -> str:
    return json.dumps(s).replace("--", "-\\u002d")


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) and "--" not in k else _string(k)


def value(v: Any) -> str:
    """One TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(str(k))} = {value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if hasattr(v, "item"):  # numpy scalar
        return value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def dumps(data: Mapping[str, Mapping[str, Any]], comments: Mapping[str, str] | None = None
          ) -> str:
    """Sections ``{section: {key: value}}`` as TOML text; ``comments`` by section name are
    written as ``#`` lines above the section header."""
    out: list[str] = []
    for section, body in data.items():
        if out:
            out.append("")
        for line in (comments or {}).get(section, "").splitlines():
            out.append(f"# {line}".rstrip())
        out.append(f"[{_key(section)}]")
        for k, v in body.items():
            out.append(f"{_key(str(k))} = {value(v)}")
    return "\n".join(out) + "\n"
