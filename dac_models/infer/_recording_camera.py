"""The camera of each frame of a recording: from a camera file, or from the CameraInfo topic as it changes.

A recording's camera may change part-way: a camera recalibrated or switched to another resolution
while recording, or split bags of two sessions.  :class:`CameraTrack` gives every frame the camera
it was taken with -- the latest ``sensor_msgs/CameraInfo`` logged at or before the image (the
topic's first message for images before any), or the given camera file fitted to the image's size
-- and :func:`camera_runs` cuts the frame stream into runs of one camera, each predicted as its
own sequence (its own plan; the scale stabiliser starts again, as at a cut).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, Hashable, Iterator, Optional, Tuple

from . import _ros_msgs as msgs
from ._ros_out import namespace

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

    from .recording import RecordedFrame, Recording


@dataclasses.dataclass
class FrameCamera:
    """The camera of a run of frames and the CameraInfo written with each depth frame (``info(typestore, header)``)."""

    camera: CameraModel
    source: str
    info: Optional[Callable[[Any, Any], Any]]


def info_topic_for(rec: Recording, image_topic: str, camera_info_topic: Optional[str], camera: Any,
                   log: Callable[[str], None]) -> Optional[str]:
    """The CameraInfo topic the camera comes from (``None`` with a camera file): the given one, else
    ``<ns>/camera_info`` of the image topic when the recording has it."""
    if camera is not None and camera_info_topic is not None:
        raise ValueError("pass a camera or a camera_info_topic, not both")
    if camera is not None:
        return None
    if camera_info_topic is not None:
        return camera_info_topic
    guess = f"{namespace(image_topic)}/camera_info"
    if rec.topics.get(guess) != msgs.CAMERA_INFO:
        found = ", ".join(rec.camera_info_topics()) or "none"
        raise msgs.RecordingError(f"{rec}: no camera for {image_topic}: the recording has no {guess}; pass a "
                                  f"camera_info topic (CameraInfo topics: {found}) or a camera file")
    log(f"camera from {guess} (the image topic's namespace)")
    return guess


class CameraTrack:
    """The camera of every frame (see the module notes).

    Args:
        rec: the open recording.
        image_topic: the image topic (for messages).
        info_topic: the CameraInfo topic, or ``None`` when ``camera`` is given.
        camera: a camgeo camera, dict or file (with ``info_topic=None``).
        log: receives notes (a resized image, a camera without a CameraInfo model).
    """

    def __init__(self, rec: Recording, image_topic: str, info_topic: Optional[str], camera: Any,
                 log: Callable[[str], None]) -> None:
        from .images import as_camera

        self.image_topic, self.info_topic, self.log = image_topic, info_topic, log
        self.first_info: Any = None
        self.fixed: Optional[CameraModel] = None
        if info_topic is None:
            self.fixed = as_camera(camera)
            self.source = "camera file" if isinstance(camera, (str, Path)) else "camera"
        else:
            self.first_info, self.source = rec.first_camera_info(info_topic), info_topic
        self._cameras: Dict[Hashable, FrameCamera] = {}

    def _info(self, frame: RecordedFrame) -> Any:
        return frame.camera_info if frame.camera_info is not None else self.first_info

    def key(self, frame: RecordedFrame) -> Hashable:
        """What a change of camera changes: the image size and, from a topic, the CameraInfo's calibration."""
        size = frame.image.shape[:2]
        return size if self.info_topic is None else (size, msgs.info_key(self._info(frame)))

    def camera(self, frame: RecordedFrame) -> FrameCamera:
        """The :class:`FrameCamera` of ``frame`` (built once per distinct camera)."""
        k = self.key(frame)
        if k not in self._cameras:
            self._cameras[k] = self._build(frame)
        return self._cameras[k]

    def _build(self, frame: RecordedFrame) -> FrameCamera:
        from .images import camera_for_size

        info_msg = None if self.info_topic is None else self._info(frame)
        if info_msg is None:
            assert self.fixed is not None
            cam = self.fixed
        else:
            try:
                cam = msgs.camera_from_info(info_msg)
            except msgs.MessageError as exc:
                raise msgs.RecordingError(f"{self.info_topic}: {exc}") from None
        size = (frame.image.shape[1], frame.image.shape[0])
        try:
            fitted, scale = camera_for_size(cam, *size)
        except ValueError as exc:
            raise msgs.RecordingError(f"{self.image_topic}: {exc}") from None
        if scale is not None:
            self.log(f"{self.image_topic} images are {size[0]}x{size[1]}, the camera {cam.width}x{cam.height}: taken "
                     f"as resized (scaled by {scale:.4g})")
            info_msg = None
        if info_msg is not None:
            msg = info_msg
            return FrameCamera(fitted, self.source, lambda ts, hdr: msgs.restamped_info(ts, msg, hdr))
        if msgs.info_fields(fitted) is None:
            self.log(f"the {fitted.model} camera has no ROS CameraInfo model: no camera_info is written (the camera "
                     "is in the output's metadata)")
            return FrameCamera(fitted, self.source, None)
        return FrameCamera(fitted, self.source, lambda ts, hdr: msgs.info_message(ts, fitted, hdr))


def camera_runs(first: RecordedFrame, rest: Iterator[RecordedFrame], track: CameraTrack
                ) -> Iterator[Tuple[FrameCamera, Iterator[RecordedFrame]]]:
    """``(camera, frames)`` for each run of consecutive frames with one camera; each run's frames must
    be consumed before the next run is taken.  Frames are read on demand, one ahead; a frame that
    cannot be read raises only after the frames before it were handed out (and written)."""
    state: Dict[str, Any] = {"next": first, "error": None}

    def advance() -> None:
        try:
            state["next"] = next(rest, None)
        except Exception as exc:  # noqa: BLE001 - raised in its turn, after the frame before it
            state["next"], state["error"] = None, exc

    def run_of(key: Hashable) -> Iterator[RecordedFrame]:
        while state["next"] is not None and track.key(state["next"]) == key:
            frame = state["next"]
            advance()
            yield frame
        if state["error"] is not None:
            raise state["error"]

    while state["next"] is not None:
        head = state["next"]
        yield track.camera(head), run_of(track.key(head))
