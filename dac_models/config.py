"""``DACConfig``: the declarative contract of a depth model, serialisable to JSON."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple, Union

DEPTH_SEMANTICS = ("range", "z")
SCHEMA_VERSION = 1


def _pair(name: str, value: Any, cast: Any) -> tuple:
    try:
        a, b = value
        return cast(a), cast(b)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair, got {value!r}") from None


@dataclass(frozen=True)
class DACConfig:
    """What a model is and what it expects.

    Attributes:
        name: model name (registered name or ``"custom"``).
        backbone: backbone name (``list_backbones()`` or ``"timm:<name>"``).
        head: head name (``list_heads()``).
        backbone_kwargs: keyword arguments for the backbone factory.
        head_kwargs: keyword arguments for the head factory.
        erp_height: height of the canonical full ERP the model works in (DAC: 1400); its
            angular resolution is ``pi / erp_height`` per pixel.
        patch_size: ``(H, W)`` of the ERP training patch (DAC indoor: 500x700).
        depth_range: ``(min, max)`` metres the model was trained for.
        depth_semantics: ``"range"`` (Euclidean distance along the ray, DAC) or ``"z"``.
        training_cameras: camera models / datasets seen in training (documentation).
        image_mean: RGB mean used to normalise inputs (input = (rgb/255 - mean) / std).
        image_std: RGB standard deviation.
        description: free text.
        version: schema version.
    """

    backbone: str
    head: str
    name: str = "custom"
    backbone_kwargs: Dict[str, Any] = field(default_factory=dict)
    head_kwargs: Dict[str, Any] = field(default_factory=dict)
    erp_height: int = 1400
    patch_size: Tuple[int, int] = (500, 700)
    depth_range: Tuple[float, float] = (0.01, 80.0)
    depth_semantics: str = "range"
    training_cameras: Tuple[str, ...] = ()
    image_mean: Tuple[float, float, float] = (0.485, 0.456, 0.406)
    image_std: Tuple[float, float, float] = (0.229, 0.224, 0.225)
    description: str = ""
    version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        s = object.__setattr__
        for key in ("backbone", "head", "name"):
            v = getattr(self, key)
            if not isinstance(v, str) or not v:
                raise ValueError(f"{key} must be a non-empty string, got {v!r}")
        for key in ("backbone_kwargs", "head_kwargs"):
            v = getattr(self, key)
            if not isinstance(v, dict):
                raise TypeError(f"{key} must be a dict, got {type(v).__name__}")
            try:  # JSON-normal form (tuples -> lists) so that a JSON round trip is the identity
                v = json.loads(json.dumps(v))
            except (TypeError, ValueError):
                raise TypeError(f"{key} must be JSON-serialisable, got {v!r}") from None
            s(self, key, v)
        if isinstance(self.erp_height, bool) or not isinstance(self.erp_height, int) or self.erp_height <= 0:
            raise ValueError(f"erp_height must be a positive int, got {self.erp_height!r}")
        ph, pw = _pair("patch_size", self.patch_size, int)
        if ph <= 0 or pw <= 0:
            raise ValueError(f"patch_size must be positive, got {self.patch_size!r}")
        s(self, "patch_size", (ph, pw))
        lo, hi = _pair("depth_range", self.depth_range, float)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"depth_range must satisfy 0 < min < max, got {self.depth_range!r}")
        s(self, "depth_range", (lo, hi))
        if self.depth_semantics not in DEPTH_SEMANTICS:
            raise ValueError(f"depth_semantics must be one of {DEPTH_SEMANTICS}, got {self.depth_semantics!r}")
        if isinstance(self.training_cameras, str):
            raise TypeError("training_cameras must be a sequence of strings, not a string")
        s(self, "training_cameras", tuple(str(c) for c in self.training_cameras))
        for key in ("image_mean", "image_std"):
            v = tuple(float(x) for x in getattr(self, key))
            if len(v) != 3:
                raise ValueError(f"{key} must have 3 values, got {v}")
            s(self, key, v)
        if min(self.image_std) <= 0:
            raise ValueError("image_std must be positive")

    # -- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        """Plain JSON-compatible dict (tuples become lists)."""
        d = dataclasses.asdict(self)
        return json.loads(json.dumps(d))

    @classmethod
    def from_dict(cls, data: Dict[str, Any]) -> DACConfig:
        """Build from :meth:`to_dict` output; unknown keys raise ``ValueError``."""
        if not isinstance(data, dict):
            raise TypeError(f"config must be a dict, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown DACConfig keys: {unknown}; known: {sorted(names)}")
        version = data.get("version", SCHEMA_VERSION)
        if version != SCHEMA_VERSION:
            raise ValueError(f"unsupported DACConfig version {version!r} (this code reads {SCHEMA_VERSION})")
        return cls(**data)

    def to_json(self, path: Optional[Union[str, os.PathLike]] = None, *, indent: int = 2) -> str:
        """JSON text; also written to ``path`` when given."""
        text = json.dumps(self.to_dict(), indent=indent, sort_keys=True)
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
        return text

    @classmethod
    def from_json(cls, text_or_path: Union[str, os.PathLike]) -> DACConfig:
        """Parse JSON text or read a JSON file."""
        s = os.fspath(text_or_path)
        if not s.lstrip().startswith("{"):
            if not os.path.isfile(s):
                raise ValueError(f"config file not found: {s!r}")
            with open(s, encoding="utf-8") as fh:
                s = fh.read()
        try:
            data = json.loads(s)
        except json.JSONDecodeError as exc:
            raise ValueError(f"invalid config JSON: {exc}") from None
        return cls.from_dict(data)

    def replace(self, **changes: Any) -> DACConfig:
        """A copy with fields changed; ``backbone_kwargs``/``head_kwargs`` dicts are merged."""
        for key in ("backbone_kwargs", "head_kwargs"):
            if key in changes and changes[key] is not None:
                changes[key] = {**getattr(self, key), **changes[key]}
        return dataclasses.replace(self, **changes)

    @property
    def angular_resolution(self) -> float:
        """Radians per pixel of the canonical ERP (``pi / erp_height``)."""
        return math.pi / self.erp_height
