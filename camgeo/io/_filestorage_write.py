"""The OpenCV ``cv::FileStorage`` writers: YAML, XML and JSON in OpenCV's own layout.

``%YAML:1.0`` + ``---`` with three-space indentation and ``!!opencv-matrix``;
``<?xml ...?><opencv_storage>`` with ``type_id="opencv-matrix"``; JSON with
``{"type_id": "opencv-matrix", ...}`` objects -- files that ``cv2.FileStorage`` and
:mod:`camgeo.io._filestorage` (which re-exports these writers) read back.

Values: numbers, strings, flat lists, lists of number rows, NumPy arrays (1-D as a
column, written with ``dt: d``) and nested dicts of those.  The YAML and XML writers
share one walk over the values (:class:`_Writer`); each spells out the six node kinds.
"""

from __future__ import annotations

import json
import math
from typing import Any, Dict, Iterable, List, Optional, Tuple

import numpy as np


def _num(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    f = float(v)
    if not math.isfinite(f):
        return ".Nan" if math.isnan(f) else (".Inf" if f > 0 else "-.Inf")
    r = repr(f)
    return r if ("." in r or "e" in r or "n" in r) else r + "."


def _qstr(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _wrap(vals: List[str], lead: str, width: int = 100) -> List[str]:
    lines, cur = [], ""
    for v in vals:
        if cur and len(lead) + len(cur) + len(v) + 2 > width:
            lines.append(cur + ",")
            cur = v
        else:
            cur = f"{cur}, {v}" if cur else v
    lines.append(cur)
    return lines


def _matrix(v: Any) -> np.ndarray:
    """A NumPy value as the float64 2-D matrix that is written (1-D: one column)."""
    m = np.asarray(v, dtype=np.float64)
    return m.reshape(-1, 1) if m.ndim == 1 else m


class _Writer:
    """One walk over ``(key, value)`` entries: each value goes to the method of its node kind."""

    indent = ""

    def __init__(self) -> None:
        self.out: List[str] = []

    def node(self, key: str, v: Any, ind: str) -> None:
        if isinstance(v, np.ndarray):
            self.matrix(key, _matrix(v), ind)
        elif isinstance(v, dict):
            self.mapping(key, v, ind)
        elif isinstance(v, (list, tuple)) and any(isinstance(x, (list, tuple)) for x in v):
            self.rows(key, v, ind)
        elif isinstance(v, (list, tuple)):
            self.sequence(key, v, ind)
        elif isinstance(v, str):
            self.string(key, v, ind)
        else:
            self.number(key, v, ind)

    def children(self, v: Dict[str, Any], ind: str) -> None:
        for k, x in v.items():
            self.node(k, x, ind + self.indent)

    def matrix(self, key: str, m: np.ndarray, ind: str) -> None:
        raise NotImplementedError

    def mapping(self, key: str, v: Dict[str, Any], ind: str) -> None:
        raise NotImplementedError

    def rows(self, key: str, v: Any, ind: str) -> None:
        raise NotImplementedError

    def sequence(self, key: str, v: Any, ind: str) -> None:
        raise NotImplementedError

    def string(self, key: str, v: str, ind: str) -> None:
        raise NotImplementedError

    def number(self, key: str, v: Any, ind: str) -> None:
        raise NotImplementedError


class _YamlWriter(_Writer):
    indent = "   "

    def __init__(self, comments: Optional[Dict[str, str]]) -> None:
        super().__init__()
        self.comments = comments or {}
        self.out += ["%YAML:1.0", "---"]

    def node(self, key: str, v: Any, ind: str) -> None:
        if key in self.comments and not ind:
            self.out.append(f"# {self.comments[key]}")
        super().node(key, v, ind)

    def matrix(self, key: str, m: np.ndarray, ind: str) -> None:
        sub = ind + "   "
        self.out.append(f"{ind}{key}: !!opencv-matrix")
        self.out.extend([f"{sub}rows: {m.shape[0]}", f"{sub}cols: {m.shape[1]}", f"{sub}dt: d"])
        lines = _wrap([_num(x) for x in m.ravel()], sub + "data: [ ")
        self.out.append(f"{sub}data: [ " + lines[0] + (" ]" if len(lines) == 1 else ""))
        for i, ln in enumerate(lines[1:], 1):
            self.out.append(f"{sub}       {ln}" + (" ]" if i == len(lines) - 1 else ""))

    def mapping(self, key: str, v: Dict[str, Any], ind: str) -> None:
        self.out.append(f"{ind}{key}:")
        self.children(v, ind)

    def rows(self, key: str, v: Any, ind: str) -> None:
        self.out.append(f"{ind}{key}:")
        self.out.extend(f"{ind}   - [ " + ", ".join(_num(x) for x in row) + " ]" for row in v)

    def sequence(self, key: str, v: Any, ind: str) -> None:
        self.out.append(f"{ind}{key}: [ " + ", ".join(_qstr(x) if isinstance(x, str) else _num(x) for x in v) + " ]")

    def string(self, key: str, v: str, ind: str) -> None:
        self.out.append(f"{ind}{key}: {_qstr(v)}")

    def number(self, key: str, v: Any, ind: str) -> None:
        self.out.append(f"{ind}{key}: {_num(v)}")


def _xml_str(s: str) -> str:
    """An XML string value as OpenCV writes it: quoted, with entities for ``& < > "``."""
    return '"' + s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;") + '"'


class _XmlWriter(_Writer):
    indent = "  "

    def __init__(self) -> None:
        super().__init__()
        self.out += ['<?xml version="1.0"?>', "<opencv_storage>"]

    def matrix(self, key: str, m: np.ndarray, ind: str) -> None:
        self.out.append(f'{ind}<{key} type_id="opencv-matrix">')
        self.out.extend([f"{ind}  <rows>{m.shape[0]}</rows>", f"{ind}  <cols>{m.shape[1]}</cols>", f"{ind}  <dt>d</dt>"])
        self.out.append(f"{ind}  <data>\n{ind}    " + " ".join(_num(x) for x in m.ravel()) + f"</data></{key}>")

    def mapping(self, key: str, v: Dict[str, Any], ind: str) -> None:
        self.out.append(f"{ind}<{key}>")
        self.children(v, ind)
        self.out.append(f"{ind}</{key}>")

    def rows(self, key: str, v: Any, ind: str) -> None:
        self.out.append(f"{ind}<{key}>")
        self.out.extend(f"{ind}  <_>" + " ".join(_num(x) for x in row) + "</_>" for row in v)
        self.out.append(f"{ind}</{key}>")

    def sequence(self, key: str, v: Any, ind: str) -> None:
        self.out.append(f"{ind}<{key}>" + " ".join(_xml_str(x) if isinstance(x, str) else _num(x) for x in v)
                        + f"</{key}>")

    def string(self, key: str, v: str, ind: str) -> None:
        self.out.append(f"{ind}<{key}>{_xml_str(v)}</{key}>")

    def number(self, key: str, v: Any, ind: str) -> None:
        self.out.append(f"{ind}<{key}>{_num(v)}</{key}>")


def dump_yaml(entries: Iterable[Tuple[str, Any]], comments: Optional[Dict[str, str]] = None) -> str:
    """An OpenCV ``%YAML:1.0`` file of ``(key, value)`` pairs.

    Values: numbers, strings, flat lists of numbers, 2-D NumPy arrays
    (written as ``!!opencv-matrix`` with ``dt: d``), or nested dicts of those.
    ``comments`` maps a key to a comment line written above it.
    """
    w = _YamlWriter(comments)
    for k, v in entries:
        w.node(k, v, "")
    return "\n".join(w.out) + "\n"


def dump_xml(entries: Iterable[Tuple[str, Any]]) -> str:
    """An OpenCV ``<opencv_storage>`` XML file of ``(key, value)`` pairs (values as in :func:`dump_yaml`)."""
    w = _XmlWriter()
    for k, v in entries:
        w.node(k, v, "")
    w.out.append("</opencv_storage>")
    return "\n".join(w.out) + "\n"


def dump_json(entries: Iterable[Tuple[str, Any]]) -> str:
    """An OpenCV FileStorage JSON file of ``(key, value)`` pairs."""

    def conv(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            m = _matrix(v)
            return {"type_id": "opencv-matrix", "rows": m.shape[0], "cols": m.shape[1], "dt": "d",
                    "data": [float(x) for x in m.ravel()]}
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    return json.dumps({k: conv(v) for k, v in entries}, indent=4) + "\n"
