"""The inputs of a calibration: photos (paths or arrays), detections or correspondence pairs -> views.

A *view* is ``(object_points (N, 3), image_points (N, 2))`` as float64 arrays.  Photos are read and
handed to ``board.detect``; a photo without a board, or with fewer than ``min_corners`` corners, is
skipped and reported (input index -> reason), never fatal on its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .errors import EstimationError

View = Tuple[np.ndarray, np.ndarray]
Size = Tuple[int, int]


def _is_detection(x: Any) -> bool:
    return hasattr(x, "image_points") and hasattr(x, "object_points")


def _is_pair(x: Any) -> bool:
    return isinstance(x, (tuple, list)) and len(x) == 2 and not isinstance(x[0], (str, Path))


def check_size(image_size: Any, name: str = "image_size") -> Optional[Size]:
    """``(W, H)`` as two positive ints, or ``None``."""
    if image_size is None:
        return None
    try:
        w, h = (int(v) for v in image_size)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be (width, height) in pixels, got {image_size!r}") from None
    if w <= 0 or h <= 0 or (w, h) != tuple(float(v) for v in image_size):
        raise ValueError(f"{name} must be two positive integers (width, height), got {image_size!r}")
    return w, h


def pair_view(x: Any, where: str) -> View:
    """A correspondence pair checked: ``(N, 3)`` object points and ``(N, 2)`` finite pixels."""
    try:
        obj = np.asarray(x[0], dtype=np.float64)
        uv = np.asarray(x[1], dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{where}: object and image points must be numeric arrays") from None
    if obj.ndim != 2 or obj.shape[1] != 3 or uv.shape != (len(obj), 2):
        raise ValueError(f"{where}: object points must be (N, 3) and image points (N, 2) with the same N, got "
                         f"{obj.shape} and {uv.shape}")
    if not (np.isfinite(obj).all() and np.isfinite(uv).all()):
        raise ValueError(f"{where}: object or image points are not finite")
    return obj, uv


def read_image(path: Any) -> np.ndarray:
    """A photo as a NumPy array (OpenCV decodes it); a file that is not an image is a ``ValueError``."""
    from .._extras import install_hint

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such photo: {p}")
    try:
        import cv2
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"reading photos needs OpenCV: {install_hint('cv2')}", name=exc.name) from exc
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{p} is not an image OpenCV can read")
    return img


def _detect(board: Any, image: Any, camera: Any, where: str) -> Any:
    if board is None:
        raise ValueError(f"{where} is a photo: pass board= (camgeo.Board) to find the corners, or give "
                         "(object_points, image_points) pairs")
    return board.detect(image, camera=camera) if camera is not None else board.detect(image)


def _image_size_of(img: np.ndarray, where: str) -> Size:
    if img.ndim not in (2, 3) or img.size == 0:
        raise ValueError(f"{where}: an image must be HxW or HxWxC, got shape {img.shape}")
    return int(img.shape[1]), int(img.shape[0])


def _one(item: Any, k: int, board: Any, camera: Any) -> Tuple[Optional[View], Optional[Size], str, str]:
    """``(view or None, size or None, reason if none, name)`` of one input."""
    where = f"images_or_views[{k}]"
    if _is_pair(item):
        return pair_view(item, where), None, "", where
    name = where
    if isinstance(item, (str, Path)):
        name = str(item)
        item = read_image(item)
    size: Optional[Size]
    if isinstance(item, np.ndarray):
        size = _image_size_of(item, name)
        item = _detect(board, item, camera, name)
        size = check_size(getattr(item, "image_size", None) or size) or size
    elif _is_detection(item):
        size = check_size(getattr(item, "image_size", None), f"{where}.image_size")
    else:
        raise TypeError(f"{where} must be a photo (path or array), a board Detection or an "
                        f"(object_points, image_points) pair, got {type(item).__name__}")
    if not bool(getattr(item, "found", True)) or len(np.asarray(item.image_points)) == 0:
        return None, size, "no board found", name
    return pair_view((item.object_points, item.image_points), name), size, "", name


def parse(items: Any, board: Any, image_size: Any, camera: Any = None, min_corners: int = 6,
          progress: Optional[Callable[[int, int], None]] = None) -> Tuple[List[View], List[int], Size,
                                                                            Dict[int, str]]:
    """``(views, their input indices, image size, dropped inputs -> reason)``."""
    if isinstance(items, (str, Path, np.ndarray)) or _is_detection(items) or not isinstance(items, Sequence):
        raise TypeError("images_or_views must be a list of photos, detections or (object_points, image_points) "
                        f"pairs, got {type(items).__name__}")
    if len(items) == 0:
        raise ValueError("images_or_views is empty")
    if _is_pair(items) and all(isinstance(x, np.ndarray) and x.ndim == 2 for x in items) \
            and items[0].shape[-1:] == (3,):
        raise TypeError("images_or_views must be a list of (object_points, image_points) pairs (one per view), "
                        "got one pair: wrap it in a list")
    size = check_size(image_size)
    views: List[View] = []
    keep: List[int] = []
    dropped: Dict[int, str] = {}
    sizes: Dict[Size, str] = {}
    for k, item in enumerate(items):
        view, vsize, reason, name = _one(item, k, board, camera)
        if progress is not None:
            progress(k + 1, len(items))
        if vsize is not None:
            sizes.setdefault(vsize, name)
        if view is None:
            dropped[k] = reason
        elif len(view[0]) < min_corners:
            dropped[k] = f"{len(view[0])} corners (< {min_corners})"
        else:
            views.append(view)
            keep.append(k)
    size = _one_size(size, sizes, items, dropped)
    if not views:
        raise EstimationError(_none_left(items, dropped))
    return views, keep, size, dropped


def _one_size(size: Optional[Size], sizes: Dict[Size, str], items: Sequence[Any], dropped: Dict[int, str]) -> Size:
    if len(sizes) > 1:
        shown = ", ".join(f"{w}x{h} ({name})" for (w, h), name in list(sizes.items())[:3])
        raise ValueError(f"photos of different sizes cannot be calibrated as one camera: {shown}")
    if sizes:
        got = next(iter(sizes))
        if size is not None and size != got:
            raise ValueError(f"image_size={size} does not match the photos' size {got}")
        return got
    if size is None:
        raise ValueError("image_size=(width, height) is required with (object_points, image_points) pairs")
    return size


def _none_left(items: Sequence[Any], dropped: Dict[int, str]) -> str:
    photos = sum(1 for i in items if not _is_pair(i))
    if photos and all(r == "no board found" for r in dropped.values()):
        return f"no board found in any of the {photos} photos"
    first = next(iter(dropped.items()))
    return f"no usable view among the {len(items)} inputs (e.g. input {first[0]}: {first[1]})"


def per_camera(arg: Any, names: List[str], what: str) -> List[Any]:
    """One value for every camera, or a sequence / mapping with one per camera."""
    if isinstance(arg, Mapping):
        missing = [n for n in names if n not in arg]
        if missing:
            raise ValueError(f"{what} names no value for camera(s) {missing}")
        return [arg[n] for n in names]
    if isinstance(arg, (list, tuple)) and not (what == "image_sizes" and len(arg) == 2 and
                                               all(isinstance(v, (int, np.integer)) for v in arg)):
        if len(arg) != len(names):
            raise ValueError(f"{what} has {len(arg)} entries for {len(names)} cameras")
        return list(arg)
    return [arg] * len(names)


def rig_inputs(views: Any, names: Optional[Sequence[str]]) -> Tuple[List[str], List[List[Any]]]:
    if isinstance(views, Mapping):
        cam_names, lists = [str(k) for k in views], [list(v) for v in views.values()]
    elif isinstance(views, Sequence) and not isinstance(views, (str, bytes)):
        lists = [list(v) for v in views]
        cam_names = list(names) if names is not None else [f"cam{i}" for i in range(len(lists))]
    else:
        raise TypeError("views must be one list per camera (aligned by time, None where unseen) or a mapping "
                        f"camera name -> list, got {type(views).__name__}")
    if not lists:
        raise ValueError("views holds no camera")
    if len(cam_names) != len(lists) or len(set(cam_names)) != len(cam_names):
        raise ValueError(f"names must give one distinct name per camera, got {cam_names} for {len(lists)} cameras")
    lengths = {len(v) for v in lists}
    if len(lengths) != 1:
        raise ValueError(f"every camera's list must have one entry per time (None where unseen), got lengths "
                         f"{[len(v) for v in lists]}")
    return cam_names, lists


def parse_camera(items: List[Any], name: str, board: Any, size: Any, init: Any, min_corners: int) -> Tuple[
        List[Tuple[np.ndarray, np.ndarray]], List[int], Tuple[int, int], Dict[int, str]]:
    """One camera's views, the time of each, its image size and its skipped times."""
    times = [t for t, x in enumerate(items) if x is not None]
    if not times:
        raise EstimationError(f"camera {name!r} has no view at any time")
    try:
        views, keep, size, dropped = parse([items[t] for t in times], board, size, init, min_corners)
    except EstimationError as exc:
        raise EstimationError(f"camera {name!r}: {exc}") from None
    return views, [times[k] for k in keep], size, {times[k]: why for k, why in dropped.items()}
