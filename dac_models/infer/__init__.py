"""Metric depth for any camera: ``DepthAnyCamera(model).predict(image, camera)``.

The pipeline (DAC's test-time procedure, with exact geometry):

1. **Patch.**  :func:`camgeo.erp.patch_for_camera` picks the ERP patch that covers every
   valid ray of the camera, centred at the camera's true latitude (``-pitch``), in the
   gravity-aligned frame ``R_erp_from_cam = R_x(pitch) @ R_z(roll)``.
2. **Test resolution.**  At the model's canonical ERP height ``H_c`` (``config.erp_height``,
   DAC: 1400) that patch is ``h_c x w_c`` pixels.  The network runs on the same patch at a
   forward ERP height ``H_f = round(r * H_c)`` (see :func:`forward_ratio`): by default the
   shorter side of the patch is brought to the shorter side of the training patch
   (``config.patch_size``), never upsampled (``r <= 1``).  This reproduces DAC's test sizes
   (ScanNet++ 933x1400 -> 500x750, a 360 panorama 1400x2800 -> 500x1000, NYU 474x632 kept).
   The image is warped straight into the forward patch (no intermediate canonical patch).
3. **Model.**  The normalised patch, its per-pixel longitude/latitude and its validity mask go
   through the network, which predicts range at canonical scale.
4. **Metric rescaling.**  ``metric = prediction * H_f / H_c`` (DAC's
   ``pred_scale_factor``: forward size over canonical size; a coarser patch makes everything
   look farther away, so the raw prediction is too large by ``H_c / H_f``).
5. **Back to the image.**  The metric ERP range is mapped into the input camera's pixels with
   :func:`camgeo.erp_depth_to_image` (exact inverse warp; ``valid_bilinear`` by default), and
   converted to z-depth, unit rays and 3-D points.

Everything that cannot work raises ``ValueError`` naming the problem -- an image whose size
is not the camera's, an unreadable file, a camera without valid pixels or whose FoV is too
narrow for the model's canonical resolution -- rather than returning a wrong depth map.

Checkpoints: a directory holding ``model.safetensors`` (or ``ema.safetensors``) and
``config.json`` (what :mod:`dac_models.train` writes), or a ``NAME.safetensors`` file with a
sibling ``NAME.json`` (or ``config.json``); reading, writing and validating them is
:mod:`dac_models.weights.checkpoint` (its names are re-exported here).

Plans: everything geometric about one camera, pitch, roll and mask -- both sampling maps, the
masks, rays and range -> z factors -- is an :class:`InferencePlan`, built once and kept in a
bounded LRU cache (:class:`PlanCache`, ``DepthAnyCamera(..., plan_cache_size=4)``); a warm
prediction costs the network plus a few remaps.  Video and frame sequences:
:meth:`DepthAnyCamera.predict_video` (:mod:`.video`).

Layout: :mod:`.predictor` (:class:`DepthAnyCamera`, :class:`DepthPrediction`),
:mod:`.plan` (:func:`forward_ratio`, :class:`InferencePlan`, :class:`PlanCache`), :mod:`.images`
(image and camera inputs), :mod:`.photo_camera` (a photo's camera from its EXIF and lines), :mod:`.video` (frame sources and :func:`~.video.predict_video`),
:mod:`.temporal` (the metric scale kept steady along a sequence), :mod:`.recording` (ROS bags and
MCAP in and out), :mod:`.gravity` (pitch and roll from the image).
"""

from __future__ import annotations

from camgeo._lookup import lazy_exports

_EXPORTS = {
    "DEFAULT_MODEL_NAME": ".weights.checkpoint",
    "CheckpointError": ".weights.checkpoint",
    "DefaultWeightsMissingError": ".weights.checkpoint",
    "default_config_path": ".weights.checkpoint",
    "default_weights_path": ".weights.checkpoint",
    "export_checkpoint": ".weights.checkpoint",
    "load_model": ".weights.checkpoint",
    "read_checkpoint_config": ".weights.checkpoint",
    "save_model": ".weights.checkpoint",
    "training_command": ".weights.checkpoint",
    "camera_for_size": "images",
    "image_size": "images",
    "load_image": "images",
    "PhotoCamera": "photo_camera",
    "camera_from_photo": "photo_camera",
    "InferencePlan": "plan",
    "PlanCache": "plan",
    "forward_ratio": "plan",
    "DepthAnyCamera": "predictor",
    "DepthPrediction": "predictor",
    "default_precision": "predictor",
    "predict_recording": "recording",
    "read_recording": "recording",
    "ScaleStabilizer": "temporal",
}

__all__ = [
    "DepthAnyCamera",
    "DepthPrediction",
    "InferencePlan",
    "PlanCache",
    "default_precision",
    "CheckpointError",
    "DefaultWeightsMissingError",
    "DEFAULT_MODEL_NAME",
    "default_weights_path",
    "default_config_path",
    "training_command",
    "forward_ratio",
    "load_model",
    "save_model",
    "export_checkpoint",
    "read_checkpoint_config",
    "load_image",
    "image_size",
    "camera_for_size",
    "PhotoCamera",
    "camera_from_photo",
    "predict_recording",
    "read_recording",
    "ScaleStabilizer",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
