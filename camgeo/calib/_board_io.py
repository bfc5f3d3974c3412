"""Board parameters: their checks, the spec strings of the command line, and the board files
(Kalibr's target YAML, camgeo's own JSON / YAML), read with camgeo.io's strict readers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Tuple

from ..io import _base as base
from . import _board_layout as lay

__all__ = ["KINDS", "check_params", "parse_spec", "format_spec", "from_mapping", "to_mapping", "load", "save",
           "file_error"]

KINDS = ("chessboard", "charuco", "aprilgrid")
FORMAT = "camgeo-board"
VERSION = 1
#: the parameters of each kind, in the order of the spec string and the files
FIELDS: Dict[str, Tuple[str, ...]] = {
    "chessboard": ("cols", "rows", "square", "square_y"),
    "charuco": ("cols", "rows", "square", "marker", "dictionary", "legacy"),
    "aprilgrid": ("cols", "rows", "tag_size", "tag_spacing", "family"),
}
_OPTIONAL = {"square_y", "dictionary", "legacy", "family"}
_DICT_NAMES = {name.upper(): name for name in lay.DICTIONARIES}
_KALIBR_APRIL = {"tagCols": "cols", "tagRows": "rows", "tagSize": "tag_size", "tagSpacing": "tag_spacing"}
_KALIBR_CHESS = {"targetCols": "cols", "targetRows": "rows", "colSpacingMeters": "square",
                 "rowSpacingMeters": "square_y"}


def file_error(path: Path, message: str, where: Optional[str] = None) -> base.CameraFileError:
    """The error of a board file (a ``ValueError`` naming the file and the key)."""
    return base.CameraFileError(path, message, where)


def _dictionary(name: Any) -> str:
    if not isinstance(name, str):
        raise TypeError(f"dictionary must be the name of an OpenCV ArUco dictionary, got {name!r}")
    key = name.strip().upper()
    key = key if key.startswith("DICT_") else "DICT_" + key
    if key not in _DICT_NAMES:
        raise ValueError(f"dictionary {name!r} is not an OpenCV ArUco dictionary; one of: "
                         f"{', '.join(lay.DICTIONARIES)}")
    return _DICT_NAMES[key]


def _family(name: Any) -> str:
    if not isinstance(name, str) or name.strip().lower().removeprefix("tag").removeprefix("t") != "36h11":
        raise ValueError(f"family must be '36h11' (the AprilTag family Kalibr's AprilGrid uses), got {name!r}")
    return "36h11"


def check_params(kind: Any, params: Mapping[str, Any]) -> Dict[str, Any]:
    """The checked, normalised parameters of a board of ``kind`` (errors name the parameter)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    unknown = set(params) - set(FIELDS[kind])
    if unknown:
        raise TypeError(f"unknown parameter(s) {', '.join(sorted(unknown))} for a {kind} board")
    missing = [k for k in FIELDS[kind] if k not in params and k not in _OPTIONAL]
    if missing:
        raise TypeError(f"a {kind} board needs {', '.join(missing)}")
    least = {"chessboard": 3, "charuco": 2, "aprilgrid": 1}[kind]
    p: Dict[str, Any] = {"cols": lay.check_count("cols", params["cols"], least),
                         "rows": lay.check_count("rows", params["rows"], least)}
    if kind == "chessboard":
        p["square"] = lay.check_positive("square", params["square"])
        p["square_y"] = lay.check_positive("square_y", params.get("square_y", p["square"]))
    elif kind == "charuco":
        p["square"] = lay.check_positive("square", params["square"])
        p["marker"] = lay.check_positive("marker", params["marker"])
        if p["marker"] >= p["square"]:
            raise ValueError(f"marker ({p['marker']} m) must be smaller than square ({p['square']} m)")
        p["dictionary"] = _dictionary(params.get("dictionary", "DICT_5X5_100"))
        legacy = params.get("legacy", False)
        if not isinstance(legacy, bool):
            raise TypeError(f"legacy must be True or False, got {legacy!r}")
        p["legacy"] = legacy
        need = len(lay.charuco_marker_cells(p["cols"], p["rows"], legacy))
        have = lay.DICTIONARIES[p["dictionary"]][1]
        if need > have:
            raise ValueError(f"a {p['cols']}x{p['rows']} ChArUco board needs {need} markers; dictionary "
                             f"{p['dictionary']} has {have}")
    else:
        p["tag_size"] = lay.check_positive("tag_size", params["tag_size"])
        p["tag_spacing"] = lay.check_positive("tag_spacing", params["tag_spacing"])
        if p["tag_spacing"] > 10:
            raise ValueError(f"tag_spacing is the gap as a fraction of tag_size (Kalibr's tagSpacing, e.g. 0.3), "
                             f"got {p['tag_spacing']}")
        p["family"] = _family(params.get("family", "36h11"))
        if p["cols"] * p["rows"] > 587:
            raise ValueError(f"an AprilGrid of {p['cols']}x{p['rows']} tags needs more than the 587 tags of 36h11")
    return p


# ------------------------------------------------------------------ spec strings
def _g(x: float) -> str:
    return repr(float(x))


def format_spec(kind: str, p: Mapping[str, Any]) -> str:
    """``chessboard:9x6:0.025``, ``charuco:COLSxROWS:SQUARE:MARKER:DICT[:legacy]``, ``aprilgrid:COLSxROWS:TAG:SPACING``."""
    head = f"{kind}:{p['cols']}x{p['rows']}"
    if kind == "chessboard":
        sq = _g(p["square"]) + ("" if p["square_y"] == p["square"] else "x" + _g(p["square_y"]))
        return f"{head}:{sq}"
    if kind == "charuco":
        return f"{head}:{_g(p['square'])}:{_g(p['marker'])}:{p['dictionary']}" + (":legacy" if p["legacy"] else "")
    return f"{head}:{_g(p['tag_size'])}:{_g(p['tag_spacing'])}"


def _spec_number(spec: str, field: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"board spec {spec!r}: {field} must be a number (metres), got {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise ValueError(f"board spec {spec!r}: {field} must be a finite positive number, got {text!r}")
    return v


def _spec_size(spec: str, text: str) -> Tuple[int, int]:
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(s.strip().isdigit() for s in parts):
        raise ValueError(f"board spec {spec!r}: COLSxROWS must be two integers like 9x6, got {text!r}")
    return int(parts[0]), int(parts[1])


_USAGE = {"chessboard": "chessboard:COLSxROWS:SQUARE (inner corners, metres)",
          "charuco": "charuco:COLSxROWS:SQUARE:MARKER[:DICT][:legacy] (squares, metres)",
          "aprilgrid": "aprilgrid:COLSxROWS:TAG:SPACING (tags, metres, spacing as a fraction of TAG)"}


def _spec_fields(spec: str, kind: str, rest: list) -> Dict[str, Any]:
    need, most = {"chessboard": (2, 2), "charuco": (3, 5), "aprilgrid": (3, 4)}[kind]
    if not need <= len(rest) <= most:
        raise ValueError(f"board spec {spec!r}: expected {_USAGE[kind]}")
    cols, rows = _spec_size(spec, rest[0])
    out: Dict[str, Any] = {"cols": cols, "rows": rows}
    if kind == "chessboard":
        sq = rest[1].lower().split("x")
        if len(sq) > 2:
            raise ValueError(f"board spec {spec!r}: SQUARE must be a number or WIDTHxHEIGHT, got {rest[1]!r}")
        out["square"] = _spec_number(spec, "SQUARE", sq[0])
        out["square_y"] = _spec_number(spec, "SQUARE", sq[-1])
    elif kind == "charuco":
        out["square"] = _spec_number(spec, "SQUARE", rest[1])
        out["marker"] = _spec_number(spec, "MARKER", rest[2])
        extra = rest[3:]
        if extra and extra[-1].strip().lower() == "legacy":
            out["legacy"] = True
            extra = extra[:-1]
        if len(extra) > 1:
            raise ValueError(f"board spec {spec!r}: expected {_USAGE[kind]}")
        if extra:
            out["dictionary"] = extra[0]
    else:
        out["tag_size"] = _spec_number(spec, "TAG", rest[1])
        out["tag_spacing"] = _spec_number(spec, "SPACING", rest[2])
        if len(rest) == 4:
            out["family"] = rest[3]
    return out


def parse_spec(spec: Any) -> Tuple[str, Dict[str, Any]]:
    """``(kind, params)`` of a spec string; a ValueError names the bad field."""
    if not isinstance(spec, str):
        raise TypeError(f"board spec must be a string like 'chessboard:9x6:0.025', got {type(spec).__name__}")
    fields = [f.strip() for f in spec.strip().split(":")]
    kind = {"checkerboard": "chessboard"}.get(fields[0].lower(), fields[0].lower())
    if kind not in KINDS:
        raise ValueError(f"board spec {spec!r}: unknown board type {fields[0]!r}; one of: "
                         + "; ".join(_USAGE.values()))
    params = _spec_fields(spec, kind, fields[1:])
    try:
        check_params(kind, params)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"board spec {spec!r}: {exc}") from None
    return kind, params


# ------------------------------------------------------------------- mappings
def to_mapping(kind: str, p: Mapping[str, Any]) -> Dict[str, Any]:
    out: Dict[str, Any] = {"format": FORMAT, "version": VERSION, "type": kind}
    out.update({k: p[k] for k in FIELDS[kind]})
    return out


def from_mapping(d: Any, where: str) -> Tuple[str, Dict[str, Any]]:
    """``(kind, params)`` of camgeo's board mapping; errors name the key (``where/key``)."""
    if not isinstance(d, Mapping):
        raise TypeError(f"{where}: expected a mapping, got {type(d).__name__}")
    if d.get("format", FORMAT) != FORMAT:
        raise ValueError(f"{where}/format: expected {FORMAT!r}, got {d.get('format')!r}")
    if "version" in d and d["version"] != VERSION:
        raise ValueError(f"{where}/version: this camgeo reads version {VERSION}, got {d['version']!r}")
    if "type" not in d:
        raise ValueError(f"{where}: missing key 'type' ({', '.join(KINDS)})")
    kind = d["type"]
    if kind not in KINDS:
        raise ValueError(f"{where}/type: expected one of {', '.join(KINDS)}, got {kind!r}")
    allowed = set(FIELDS[kind]) | {"format", "version", "type"}
    for k in d:
        if k not in allowed:
            raise ValueError(f"{where}/{k}: unknown key for a {kind} board; keys: {', '.join(FIELDS[kind])}")
    params = {k: d[k] for k in FIELDS[kind] if k in d}
    for k in FIELDS[kind]:
        if k not in d and k not in _OPTIONAL:
            raise ValueError(f"{where}: missing key {k!r} of a {kind} board")
    try:
        check_params(kind, params)
    except (TypeError, ValueError) as exc:
        key = next((k for k in FIELDS[kind] if str(exc).startswith(k + " ")), None)
        raise ValueError(f"{where}/{key}: {exc}" if key else f"{where}: {exc}") from None
    return kind, params


# ---------------------------------------------------------------------- files
def _kalibr(path: Path, doc: Mapping[str, Any]) -> Tuple[str, Dict[str, Any]]:
    target = doc["target_type"]
    table = {"aprilgrid": _KALIBR_APRIL, "checkerboard": _KALIBR_CHESS}.get(target)  # type: ignore[call-overload]
    if table is None:
        what = "circle grids are not supported" if target == "circlegrid" else "expected aprilgrid or checkerboard"
        raise file_error(path, f"target_type {target!r}: {what}", "target_type")
    params: Dict[str, Any] = {}
    for key, name in table.items():
        value = base.get(path, doc, key, "target", "integer" if name in ("cols", "rows") else "number")
        if name in ("cols", "rows"):
            params[name] = base.integer(path, value, key, 10000)
        else:
            params[name] = base.number(path, value, key)
    return ("aprilgrid" if target == "aprilgrid" else "chessboard"), params


def load(path: Path) -> Tuple[str, Dict[str, Any]]:
    """``(kind, params)`` from a board file (Kalibr target YAML or camgeo JSON / YAML)."""
    text = base.read_text(path)
    if text.lstrip().startswith("{"):
        doc = base.load_json_text(path, text)
    else:
        doc = base.parse_yaml_text(path, text)
    if not isinstance(doc, Mapping):
        raise file_error(path, f"expected a mapping (a Kalibr target or a camgeo board), got {type(doc).__name__}")
    if "target_type" in doc:
        return _kalibr(path, doc)
    if "type" not in doc and "format" not in doc:
        have = ", ".join(map(str, doc)) or "none"
        raise file_error(path, f"not a board file: expected Kalibr's 'target_type' or camgeo's 'type' key; "
                               f"keys present: {have}")
    try:
        return from_mapping(doc, "board")
    except (TypeError, ValueError) as exc:
        raise file_error(path, str(exc).removeprefix("board: ")) from None


def save(kind: str, p: Mapping[str, Any], path: Path, format: Optional[str]) -> None:
    """Write a board file (``json``, ``yaml`` or ``kalibr``)."""
    if format is None:
        ext = path.suffix.lower()
        if ext not in (".json", ".yaml", ".yml"):
            raise ValueError(f"path {str(path)!r}: cannot tell the format from the extension {ext!r}; "
                             f"use .json, .yaml or format='json' / 'yaml' / 'kalibr'")
        format = "json" if ext == ".json" else "yaml"
    if format not in ("json", "yaml", "kalibr"):
        raise ValueError(f"format must be 'json', 'yaml' or 'kalibr', got {format!r}")
    if format == "json":
        path.write_text(json.dumps(to_mapping(kind, p), indent=2) + "\n", encoding="utf-8")
        return
    import yaml

    if format == "yaml":
        doc = to_mapping(kind, p)
    elif kind == "charuco":
        raise ValueError("format 'kalibr': Kalibr has no ChArUco target (save it as 'json' or 'yaml')")
    else:
        table = _KALIBR_APRIL if kind == "aprilgrid" else _KALIBR_CHESS
        doc = {"target_type": "aprilgrid" if kind == "aprilgrid" else "checkerboard"}
        doc.update({key: p[name] for key, name in table.items()})
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
