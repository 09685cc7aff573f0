"""Reading an OpenSim 4 model file as XML: the parser, the component tree and the value
readers the importer (:mod:`.osim_import`) and the skeleton reader (:mod:`.osim_skeleton`)
share. Errors are :class:`~musclesim.errors.ModelFileError` with the file, the XML line and the
component path of the element.
"""

from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree

from ..errors import ModelFileError

#: Sets and components OpenSim names by their role when the file gives no name attribute.
SET_NAMES = {"BodySet": "bodyset", "JointSet": "jointset", "ForceSet": "forceset",
             "MarkerSet": "markerset", "ControllerSet": "controllerset",
             "ConstraintSet": "constraintset", "ContactGeometrySet": "contactgeometryset",
             "ProbeSet": "probeset", "ComponentSet": "componentset", "Ground": "ground",
             "GeometryPath": "path"}
#: OpenSim's class-qualified list tags (``<HuntCrossleyForce::ContactParametersSet>``).
QUALIFIED_TAG = re.compile(rb"<(/?)([A-Za-z_][A-Za-z0-9_.-]*)::")


def _parse(file: Path):
    if not file.is_file():
        raise ModelFileError(str(file), "file not found")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=False,
                             huge_tree=False)
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise ModelFileError(str(file), f"cannot read the file: {exc}") from None
    # OpenSim writes some list properties with a class-qualified tag
    # (<HuntCrossleyForce::ContactParametersSet>): well-formed XML 1.0, but a namespace error
    # to a namespace-aware parser; renamed in place (same lines) to <HuntCrossleyForce__...>
    data = QUALIFIED_TAG.sub(rb"<\1\2__", data)
    try:
        return etree.parse(io.BytesIO(data), parser, base_url=str(file))
    except etree.XMLSyntaxError as exc:
        line = exc.position[0] if exc.position else None
        tag = re.search(r"\btag (\w+)", exc.msg or "")
        raise ModelFileError(str(file), f"the file is not well-formed XML: {exc.msg}", row=line,
                             field=tag.group(1) if tag else None,
                             valid="a well-formed OpenSim 4 model file") from None


def _elements(el):
    return [c for c in el if isinstance(c.tag, str)]


def _text(el, tag: str) -> str | None:
    sub = el.find(tag)
    return None if sub is None or sub.text is None else sub.text.strip()


def _objects(reader: OsimReader, set_el) -> list:
    """The components of an OpenSim Set (inside its <objects>; <groups> skipped)."""
    out = []
    for c in _elements(set_el):
        if c.tag == "objects":
            out += _elements(c)
        elif c.tag != "groups":
            raise reader.unsupported(c, f"inside <{set_el.tag}>", "objects, groups")
    return out


def _describe(el) -> str:
    name = el.get("name") if hasattr(el, "get") else None
    return f"{el.tag}" + (f" '{name}'" if name else "")


class OsimReader:
    """One OpenSim 4 model file: its <Model>, every component by path (``paths``, and
    ``path_of`` back), named errors, socket resolution and the number readers. ``READER``
    names the reader in the "is not supported by ..." errors."""

    READER = "musclesim's OpenSim reader"

    def __init__(self, file: Path) -> None:
        self.file = file
        self.fname = str(file)
        self.paths: dict[str, Any] = {}
        self.path_of: dict[Any, str] = {}
        self.tree = _parse(file)
        root = self.tree.getroot()
        if root.tag != "OpenSimDocument":
            raise self.error(root, f"the root element is <{root.tag}>, not <OpenSimDocument>",
                             valid="an OpenSim 4 model file")
        version = root.get("Version", "")
        if not version.isdigit() or int(version) < 40000:
            raise self.error(root, f"OpenSimDocument Version = '{version}' is not an OpenSim 4 "
                             "file (OpenSim 3 keeps joints inside bodies)",
                             valid="Version >= 40000 (open and save the model in OpenSim 4)")
        models = [c for c in _elements(root) if c.tag == "Model"]
        if len(models) != 1:
            raise self.error(root, f"{len(models)} <Model> elements", valid="exactly one")
        self.model = models[0]
        self._index(self.model, "")

    # --- errors ---------------------------------------------------------------------------
    def error(self, el, problem: str, *, valid: str | None = None) -> ModelFileError:
        return ModelFileError(self.fname, problem, row=getattr(el, "sourceline", None),
                              field=self.where(el), valid=valid)

    def where(self, el) -> str:
        """The component path of ``el``, or of its component ancestor plus its tags."""
        paths = getattr(self, "path_of", {})
        tail: list[str] = []
        node = el
        while node is not None and node not in paths:
            if isinstance(node.tag, str) and node.tag not in ("objects", "components",
                                                              "frames", "coordinates"):
                tail.append(node.tag)
            node = node.getparent()
            if node is not None and node.tag == "OpenSimDocument":
                node = None
        if node is None:
            return _describe(el)
        return "/".join([paths[node], *reversed(tail)])

    def unsupported(self, el, what: str, valid: str) -> ModelFileError:
        name = el.get("name")
        label = f"<{el.tag}" + (f" name='{name}'" if name is not None else "") + ">"
        return self.error(el, f"{label} {what} is not supported by {self.READER}"
                          .replace("  ", " "), valid=valid)

    # --- component tree -------------------------------------------------------------------
    def _index(self, el, path: str) -> None:
        for c in _elements(el):
            name = c.get("name") or SET_NAMES.get(c.tag)
            if name is not None and c.tag[:1].isupper():
                p = f"{path}/{name}"
                self.paths.setdefault(p, c)
                self.path_of[c] = p
                self._index(c, p)
            else:
                self._index(c, path)

    def resolve(self, owner, text: str | None, socket: str):
        """The element a socket path names, relative to its owner component ``owner``."""
        if not text or not text.strip():
            raise self.error(owner, f"socket '{socket}' is empty", valid="a component path")
        text = text.strip()
        base = "" if text.startswith("/") else self.path_of.get(owner, "")
        parts: list[str] = [p for p in base.split("/") if p]
        for p in text.split("/"):
            if p in ("", "."):
                continue
            if p == "..":
                if parts:
                    parts.pop()
            else:
                parts.append(p)
        path = "/" + "/".join(parts)
        el = self.paths.get(path)
        if el is None:
            raise self.error(owner, f"socket '{socket}' = '{text}' names no component "
                             f"(resolved to '{path}')", valid="the path of a Body, Ground or "
                             "PhysicalOffsetFrame")
        return el

    # --- values ---------------------------------------------------------------------------
    def numbers(self, el, tag: str | None, n: int | None = None, default=None) -> np.ndarray:
        """The finite numbers of ``<tag>`` in ``el`` (``el``'s own text when tag is None),
        ``n`` of them when given; ``default`` when the element is missing or empty."""
        sub = el if tag is None else el.find(tag)
        label = el.tag if tag is None else tag
        want = "numbers" if n is None else f"{n} numbers"
        if sub is None or sub.text is None or not sub.text.strip():
            if default is None:
                raise self.error(el if sub is None else sub, f"<{label}> is missing or empty",
                                 valid=want)
            return np.array(default, float)
        raw = sub.text.replace("(", " ").replace(")", " ").replace(",", " ").split()
        try:
            vals = np.array([float(v) for v in raw], float)
        except ValueError:
            raise self.error(sub, f"<{label}> = '{sub.text.strip()}' is not {want}",
                             valid=want) from None
        if (n is not None and vals.shape != (n,)) or not np.all(np.isfinite(vals)):
            raise self.error(sub, f"<{label}> = '{sub.text.strip()}' is not "
                             + (f"{n} " if n is not None else "") + "finite numbers",
                             valid=want)
        return vals

    def vec(self, el, tag: str, n: int, default=None) -> np.ndarray:
        return self.numbers(el, tag, n, default)

    def num(self, el, tag: str, default: float | None = None, rule: str = "any") -> float:
        """One number; ``rule`` "pos" (> 0) or "nonneg" (>= 0) checked."""
        v = float(self.numbers(el, tag, 1, None if default is None else (default,))[0])
        sub = el.find(tag)
        at = sub if sub is not None else el
        if rule == "pos" and v <= 0:
            raise self.error(at, f"<{tag}> = {v:g} must be positive", valid="a number > 0")
        if rule == "nonneg" and v < 0:
            raise self.error(at, f"<{tag}> = {v:g} must not be negative",
                             valid="a number >= 0")
        return v

    def flag(self, el, tag: str, default: bool) -> bool:
        sub = el.find(tag)
        if sub is None or sub.text is None:
            return default
        t = sub.text.strip().lower()
        if t in ("true", "1"):
            return True
        if t in ("false", "0"):
            return False
        raise self.error(sub, f"<{tag}> = '{sub.text.strip()}' is not true/false",
                         valid="true, false")
