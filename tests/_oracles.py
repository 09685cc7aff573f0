"""Oracle data for the model tests: ``tests/data/default-model.json``.

The JSON holds the oracle tables of assets/README.md §7-§8 (same numbers, more digits). It is a
verbatim copy of the project's original reference data set, which lives outside the repository;
``test_skeleton.py::test_oracle_copy_matches_reference`` checks the copy against that original
only when it is available (``MUSCLESIM_REFERENCE``, default ``/work/shared/reference``) and is
skipped otherwise.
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
