"""Oracle data for the model tests: a verbatim copy of shared/reference/default-model.json.

The reference directory is not part of the repository, so the JSON the oracle tables come from
(default-model.md §7-§8, same numbers, more digits) is copied to ``tests/data``.
``test_skeleton.py::test_oracle_copy_matches_reference`` checks the copy against the reference
when the reference directory is available (``MUSCLESIM_REFERENCE``, default
``/work/shared/reference``).
"""

from __future__ import annotations

import json
import os
from functools import cache
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data" / "default-model.json"
REFERENCE = Path(os.environ.get("MUSCLESIM_REFERENCE", "/work/shared/reference"))


@cache
def reference() -> dict:
    """The default-model.json oracle data (parsed once)."""
    return json.loads(DATA.read_text(encoding="utf-8"))


@cache
def model():
    """The shipped jumper model (built once per test session)."""
    import musclesim as ms

    return ms.load_model()
