"""Calibration boards (chessboard, ChArUco, Kalibr's AprilGrid), their files and their detection in photos.

Board frame (every kind, OpenCV's convention): metres, ``x`` to the right along the first row of corners,
``y`` down the printed sheet, ``z`` into the board, away from a camera that sees its front; the corners
lie in ``z = 0`` and point ``i`` of :attr:`Board.points` has id ``i``.  The layouts are OpenCV's
(chessboard, ChArUco) and Kalibr's (AprilGrid, same ids and corner numbering; Kalibr's ``y`` runs up the
sheet, so its target frame is this one turned 180 degrees about ``x``): see ``docs/geometry/boards.md``.

Pixels: camgeo's convention, which is OpenCV's: the centre of the top-left pixel is ``(0, 0)``.
OpenCV's detectors report corners in that convention, so no shift is applied.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, Optional, Tuple, Union

import numpy as np

from . import _board_io as bio
from . import _board_layout as lay

if TYPE_CHECKING:
    from ..cameras.base import CameraModel

__all__ = ["Board", "Detection", "load_board"]

PathLike = Union[str, Path]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Detection:
    """The corners of a board found in one image.

    Attributes:
        ids: ``(M,)`` int64 point ids of the board (rows of :attr:`Board.points`), ascending.
        image_points: ``(M, 2)`` float64 pixels, camgeo's convention (centre of the top-left pixel at
            ``(0, 0)``, as OpenCV's detectors report them).
        object_points: ``(M, 3)`` float64 board-frame points of those ids (metres, ``z = 0``).
        image_size: ``(width, height)`` of the image, pixels.

    ``found`` is whether any corner was found; ``len(detection)`` is ``M``.  The arrays are read-only.
    """

    ids: np.ndarray
    image_points: np.ndarray
    object_points: np.ndarray
    image_size: Tuple[int, int]

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        uv = np.asarray(self.image_points, dtype=np.float64).reshape(-1, 2)
        xyz = np.asarray(self.object_points, dtype=np.float64).reshape(-1, 3)
        if not (len(ids) == len(uv) == len(xyz)):
            raise ValueError(f"ids, image_points and object_points must have the same length, got "
                             f"{len(ids)}, {len(uv)} and {len(xyz)}")
        order = np.argsort(ids, kind="stable")
        object.__setattr__(self, "ids", _frozen(ids[order]))
        object.__setattr__(self, "image_points", _frozen(uv[order]))
        object.__setattr__(self, "object_points", _frozen(xyz[order]))
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))

    @classmethod
    def empty(cls, image_size: Tuple[int, int]) -> Detection:
        """No corners (``found`` is False)."""
        return cls(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 3)), image_size)

    @property
    def found(self) -> bool:
        """Whether any corner was found."""
        return len(self.ids) > 0

    def __len__(self) -> int:
        return len(self.ids)

    def __repr__(self) -> str:
        return f"Detection({len(self)} corners, image_size={self.image_size})"


class Board:
    """A planar calibration board; immutable, compares and hashes by value.

    Build one with :meth:`chessboard`, :meth:`charuco`, :meth:`aprilgrid`, :meth:`parse` (the command
    line's ``chessboard:9x6:0.025`` form), :meth:`from_dict` or :func:`load_board`.

    Attributes:
        kind: ``"chessboard"``, ``"charuco"`` or ``"aprilgrid"``.
        cols, rows: inner corners (chessboard), squares (ChArUco) or tags (AprilGrid) per row / column.
        points: ``(N, 3)`` float64 corner positions (metres, ``z = 0``), point ``i`` has id ``i``.
    """

    __slots__ = ("_kind", "_p", "_points")
    _kind: str
    _p: Dict[str, Any]
    _points: np.ndarray

    def __init__(self, kind: str, **params: Any) -> None:
        p = bio.check_params(kind, params)
        object.__setattr__(self, "_kind", kind)
        object.__setattr__(self, "_p", p)
        if kind == "chessboard":
            pts = lay.chessboard_points(p["cols"], p["rows"], p["square"], p["square_y"])
        elif kind == "charuco":
            pts = lay.charuco_points(p["cols"], p["rows"], p["square"])
        else:
            pts = lay.aprilgrid_points(p["cols"], p["rows"], p["tag_size"], p["tag_spacing"])
        object.__setattr__(self, "_points", _frozen(pts))

    # ------------------------------------------------------------ constructors
    @classmethod
    def chessboard(cls, cols: int, rows: int, square: float, square_y: Optional[float] = None) -> Board:
        """A chessboard with ``cols x rows`` inner corners (OpenCV's ``patternSize=(cols, rows)``).

        Corner ``r * cols + c`` is at ``(c * square, r * square_y)``; ids follow the order of
        ``cv2.findChessboardCornersSB`` for the board as :meth:`draw` prints it, seen upright (corner 0 at
        the top-left, the outer square beside it white).  ``square_y`` (default ``square``) is the height
        of a square, for boards with rectangular squares (Kalibr's ``rowSpacingMeters``).
        """
        return cls("chessboard", cols=cols, rows=rows, square=square,
                   square_y=square if square_y is None else square_y)

    @classmethod
    def charuco(cls, cols: int, rows: int, square: float, marker: float, dictionary: str = "DICT_5X5_100",
                legacy: bool = False) -> Board:
        """OpenCV's ChArUco board of ``cols x rows`` squares (``cv2.aruco.CharucoBoard((cols, rows), ...)``).

        Its ``(cols - 1) * (rows - 1)`` chessboard corners have OpenCV's ids and positions
        (``getChessboardCorners``); the markers are ``dictionary``'s first ids.  ``legacy=True`` is the
        pattern of OpenCV before 4.6 (``setLegacyPattern(True)``), which differs for an even ``rows``.
        """
        return cls("charuco", cols=cols, rows=rows, square=square, marker=marker, dictionary=dictionary,
                   legacy=legacy)

    @classmethod
    def aprilgrid(cls, cols: int, rows: int, tag_size: float, tag_spacing: float, family: str = "36h11") -> Board:
        """Kalibr's AprilGrid of ``cols x rows`` tags (Kalibr's ``tagCols``, ``tagRows``).

        ``tag_size``: a tag's black square edge to edge (metres); ``tag_spacing``: the gap between tags as a
        fraction of ``tag_size`` (Kalibr's ``tagSpacing``).  ``4 * cols * rows`` corners with Kalibr's ids:
        corner ``r * 2 cols + c`` (``r`` counted from the bottom of the sheet), at Kalibr's ``(x, -y)``.
        Only the 36h11 family (the one Kalibr detects).
        """
        return cls("aprilgrid", cols=cols, rows=rows, tag_size=tag_size, tag_spacing=tag_spacing, family=family)

    @classmethod
    def parse(cls, spec: str) -> Board:
        """A board from its spec string: ``chessboard:COLSxROWS:SQUARE``,
        ``charuco:COLSxROWS:SQUARE:MARKER[:DICT][:legacy]``, ``aprilgrid:COLSxROWS:TAG:SPACING[:FAMILY]``
        (lengths in metres).  A ``ValueError`` names the bad field."""
        kind, params = bio.parse_spec(spec)
        return cls(kind, **params)

    @classmethod
    def from_dict(cls, d: Any) -> Board:
        """A board from :meth:`to_dict`'s mapping (``ValueError`` naming a missing, unknown or bad key)."""
        kind, params = bio.from_mapping(d, "board")
        return cls(kind, **params)

    # ------------------------------------------------------------- properties
    @property
    def kind(self) -> str:
        return str(self._kind)

    @property
    def cols(self) -> int:
        return int(self._p["cols"])

    @property
    def rows(self) -> int:
        return int(self._p["rows"])

    @property
    def params(self) -> Dict[str, Any]:
        """The defining parameters (a copy)."""
        return dict(self._p)

    @property
    def points(self) -> np.ndarray:
        """``(N, 3)`` float64 corners, metres, ``z = 0`` (read-only)."""
        return self._points

    @property
    def extent(self) -> Tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the printed pattern in the board frame, metres."""
        return lay.extent(self._kind, self._p)

    @property
    def center(self) -> np.ndarray:
        """The centre of the printed pattern, ``(3,)`` board frame."""
        x0, y0, x1, y1 = self.extent
        return np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0])

    @property
    def spec(self) -> str:
        """The spec string :meth:`parse` reads back (``repr`` shows it too)."""
        return bio.format_spec(self._kind, self._p)

    def __len__(self) -> int:
        return len(self._points)

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"Board is immutable; build a new one instead of setting {key!r}")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Board) and (self._kind, self._p) == (other._kind, other._p)

    def __hash__(self) -> int:
        return hash((self._kind, tuple(sorted(self._p.items()))))

    def __repr__(self) -> str:
        return f"Board.parse({self.spec!r})"

    def __reduce__(self) -> Any:
        return (Board.parse, (self.spec,))

    # ---------------------------------------------------------------- files
    def to_dict(self) -> Dict[str, Any]:
        """``{"format": "camgeo-board", "version": 1, "type": kind, ...parameters}`` (JSON-ready)."""
        return bio.to_mapping(self._kind, self._p)

    def save(self, path: PathLike, format: Optional[str] = None) -> None:
        """Write the board: ``"json"`` / ``"yaml"`` (camgeo's own, :meth:`to_dict`) or ``"kalibr"`` (Kalibr's
        target YAML; chessboards and AprilGrids only).  ``format=None`` picks by the extension
        (``.json``; ``.yaml`` / ``.yml``)."""
        bio.save(self._kind, self._p, Path(path), format)

    # -------------------------------------------------------------- drawing
    def draw(self, pixels_per_square: Optional[float] = None, *, dpi: Optional[float] = None,
             margin: float = 0.5) -> np.ndarray:
        """A printable image of the board: ``(H, W)`` uint8, 0 black, 255 white.

        Args:
            pixels_per_square: image pixels per square (chessboard, ChArUco) or per tag (AprilGrid);
                default 100.
            dpi: print resolution instead of ``pixels_per_square`` (pixels per inch at the board's
                true size).
            margin: white border around the pattern, in squares (tags), e.g. the quiet zone that
                chessboard detection needs.

        The pattern's top-left corner (``extent[0], extent[1]``) is the top-left edge of pixel
        ``(m, m)`` with ``m = round(margin * pixels_per_square)``; one pixel spans
        ``unit / pixels_per_square`` metres.  ChArUco boards come from OpenCV's ``generateImage``
        (identical to OpenCV's own print); the others are painted here with 4x4 samples per pixel
        (edges that fall between pixels are grey).
        """
        from ._board_draw import draw

        return draw(self._kind, self._p, pixels_per_square, dpi, margin)

    # ------------------------------------------------------------ detection
    def detect(self, image: Any, camera: Optional[CameraModel] = None, *, min_corners: int = 4,
               refine: bool = True) -> Detection:
        """Find the board's corners in a photo; a photo without the board gives ``found == False``.

        Args:
            image: a path (read with ``cv2.imread``) or an ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` or
                ``(H, W, 4)`` array: uint8, uint16 or float (float images in ``[0, 1]`` or any range).
                Colour images are taken as BGR(A) (OpenCV's order) and turned grey; detection uses grey
                only, so RGB input changes nothing but the grey weights.  uint16 and float images are
                scaled to 8 bits by their 99.9th percentile.
            camera: a nominal camgeo camera of the photo (a guess is enough).  With it, the board is also
                searched in perspective views rectified from the photo (``camgeo.warp``) pointing in
                several directions, the corners mapped back exactly through the cameras, merged and
                refined in the photo: boards far off-axis in fisheye photos.
            min_corners: fewer corners than this count as not found (ChArUco, AprilGrid).
            refine: sub-pixel refinement in the photo (``cv2.cornerSubPix``; ChArUco and AprilGrid).

        Chessboards are found only whole (``cv2.findChessboardCornersSB``); ChArUco boards
        (``cv2.aruco.CharucoDetector``) and AprilGrids (OpenCV's 36h11 tags with Kalibr's two-bit border,
        mapped to Kalibr's ids) also in part.

        Returns:
            A :class:`Detection`; corners in camgeo's pixel convention (centre of the top-left pixel at 0).

        Raises:
            TypeError / ValueError: ``image`` is not an image (naming ``image``, or the file);
                ``camera`` is not a camera of the image's size.
        """
        from ._detect import as_gray, detect_raw, finish

        gray = as_gray(image)
        if camera is None:
            ids, uv = detect_raw(self, gray)
        else:
            from ._detect_views import detect_with_views

            ids, uv = detect_with_views(self, gray, camera)
        ids, uv = finish(self, gray, ids, uv, min_corners, refine)
        return Detection(ids, uv, self._points[ids], (gray.shape[1], gray.shape[0]))


def load_board(path: PathLike) -> Board:
    """Read a board file: Kalibr's target YAML (``target_type: aprilgrid`` or ``checkerboard``) or camgeo's
    own JSON / YAML (:meth:`Board.save`).

    Raises:
        camgeo.io.CameraFileError (a ValueError): the file cannot be read or does not describe a board;
            the message names the file and the key.
    """
    kind, params = bio.load(Path(path))
    try:
        return Board(kind, **params)
    except (TypeError, ValueError) as exc:
        raise bio.file_error(Path(path), str(exc)) from None
