"""Shared machinery of the camera-file readers and writers: errors, the format
registry, small typed accessors that name the file and key of every problem."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from .._lookup import Lookup
from ..cameras import CameraModel
from . import _filestorage
from ._limits import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_IMAGE_SIDE,
    MAX_MATRIX_ELEMENTS,
    CameraFileError,
    decode,
    is_filestorage,
    load_json_text,
)

__all__ = ["CameraFileError", "FileFormat", "RigData", "register_format", "formats", "Cameras", "MAX_FILE_BYTES",
           "MAX_DEPTH", "MAX_IMAGE_SIDE", "MAX_MATRIX_ELEMENTS"]

Cameras = Dict[Any, CameraModel]

@dataclass(frozen=True)
class FileFormat:
    """One camera file format.

    ``sniff(path, head)`` says whether the file (``head`` = its first bytes)
    is unambiguously this format; ``read(path, options)`` returns
    ``{name_or_id: camera}``; ``write(cameras, path, options)`` writes them.
    """

    name: str
    description: str
    extensions: Tuple[str, ...]
    read: Callable[[Path, Dict[str, Any]], Cameras]
    write: Optional[Callable[[Cameras, Path, Dict[str, Any]], None]]
    sniff: Callable[[Path, bytes], bool]
    multi: bool = False
    models: Tuple[str, ...] = field(default_factory=tuple)
    #: ``read_rig(path, options) -> RigData`` for formats that carry extrinsics.
    read_rig: Optional[Callable[[Path, Dict[str, Any]], RigData]] = None
    #: ``write_rig(rig, path, options)``.
    write_rig: Optional[Callable[[Any, Path, Dict[str, Any]], None]] = None


@dataclass
class RigData:
    """What a file says about a rig: named cameras and rigid transforms
    ``(dst, src, T_dst_src)`` (4x4, maps points in frame ``src`` to frame ``dst``)."""

    cameras: Dict[str, CameraModel]
    transforms: List[Tuple[str, str, Any]] = field(default_factory=list)


#: Largest deviation of ``R^T R`` from identity accepted in a rigid transform read from a file.
RIGID_TOL = 1e-5


def rigid(path: Path, value: Any, where: str) -> Any:
    """A 4x4 rigid transform from a 4x4 or 3x4 matrix (any layout :func:`matrix` reads)."""
    import numpy as np

    T = matrix(path, value, where, [(4, 4), (3, 4)])
    if T.shape == (3, 4):
        T = np.vstack([T, [0.0, 0.0, 0.0, 1.0]])
    if not np.isfinite(T).all():
        raise CameraFileError(path, "transform has non-finite entries", where)
    if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > 0:
        raise CameraFileError(path, f"the last row of a rigid transform must be [0, 0, 0, 1], got {T[3].tolist()}",
                              where)
    R = T[:3, :3]
    if np.abs(R).max() > 1.0 + RIGID_TOL:  # a rotation's entries lie in [-1, 1] (and R^T R could overflow)
        raise CameraFileError(path, f"not a rigid transform: the rotation part has an entry of magnitude "
                                    f"{float(np.abs(R).max()):.3g} (a rotation's lie in [-1, 1])", where)
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > RIGID_TOL or np.linalg.det(R) <= 0:
        raise CameraFileError(path, f"not a rigid transform: the rotation part is not orthonormal with det +1 "
                                    f"(|R^T R - I| = {err:.2g})", where)
    return T


def _load_builtin_formats() -> None:
    from . import _builtin  # noqa: F401


_FORMATS: Lookup[FileFormat] = Lookup("camera file format", load=_load_builtin_formats)


def register_format(fmt: FileFormat, source: Optional[str] = None) -> FileFormat:
    """Add a format to the registry: a name another format holds is a ``ValueError`` naming both
    sources (registering the same format object again is a no-op)."""
    return _FORMATS.add(fmt.name, fmt, source=source or getattr(fmt.read, "__module__", None) or repr(fmt))


def formats() -> Dict[str, FileFormat]:
    """The registered formats, by name."""
    return dict(_FORMATS.items())


# ------------------------------------------------------------------ accessors
def get(path: Path, mapping: Any, key: str, where: str, kind: str = "number") -> Any:
    """``mapping[key]`` or a CameraFileError naming ``where/key`` and what was expected."""
    if not isinstance(mapping, Mapping):
        raise CameraFileError(path, f"expected a mapping, got {type(mapping).__name__}", where)
    if key not in mapping:
        have = ", ".join(map(str, mapping)) or "none"
        raise CameraFileError(path, f"missing key {key!r} ({kind}); keys present: {have}", where)
    return mapping[key]


def number(path: Path, value: Any, where: str) -> float:
    """A finite real number (bools and strings refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np

            if isinstance(value, np.generic) and not isinstance(value, np.bool_):
                value = value.item()
            else:
                raise TypeError
        except TypeError:
            raise CameraFileError(path, f"expected a number, got {value!r}", where) from None
    try:
        v = float(value)
    except OverflowError:  # an integer literal beyond the float range
        v = math.inf
    if not math.isfinite(v):
        raise CameraFileError(path, f"expected a finite number, got {v}", where)
    return v


def integer(path: Path, value: Any, where: str, limit: Optional[int] = None) -> int:
    """A positive integer (a float with an integer value is accepted), at most ``limit``."""
    if isinstance(value, bool):
        raise CameraFileError(path, f"expected a positive integer, got {value!r}", where)
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if not isinstance(value, int) or value <= 0:
        raise CameraFileError(path, f"expected a positive integer, got {value!r:.40}", where)
    if limit is not None and value > limit:
        raise CameraFileError(path, f"{value} is larger than the limit {limit}", where)
    return value


def image_side(path: Path, value: Any, where: str) -> int:
    """An image width or height: a positive integer of at most ``MAX_IMAGE_SIDE`` pixels."""
    return integer(path, value, where, MAX_IMAGE_SIDE)


def matrix(path: Path, value: Any, where: str, shapes: Sequence[Tuple[int, int]]) -> Any:
    """A matrix of one of ``shapes`` from a NumPy array (FileStorage), nested lists
    (Kalibr) or a ROS ``{rows, cols, data}`` mapping, as a float64 array."""
    import numpy as np

    if isinstance(value, Mapping) and "data" in value:
        rows = integer(path, get(path, value, "rows", where, "integer"), f"{where}/rows", MAX_MATRIX_ELEMENTS)
        cols = integer(path, get(path, value, "cols", where, "integer"), f"{where}/cols", MAX_MATRIX_ELEMENTS)
        data = numbers(path, value["data"], f"{where}/data")
        if len(data) != rows * cols:
            raise CameraFileError(path, f"rows {rows} x cols {cols} needs {rows * cols} values, got {len(data)}", where)
        arr = np.array(data, dtype=np.float64).reshape(rows, cols)
    elif isinstance(value, np.ndarray):
        arr = value.astype(np.float64)
        if not np.isfinite(arr).all():
            raise CameraFileError(path, "matrix has non-finite entries", where)
    elif isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        n = len(value[0])
        if any(len(r) != n for r in value):
            raise CameraFileError(path, "matrix rows have different lengths", where)
        arr = np.array([numbers(path, r, f"{where}[{i}]") for i, r in enumerate(value)], dtype=np.float64)
    else:
        raise CameraFileError(path, f"expected a matrix, got {value!r:.60}", where)
    if arr.ndim != 2:
        raise CameraFileError(path, f"expected a 2-D matrix, got shape {arr.shape}", where)
    if tuple(arr.shape) not in [tuple(s) for s in shapes]:
        want = " or ".join(f"{r}x{c}" for r, c in shapes)
        raise CameraFileError(path, f"expected a {want} matrix, got {arr.shape[0]}x{arr.shape[1]}", where)
    return arr


def numbers(path: Path, value: Any, where: str, length: Optional[int] = None) -> list:
    """A list of numbers, optionally of an exact length."""
    if not isinstance(value, (list, tuple)):
        raise CameraFileError(path, f"expected a list of numbers, got {value!r}", where)
    if length is not None and len(value) != length:
        raise CameraFileError(path, f"expected {length} numbers, got {len(value)}: {list(value)}", where)
    return [number(path, v, f"{where}[{i}]") for i, v in enumerate(value)]


def build(path: Path, model: str, width: int, height: int, params: Mapping[str, float], where: str) -> CameraModel:
    """Construct a camera; constructor errors become CameraFileErrors naming the place."""
    from ..cameras import model_class

    try:
        cls = model_class(model)
    except ValueError as exc:
        raise CameraFileError(
            path, f"{exc} (the camgeo model for this entry is not available in this installation)", where
        ) from None
    try:
        return cls(width=width, height=height, **dict(params))
    except (TypeError, ValueError) as exc:
        raise CameraFileError(path, f"invalid {model} camera: {exc}", where) from None


def require_models(path: Path, camera: CameraModel, allowed: Sequence[str], fmt: str, where: str) -> None:
    """Raise when ``camera`` is of a model that format ``fmt`` cannot store."""
    if camera.model not in allowed:
        raise CameraFileError(
            path,
            f"format {fmt!r} cannot store a {camera.model!r} camera; it stores {', '.join(allowed)}. "
            f"Fit one first, e.g. `camgeo convert CAMERA --to {allowed[-1]}` or camgeo.fit(camera, {allowed[-1]!r})",
            where,
        )


def zero_params(path: Path, camera: CameraModel, names: Sequence[str], fmt: str, where: str) -> None:
    """Raise when parameters the format cannot store are non-zero."""
    bad = {n: camera.params[n] for n in names if camera.params.get(n, 0.0) != 0.0}
    if bad:
        raise CameraFileError(path, f"format {fmt!r} cannot store non-zero {bad}", where)


def vector(path: Path, value: Any, where: str, lengths: Optional[Sequence[int]] = None) -> list:
    """A coefficient vector from a list, a 1xN / Nx1 matrix (FileStorage array or ROS
    ``{rows, cols, data}``) or a single number; optionally of one of ``lengths``."""
    import numpy as np

    if value is None:
        vals: list = []
    elif isinstance(value, np.ndarray):
        if value.ndim > 2 or (value.ndim == 2 and min(value.shape) > 1):
            raise CameraFileError(path, f"expected a 1xN or Nx1 vector, got shape {value.shape}", where)
        vals = [number(path, v, f"{where}[{i}]") for i, v in enumerate(value.ravel().tolist())]
    elif isinstance(value, Mapping):
        m = matrix(path, value, where, [(1, n) for n in range(0, 15)] + [(n, 1) for n in range(0, 15)])
        vals = [float(v) for v in m.ravel()]
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        vals = [number(path, value, where)]
    else:
        vals = numbers(path, value, where)
    if lengths is not None and len(vals) not in lengths:
        raise CameraFileError(path, f"expected {' or '.join(map(str, lengths))} coefficients, got {len(vals)}", where)
    return vals


def read_bytes(path: Path) -> bytes:
    """The file's bytes, refusing files over ``MAX_FILE_BYTES`` before reading them."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise CameraFileError(path, f"file of {size} bytes is larger than the {MAX_FILE_BYTES // (1024 * 1024)} MiB "
                                        "limit for camera files")
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except IsADirectoryError:
        raise CameraFileError(path, "is a directory, not a camera file") from None
    except OSError as exc:
        raise CameraFileError(path, f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise CameraFileError(path, f"larger than the {MAX_FILE_BYTES // (1024 * 1024)} MiB limit for camera files")
    return data


def read_text(path: Path) -> str:
    """File contents as UTF-8 text (size-limited; a CameraFileError for binary data)."""
    return decode(path, read_bytes(path))


def load_json(path: Path) -> Any:
    """Parsed JSON, with the line and column of a syntax error."""
    return load_json_text(path, read_text(path))


def pyyaml_missing() -> Optional[str]:
    """``None`` when PyYAML imports, else the message saying how to install it."""
    try:
        import yaml  # noqa: F401
    except ImportError:
        from .._extras import install_hint

        return f"reading YAML needs PyYAML, which is not installed: {install_hint('yaml')}"
    return None


def _yaml_checked(path: Path, text: str) -> Any:
    """PyYAML safe loading after a token scan that refuses aliases and deep nesting."""
    missing = pyyaml_missing()
    if missing is not None:
        raise CameraFileError(path, missing)
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    opening = (yaml.BlockMappingStartToken, yaml.BlockSequenceStartToken, yaml.FlowMappingStartToken,
               yaml.FlowSequenceStartToken)
    closing = (yaml.BlockEndToken, yaml.FlowMappingEndToken, yaml.FlowSequenceEndToken)
    try:
        depth = 0
        for tok in yaml.scan(text, Loader=loader):
            if isinstance(tok, opening):
                depth += 1
                if depth > MAX_DEPTH:
                    m = tok.start_mark
                    raise CameraFileError(path, f"YAML nesting deeper than {MAX_DEPTH} levels",
                                          f"line {m.line + 1}, column {m.column + 1}")
            elif isinstance(tok, closing):
                depth -= 1
            elif isinstance(tok, (yaml.AliasToken, yaml.AnchorToken)):
                m = tok.start_mark
                raise CameraFileError(path, "YAML anchors and aliases are not supported in camera files",
                                      f"line {m.line + 1}, column {m.column + 1}")
        return yaml.load(text, Loader=loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else None
        raise CameraFileError(path, f"invalid YAML: {exc.problem}", where) from None
    except yaml.YAMLError as exc:
        raise CameraFileError(path, f"invalid YAML: {exc}") from None
    except (RecursionError, ValueError, TypeError, OverflowError) as exc:
        raise CameraFileError(path, f"invalid YAML: {exc}") from None


def parse_yaml_text(path: Path, text: str) -> Any:
    """A YAML document: OpenCV's dialect when the file starts with ``%YAML:1.0``
    (as OpenCV-based tools read it), standard YAML otherwise."""
    if is_filestorage(text[:64].encode("utf-8", "replace")) == "yaml":
        return _filestorage.parse_yaml(path, text)
    return _yaml_checked(path, text)


def load_yaml(path: Path) -> Any:
    """Parsed YAML (see :func:`parse_yaml_text`), with the line of a syntax error."""
    return parse_yaml_text(path, read_text(path))


class Probe(bytes):
    """A file's bytes as handed to the sniffers, with each parse done once and cached."""

    path: Path
    _cache: Dict[str, Any]

    def __new__(cls, path: Path, data: bytes) -> Probe:
        obj = super().__new__(cls, data)
        obj.path = path
        obj._cache = {}
        return obj

    def _get(self, kind: str, fn: Callable[[], Any]) -> Any:
        if kind not in self._cache:
            try:
                self._cache[kind] = fn()
            except CameraFileError:
                self._cache[kind] = None
        return self._cache[kind]

    def text(self) -> Optional[str]:
        return self._get("text", lambda: decode(self.path, bytes(self)))

    def json(self) -> Any:
        def parse() -> Any:
            t = self.text()
            return load_json_text(self.path, t) if t is not None and t.lstrip().startswith("{") else None

        return self._get("json", parse)

    def yaml(self) -> Any:
        def parse() -> Any:
            t = self.text()
            if t is None or t.lstrip().startswith("{"):
                return None
            return parse_yaml_text(self.path, t)

        return self._get("yaml", parse)


def sniff_json(head: bytes) -> Any:
    """The parsed JSON document if ``head`` is a complete JSON object, else None."""
    if isinstance(head, Probe):
        return head.json()
    return Probe(Path("<head>"), head).json()


def sniff_yaml(head: bytes) -> Any:
    """The parsed YAML mapping if ``head`` parses as one (OpenCV's dialect for
    ``%YAML:1.0`` files), else None."""
    doc = head.yaml() if isinstance(head, Probe) else Probe(Path("<head>"), head).yaml()
    return doc if isinstance(doc, dict) else None


def has_header(head: bytes) -> bool:
    """Whether the file starts with OpenCV's ``%YAML:1.0`` line."""
    return is_filestorage(bytes(head[:64])) == "yaml"
