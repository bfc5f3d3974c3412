"""OpenCV ``cv::FileStorage`` files without OpenCV: a pure-Python reader and writer.

camgeo never hands a file to ``cv2.FileStorage`` (it has crashed the interpreter
on corrupted input); this module reads the three FileStorage dialects itself:

* **YAML** (``%YAML:1.0`` first line) -- OpenCV's own YAML subset, parsed the way
  ``persistence_yml.cpp`` does: a key runs up to the first ``:`` (so
  ``data:[1, 2]`` and ``Viewer.PointSize:2`` are valid), block mappings and
  sequences by indentation, flow ``[...]`` / ``{...}`` collections that may span
  lines, ``"..."``/``'...'`` strings, ``#`` comments, ``---``/``...`` markers,
  tags ``!!opencv-matrix`` / ``!!opencv-nd-matrix`` (``rows``, ``cols``, ``dt``,
  ``data`` / ``sizes``, ``dt``, ``data``).  Plain scalars that look like numbers
  are numbers (``3.e-03``, ``.5``, ``0x1f``, ``.Inf``, ``.Nan``); the rest are
  strings.  Tabs outside comments, anchors and multi-line text literals are
  refused, as OpenCV refuses them.
* **XML** (``<opencv_storage>``) -- parsed with the standard library after
  refusing any ``<!DOCTYPE``/``<!ENTITY`` (OpenCV never writes one), so no entity
  can be expanded and nothing external is loaded.  Element text holds one value
  or a whitespace-separated sequence; ``<_>`` children are sequence items;
  ``type_id="opencv-matrix"`` marks a matrix.
* **JSON** -- ``{"type_id": "opencv-matrix", ...}`` objects are matrices.

Matrices come back as float64 NumPy arrays of shape ``(rows, cols)`` (``(rows,
cols, channels)`` for multi-channel ``dt`` such as ``3d``); sizes are checked
against the data *before* anything is allocated.  Every problem is a
:class:`CameraFileError` naming the file and line (or key).  Nesting deeper than
``MAX_DEPTH`` levels is refused.

The writers (:mod:`._filestorage_write`, re-exported here) emit files in OpenCV's layout (``%YAML:1.0`` + ``---``, three-space
indentation, ``!!opencv-matrix``; ``<?xml ...?><opencv_storage>``) that
``cv2.FileStorage`` reads back.
"""

from __future__ import annotations

import math
import re
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from ._filestorage_write import dump_json, dump_xml, dump_yaml
from ._limits import MAX_DEPTH, MAX_MATRIX_ELEMENTS, CameraFileError, decode, is_filestorage, load_json_text

__all__ = ["parse", "parse_yaml", "parse_xml", "parse_json", "dump_yaml", "dump_xml", "dump_json",
           "is_filestorage"]

_INT = re.compile(r"[-+]?(?:0[xX][0-9a-fA-F]+|\d+)\Z")
_FLOAT = re.compile(r"[-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?)\Z")
_SPECIAL = {".inf": math.inf, "+.inf": math.inf, "-.inf": -math.inf, ".nan": math.nan}
_DT = re.compile(r"(\d*)([ucwsifdh])\Z")
_BLANK = re.compile(r"(?:[ \r\n]+|#[^\n]*)+")


def scalar(tok: str) -> Any:
    """An OpenCV plain scalar: int, float, or the string itself."""
    low = tok.lower()
    if low in _SPECIAL:
        return _SPECIAL[low]
    if _INT.match(tok):
        body = tok.lstrip("+-")
        sign = -1 if tok.startswith("-") else 1
        try:
            if body[:2].lower() == "0x":
                return sign * int(body[2:], 16)
            if len(body) > 1 and body.startswith("0") and set(body) <= set("01234567"):
                return sign * int(body, 8)  # strtoll(..., 0): a leading 0 means octal
            return sign * int(body)
        except ValueError:  # beyond Python's int-string limit: no camera value is that long
            return float(tok) if body.isdigit() else tok
    if _FLOAT.match(tok) and any(c in tok for c in ".eE"):
        return float(tok)
    return tok


# ------------------------------------------------------------------ matrices
def matrix(path: Any, m: Any, where: str, nd: bool = False) -> np.ndarray:
    """An ``opencv-matrix`` / ``opencv-nd-matrix`` mapping as a float64 array."""
    if not isinstance(m, dict):
        raise CameraFileError(path, f"an opencv-matrix must be a mapping (rows, cols, dt, data), got {m!r:.80}", where)
    keys = ("sizes", "dt", "data") if nd else ("rows", "cols", "dt", "data")
    for k in keys:
        if k not in m:
            raise CameraFileError(path, f"opencv-matrix without {k!r} (has {list(m)})", where)
    dt = m["dt"]
    mt = _DT.match(dt) if isinstance(dt, str) else None
    if mt is None:
        raise CameraFileError(path, f"unsupported matrix element type dt={dt!r} (expected e.g. d, f, i, 3d)", where)
    channels = int(mt.group(1) or 1)
    if nd:
        sizes = m["sizes"]
        sizes = sizes if isinstance(sizes, list) else [sizes]
    else:
        sizes = [m["rows"], m["cols"]]
    count = channels
    for s in sizes:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise CameraFileError(path, f"matrix sizes must be non-negative integers, got {sizes!r:.80}", where)
        count *= s
        if count > MAX_MATRIX_ELEMENTS:
            raise CameraFileError(path, f"matrix of {sizes} x {channels} exceeds the limit of "
                                        f"{MAX_MATRIX_ELEMENTS} elements", where)
    data = m["data"]
    data = data if isinstance(data, list) else [data]
    if len(data) != count:
        raise CameraFileError(path, f"matrix {' x '.join(map(str, sizes))} (dt {dt}) needs {count} values, "
                                    f"got {len(data)}", where)
    for i, v in enumerate(data):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise CameraFileError(path, f"matrix value {i} is not a number: {v!r:.40}", where)
    try:
        arr = np.array(data, dtype=np.float64)
    except OverflowError:  # an integer beyond float range
        raise CameraFileError(path, "matrix value out of range", where) from None
    shape = tuple(sizes) + ((channels,) if channels > 1 else ())
    return arr.reshape(shape)


def _typed(path: Any, tag: Optional[str], value: Any, where: str) -> Any:
    if tag in ("opencv-matrix", "opencv-nd-matrix"):
        return matrix(path, value, where, nd=tag == "opencv-nd-matrix")
    return value


# ---------------------------------------------------------------------- YAML
class _Yaml:
    def __init__(self, path: Any, text: str) -> None:
        self.path, self.s, self.n = path, text, len(text)

    def where(self, pos: int, key: Optional[str] = None) -> str:
        line = self.s.count("\n", 0, pos) + 1
        col = pos - (self.s.rfind("\n", 0, pos) + 1) + 1
        return f"line {line}, column {col}" + (f", key {key!r}" if key else "")

    def err(self, pos: int, msg: str, key: Optional[str] = None) -> CameraFileError:
        return CameraFileError(self.path, msg, self.where(pos, key))

    def col(self, pos: int) -> int:
        return pos - (self.s.rfind("\n", 0, pos) + 1)

    def skip(self, pos: int) -> int:
        """Past spaces, newlines and comments; refuses tabs and control characters."""
        m = _BLANK.match(self.s, pos)
        if m:
            pos = m.end()
        if pos < self.n:
            c = self.s[pos]
            if c == "\t":
                raise self.err(pos, "tab character (OpenCV's YAML reader refuses tabs outside comments)")
            if c < " " and c not in "\r\n":
                raise self.err(pos, f"invalid control character {c!r}")
        return pos

    def eol(self, pos: int) -> bool:
        """True if only spaces/comment remain on this line."""
        while pos < self.n and self.s[pos] == " ":
            pos += 1
        return pos >= self.n or self.s[pos] in "\r\n#"

    def inline(self, pos: int) -> int:
        while pos < self.n and self.s[pos] == " ":
            pos += 1
        if pos < self.n and self.s[pos] == "\t":
            raise self.err(pos, "tab character (OpenCV's YAML reader refuses tabs outside comments)")
        return pos

    def document(self) -> Dict[str, Any]:
        pos = 1 if self.s.startswith("\ufeff") else 0
        root: Any = None
        while True:
            pos = self.skip(pos)
            if pos >= self.n:
                break
            s = self.s
            if s[pos] == "%":
                if s.startswith("%YAML", pos) and not (s.startswith("%YAML:1.", pos) or s.startswith("%YAML 1.", pos)):
                    raise self.err(pos, "unsupported YAML version (OpenCV reads 1.x)")
                nl = s.find("\n", pos)
                pos = self.n if nl < 0 else nl
                continue
            if s.startswith("---", pos) or s.startswith("...", pos):
                pos += 3
                continue
            if root is not None:
                raise self.err(pos, "a second YAML document; camgeo reads files with one")
            root, pos = self.value(pos, 0, False, 0, None)
            if not isinstance(root, dict):
                raise self.err(pos, "the top level must be a mapping of keys")
        if root is None:
            raise CameraFileError(self.path, "empty OpenCV YAML file (no keys)")
        return root

    def value(self, pos: int, indent: int, flow: bool, depth: int, key: Optional[str]) -> Tuple[Any, int]:
        if depth > MAX_DEPTH:
            raise self.err(pos, f"nesting deeper than {MAX_DEPTH} levels")
        s = self.s
        c = s[pos]
        if c == "!":
            end = pos
            while end < self.n and s[end] not in " \r\n,]}":
                end += 1
            tag = s[pos:end].lstrip("!^")
            if tag.startswith("<tag:yaml.org,2002:") and tag.endswith(">"):
                tag = tag[len("<tag:yaml.org,2002:"):-1]
            if not tag:
                raise self.err(pos, "empty type name after '!'", key)
            if tag == "binary":
                raise self.err(pos, "base64 (!!binary) data is not supported; write the file as text", key)
            q = self.skip(end)
            if q >= self.n or (not flow and self.s.rfind("\n", pos, q) >= 0 and self.col(q) < indent) or s[q] in ",]}":
                val: Any = None
                nxt = q if q < self.n and s[q] in ",]}" else end
            else:
                val, nxt = self.value(q, indent, flow, depth, key)
            return _typed(self.path, tag, val, self.where(pos, key)), nxt
        if c in "[{":
            return self.flow(pos, depth, key)
        if c in "\"'":
            return self.quoted(pos, key)
        if c in "&*":
            raise self.err(pos, "YAML anchors and aliases are not supported", key)
        if c in "|>" and not flow:
            raise self.err(pos, "multi-line text literals are not supported", key)
        if c == "?" and not flow:
            raise self.err(pos, "complex keys are not supported", key)
        if flow:
            end = pos
            while end < self.n and s[end] not in ",]}\r\n" and not (s[end] == "#" and s[end - 1] == " "):
                end += 1
            return scalar(s[pos:end].rstrip(" ")), end
        if c == "-" and (pos + 1 >= self.n or s[pos + 1] in " \r\n"):
            return self.block_seq(pos, depth, key)
        end = pos
        while end < self.n and s[end] not in "\r\n" and not (s[end] == "#" and s[end - 1] == " "):
            if s[end] == ":":
                return self.block_map(pos, depth)
            end += 1
        return scalar(s[pos:end].rstrip(" \t")), end

    def quoted(self, pos: int, key: Optional[str]) -> Tuple[str, int]:
        s, q = self.s, self.s[pos]
        out: List[str] = []
        i = pos + 1
        while True:
            if i >= self.n or s[i] in "\r\n":
                raise self.err(pos, "unterminated string (strings end on their line)", key)
            c = s[i]
            if c == q:
                if q == "'" and i + 1 < self.n and s[i + 1] == "'":
                    out.append("'")
                    i += 2
                    continue
                return "".join(out), i + 1
            if c == "\\" and q == '"':
                d = s[i + 1] if i + 1 < self.n else ""
                if d == "x" and re.match(r"[0-9a-fA-F]{2}", s[i + 2:i + 4]):
                    out.append(chr(int(s[i + 2:i + 4], 16)))
                    i += 4
                    continue
                out.append({"n": "\n", "r": "\r", "t": "\t"}.get(d, d))
                i += 2
                continue
            out.append(c)
            i += 1

    def check_end(self, pos: int, key: Optional[str]) -> None:
        if not self.eol(pos):
            raise self.err(self.inline(pos), "unexpected text after the value", key)

    def block_map(self, pos: int, depth: int) -> Tuple[Dict[str, Any], int]:
        s, indent = self.s, self.col(pos)
        out: Dict[str, Any] = {}
        while True:
            if s[pos] == "-":
                raise self.err(pos, "a key may not start with '-' (a sequence item where a key was expected)")
            colon = pos
            while colon < self.n and s[colon] not in ":\r\n":
                colon += 1
            if colon >= self.n or s[colon] != ":":
                raise self.err(pos, f"expected 'key: value', got {s[pos:colon].strip()!r:.60}")
            key = s[pos:colon].rstrip(" ")
            if not key:
                raise self.err(pos, "empty key")
            if key in out:
                raise self.err(pos, f"duplicate key {key!r}")
            p = self.inline(colon + 1)
            if self.eol(p):
                q = self.skip(p)
                if q < self.n and self.col(q) > indent and not s.startswith("...", q):
                    val, pos = self.value(q, indent + 1, False, depth + 1, key)
                elif q < self.n and self.col(q) == indent and s[q] == "-" and (q + 1 >= self.n or s[q + 1] in " \r\n"):
                    val, pos = self.block_seq(q, depth + 1, key)  # a sequence at its key's indentation
                else:
                    val, pos = None, p
            else:
                val, pos = self.value(p, indent + 1, False, depth + 1, key)
            self.check_end(pos, key)
            out[key] = val
            end, pos = pos, self.skip(pos)
            if pos >= self.n or s.startswith("...", pos) or s.startswith("---", pos):
                return out, end
            c = self.col(pos)
            if c < indent:
                return out, end
            if c > indent:
                raise self.err(pos, "incorrect indentation (deeper than the keys before it)")

    def block_seq(self, pos: int, depth: int, key: Optional[str]) -> Tuple[List[Any], int]:
        s, indent = self.s, self.col(pos)
        out: List[Any] = []
        while True:
            p = self.inline(pos + 1)
            if self.eol(p):
                q = self.skip(p)
                if q < self.n and self.col(q) > indent:
                    val, pos = self.value(q, indent + 1, False, depth + 1, key)
                else:
                    val, pos = None, p
            else:
                val, pos = self.value(p, indent + 1, False, depth + 1, key)
            self.check_end(pos, key)
            out.append(val)
            end, pos = pos, self.skip(pos)
            if pos >= self.n or s.startswith("...", pos) or s.startswith("---", pos):
                return out, end
            c = self.col(pos)
            if c < indent or (s[pos] != "-" and c == indent):
                return out, end
            if c > indent:
                raise self.err(pos, "incorrect indentation inside a sequence")

    def flow(self, pos: int, depth: int, key: Optional[str]) -> Tuple[Any, int]:
        s, start = self.s, pos
        close = "]" if s[pos] == "[" else "}"
        items: List[Any] = []
        mapping: Dict[str, Any] = {}
        pos += 1
        first = True
        while True:
            pos = self.skip(pos)
            if pos >= self.n:
                raise self.err(start, f"unterminated '{s[start]}' (no closing '{close}')", key)
            c = s[pos]
            if c in "]}":
                if c != close:
                    raise self.err(pos, f"wrong closing bracket {c!r} (expected {close!r})", key)
                return (items if close == "]" else mapping), pos + 1
            if not first:
                if c != ",":
                    raise self.err(pos, "missing ',' between the elements", key)
                pos = self.skip(pos + 1)
                if pos < self.n and s[pos] == close:
                    continue
                if pos >= self.n:
                    continue
            if close == "}":
                colon = pos
                while colon < self.n and s[colon] not in ":,}\r\n":
                    colon += 1
                if colon >= self.n or s[colon] != ":":
                    raise self.err(pos, "expected 'key: value' inside '{...}'", key)
                k = s[pos:colon].strip().strip("\"'")
                if not k or k in mapping:
                    raise self.err(pos, f"empty or duplicate key {k!r}", key)
                pos = self.skip(colon + 1)
                if pos >= self.n:
                    continue
                val, pos = self.value(pos, 0, True, depth + 1, k)
                mapping[k] = val
            else:
                val, pos = self.value(pos, 0, True, depth + 1, key)
                items.append(val)
            first = False


def parse_yaml(path: Any, text: str) -> Dict[str, Any]:
    """The top-level mapping of an OpenCV ``%YAML:1.0`` file."""
    return _Yaml(path, text).document()


# ----------------------------------------------------------------------- XML
_TOKEN = re.compile(r'"[^"]*"|\S+')


def _xml_text(path: Any, text: str, where: str) -> Any:
    body = (text or "").strip()
    toks = _TOKEN.findall(body)
    if any('"' in t[1:-1] or (t.startswith('"') != t.endswith('"')) for t in toks) or (
            len(toks) > 1 and body.startswith('"') and body.endswith('"') and body.count('"') > 2
            and not all(t.startswith('"') for t in toks)):
        return body[1:-1] if body.startswith('"') and body.endswith('"') else body
    vals = [t[1:-1] if t.startswith('"') and len(t) > 1 else scalar(t) for t in toks]
    if not vals:
        return None
    return vals[0] if len(vals) == 1 else vals


def parse_xml(path: Any, data: bytes) -> Dict[str, Any]:
    """The top-level mapping of an OpenCV ``<opencv_storage>`` XML file."""
    import xml.etree.ElementTree as ET

    if re.search(rb"<!\s*(?:doctype|entity)", data, re.IGNORECASE):
        raise CameraFileError(path, "XML with a DOCTYPE/ENTITY declaration is refused (OpenCV never writes one; "
                                    "entities could expand without bound)")
    class _Builder(ET.TreeBuilder):
        depth = 0

        def start(self, tag: Any, attrs: Any) -> Any:
            self.depth += 1
            if self.depth > MAX_DEPTH + 1:
                raise CameraFileError(path, f"XML nesting deeper than {MAX_DEPTH} levels", f"element <{tag}>")
            return super().start(tag, attrs)

        def end(self, tag: Any) -> Any:
            self.depth -= 1
            return super().end(tag)

    parser = ET.XMLParser(target=_Builder())
    try:
        parser.feed(data)
        root = parser.close()
    except ET.ParseError as exc:
        line, col = exc.position
        raise CameraFileError(path, f"invalid XML: {exc}", f"line {line}, column {col + 1}") from None
    if root is None or root.tag != "opencv_storage":
        raise CameraFileError(path, f"expected the root element <opencv_storage>, got <{getattr(root, 'tag', '')}>")

    def node(el: Any, where: str, depth: int) -> Any:
        children = list(el)
        if not children:
            val = _xml_text(path, el.text, where)
        elif all(c.tag == "_" for c in children):
            val = [node(c, f"{where}[{i}]", depth + 1) for i, c in enumerate(children)]
        else:
            val = {}
            for c in children:
                if c.tag in val:
                    raise CameraFileError(path, f"duplicate element <{c.tag}>", where)
                val[c.tag] = node(c, f"{where}/{c.tag}", depth + 1)
        tid = el.get("type_id")
        if tid in ("opencv-matrix", "opencv-nd-matrix"):
            if isinstance(val, dict) and "data" in val and not isinstance(val["data"], list):
                val["data"] = [] if val["data"] is None else [val["data"]]
            return matrix(path, val, where, nd=tid == "opencv-nd-matrix")
        return val

    out = {}
    for c in root:
        if c.tag in out:
            raise CameraFileError(path, f"duplicate element <{c.tag}>")
        out[c.tag] = node(c, c.tag, 1)
    return out


# ---------------------------------------------------------------------- JSON
def parse_json(path: Any, doc: Any) -> Dict[str, Any]:
    """An already-parsed FileStorage JSON document with its matrices converted."""

    def conv(v: Any, where: str) -> Any:
        if isinstance(v, dict):
            tid = v.get("type_id")
            if tid in ("opencv-matrix", "opencv-nd-matrix"):
                return matrix(path, v, where, nd=tid == "opencv-nd-matrix")
            return {k: conv(x, f"{where}/{k}") for k, x in v.items()}
        if isinstance(v, list):
            return [conv(x, f"{where}[{i}]") for i, x in enumerate(v)]
        if isinstance(v, str) and v.startswith("$base64$"):
            raise CameraFileError(path, "base64-encoded data is not supported", where)
        return v

    if not isinstance(doc, dict):
        raise CameraFileError(path, "the top level must be an object")
    return {k: conv(v, k) for k, v in doc.items()}


def parse(path: Any, data: bytes) -> Dict[str, Any]:
    """Any FileStorage file (YAML, XML or JSON) by its content."""
    kind = is_filestorage(data[:4096])
    if kind == "xml":
        return parse_xml(path, data)
    text = decode(path, data)
    if kind == "yaml":
        return parse_yaml(path, text)
    if text.lstrip().startswith("{"):
        return parse_json(path, load_json_text(path, text))
    raise CameraFileError(path, "not an OpenCV FileStorage file (expected a %YAML:1.0 first line, "
                                "<opencv_storage> XML or a JSON object)")
