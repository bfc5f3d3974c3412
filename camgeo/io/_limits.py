"""The errors and limits every camera-file reader shares (no other camgeo.io imports)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

__all__ = ["CameraFileError", "MAX_FILE_BYTES", "MAX_DEPTH", "MAX_IMAGE_SIDE", "MAX_MATRIX_ELEMENTS", "decode",
           "nesting_depth", "load_json_text", "is_filestorage"]

#: Camera files larger than this are refused before anything is parsed (calibration
#: files are kilobytes; the largest real ones, COLMAP ``cameras.bin`` and nerfstudio
#: ``transforms.json`` of big captures, stay far below).
MAX_FILE_BYTES = 16 * 1024 * 1024
#: Deepest nesting of mappings/sequences accepted in JSON, YAML and XML files.
MAX_DEPTH = 64
#: Largest image width or height (pixels) a camera file may declare.
MAX_IMAGE_SIDE = 1 << 20
#: Largest number of elements of one matrix in a FileStorage file (checked before allocation).
MAX_MATRIX_ELEMENTS = 1 << 20


class CameraFileError(ValueError):
    """A camera file that cannot be read or written.

    The message names the file, the place in it (line or key) and what was expected.
    """

    def __init__(self, path: Any, message: str, where: Optional[str] = None) -> None:
        import re

        message = re.sub(r"\s*\n\s*", "; ", str(message).strip())  # user-facing errors are one line
        self.path = str(path)
        self.where = where
        self.detail = message
        loc = f" ({where})" if where else ""
        super().__init__(f"{self.path}{loc}: {message}")


def decode(path: Path, data: bytes) -> str:
    """UTF-8 text (a leading BOM dropped); a CameraFileError for binary data."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CameraFileError(path, f"not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    return text[1:] if text.startswith("\ufeff") else text


def nesting_depth(text: str) -> int:
    """Deepest ``[``/``{`` nesting of a JSON text (strings skipped), without recursion."""
    import re

    import numpy as np

    if text.count("[") + text.count("{") <= MAX_DEPTH:
        return 0
    bare = re.sub(r'"(?:[^"\\]|\\.)*"', "", text)
    b = np.frombuffer(bare.encode("utf-8", "replace"), dtype=np.uint8)
    step = (np.isin(b, (ord("["), ord("{"))).astype(np.int64) - np.isin(b, (ord("]"), ord("}"))))
    return int(np.cumsum(step).max(initial=0))


def load_json_text(path: Path, text: str) -> Any:
    """Parsed JSON, depth-limited, with the line and column of a syntax error."""
    import json

    if nesting_depth(text) > MAX_DEPTH:
        raise CameraFileError(path, f"JSON nesting deeper than {MAX_DEPTH} levels")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise CameraFileError(path, f"invalid JSON: {exc.msg}", f"line {exc.lineno}, column {exc.colno}") from None
    except (RecursionError, ValueError) as exc:  # ValueError: an integer with too many digits
        raise CameraFileError(path, f"invalid JSON: {exc}") from None


def is_filestorage(head: bytes) -> Optional[str]:
    """``"yaml"``, ``"xml"`` or None, from the first bytes of a file."""
    s = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if s.startswith(b"%YAML:1.") or s.startswith(b"%YAML 1."):
        return "yaml"
    if s.startswith(b"<?xml") or s.startswith(b"<opencv_storage"):
        return "xml" if b"<opencv_storage" in head[:4096] else None
    return None


