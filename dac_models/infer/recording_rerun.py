"""A live view of :func:`~dac_models.infer.recording.predict_recording` in rerun (the ``[rerun]`` extra).

Per frame, on the timelines ``stamp`` (the header stamp) and ``frame`` (the frame's index in the
recording), under the image topic's path (``/cam0/image_raw`` -> ``cam0/...``):

* ``<ns>/image`` -- the RGB image (``rerun.Image``);
* ``<ns>/depth`` -- the range in metres (``rerun.DepthImage``, ``meter=1``; 0 = no depth);
* ``<ns>/points`` -- the valid pixels' 3-D points in the camera frame (x right, y down,
  z forward), coloured by the image (``rerun.Points3D``), every ``points_stride``-th pixel.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, List, Optional, Union

import numpy as np

from ._ros_out import namespace

__all__ = ["RerunLogger"]


class RerunLogger:
    """Log predictions to a rerun viewer and/or an ``.rrd`` file; call it as ``logger(pred, frame)``.

    Args:
        image_topic: the recording's image topic (names the entity paths).
        spawn: start a viewer (``rerun`` on the PATH) and stream to it.
        save: write the recording to this ``.rrd`` file.
        points_stride: log every n-th pixel of every n-th row as a point.
        application_id: rerun's application id.

    Raises:
        ModuleNotFoundError: rerun-sdk is not installed (``pip install 'camgeo-dac[rerun]'``).
        ValueError: neither ``spawn`` nor ``save``, or a bad stride.
    """

    def __init__(self, image_topic: str, *, spawn: bool = False, save: Optional[Union[str, Path]] = None,
                 points_stride: int = 1, application_id: str = "dac_predict") -> None:
        try:
            import rerun as rr
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(f"the rerun view needs rerun-sdk, which is not installed ({exc}); install it "
                                      "with: pip install 'camgeo-dac[rerun]'", name=exc.name) from None

        if not spawn and save is None:
            raise ValueError("RerunLogger needs spawn=True or a save path")
        if isinstance(points_stride, bool) or not isinstance(points_stride, int) or points_stride < 1:
            raise ValueError(f"points_stride must be a positive integer, got {points_stride!r}")
        self._rr = rr
        self.rec = rr.RecordingStream(application_id)
        sinks: List[Any] = []
        if save is not None:
            self.save_path: Optional[Path] = Path(save)
            sinks.append(rr.FileSink(str(self.save_path)))
        else:
            self.save_path = None
        if spawn:
            rr.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        self.rec.set_sinks(*sinks)
        self.base = namespace(image_topic).strip("/") or "camera"
        self.stride = points_stride
        self.frames = 0

    def __call__(self, pred: Any, frame: Any) -> None:
        """Log one prediction and its :class:`~dac_models.infer.recording.RecordedFrame`."""
        rr, rec = self._rr, self.rec
        rec.set_time("stamp", timestamp=np.datetime64(int(frame.stamp_ns), "ns"))
        rec.set_time("frame", sequence=int(frame.index))
        rec.log(f"{self.base}/image", rr.Image(frame.image))
        rec.log(f"{self.base}/depth", rr.DepthImage(np.where(pred.valid, pred.range, 0).astype(np.float32), meter=1.0))
        s = self.stride
        ok = pred.valid[::s, ::s]
        rec.log(f"{self.base}/points", rr.Points3D(pred.points[::s, ::s][ok], colors=frame.image[::s, ::s][ok]))
        self.frames += 1

    def close(self) -> None:
        """Flush what was logged (the ``.rrd`` file is complete after this)."""
        self.rec.flush()
        self.rec.disconnect()
