"""Evaluation: run a model over a test set, score, tabulate -- with the paper's protocol or ours.

* :func:`evaluate_paper` (``dac eval --protocol dac``) is the paper's protocol: each view
  rebuilt as the released test loaders build it (:func:`paper_input`: ERP patch at the
  published size, ground truth nearest-resampled into it, crops on it) and scored with their
  aggregation; it needs a network and one of the six test sets (:data:`PAPER_TEST_SETS`).
* :func:`evaluate` (``--protocol camgeo``) runs any predictor over a dataset adapter (or any
  sequence of :class:`~dac_models.data.Sample`) and returns an :class:`EvalReport`:
  the metrics of :mod:`dac_models.metrics` plus every setting that changes them.
* :func:`write_table` writes reports as a table shaped like the paper's Table 2
  (rows: methods; columns: per dataset delta1 and AbsRel, or any metrics) in
  Markdown, CSV and JSON.
* :class:`Metric3DBaseline` and :func:`canonical_to_metric` evaluate a
  Metric3D-style canonical-focal model the way the paper does.
* :func:`main` is ``dac eval``.

**Predictors.**  Anything of these forms is accepted:

* an object with ``predict(image, camera, pitch=0.0, roll=0.0)`` (the
  ``DepthAnyCamera`` interface), or a plain callable with that signature;
* an object with ``wants_sample = True``: called as ``predictor(sample)``
  (oracles, cached predictions).

It returns either an array (Torch or NumPy, ``(H, W)`` or with leading
singleton dimensions) of metric **range** in the input image's pixels, or an
object / mapping with ``range`` (``H x W``), optionally ``valid`` (bool), and
optionally ``erp_range`` / ``erp_valid`` / ``patch`` (the prediction in the
ERP patch, a :class:`camgeo.Equirectangular` camera, gravity-aligned with
``R_erp_from_cam = R_x(pitch) R_z(roll)`` of the pitch/roll it was given).
Predictors that return z-depth: pass ``output_kind="z"``.

**Spaces.**  ``space="image"`` scores the prediction against the ground truth
in the input camera's pixels (z-depth ground truth converted to range with the
camera's exact rays).  ``space="erp"`` scores in the ERP patch, as the DAC code
does: the predictor's own ``erp_range`` and ``patch`` when it provides them,
else a patch from :func:`camgeo.erp.patch_for_camera` at ``erp_height``
(a full-ERP input is its own ERP space); ground truth (with its validity and
crop masks) and, when needed, the prediction are resampled into the patch with
nearest-neighbour sampling, never mixing valid and invalid pixels.
``weighting="cos_lat"`` weighs every pixel by the cosine of its latitude in the
gravity-aligned frame (Pano3D's spherical weighting); ``None`` is DAC's
unweighted protocol.

Layout: :mod:`.paper_loader` (the loaders' inputs: :func:`paper_input`), :mod:`.paper` (:func:`evaluate_paper`),
:mod:`.protocol` (:func:`evaluate`), :mod:`.predictors` (accepted predictors and outputs),
:mod:`.report` (:class:`EvalReport`), :mod:`.tables` (Markdown / CSV / JSON), :mod:`.baseline`
(Metric3D), :mod:`.cli` (``dac eval``).
"""

from __future__ import annotations

from camgeo._lookup import lazy_exports

# module (relative to this package) -> the public names it defines, each imported on first use
_BY_MODULE = {
    "report": ("EvalReport",),
    "predictors": ("Prediction", "GroundTruthPredictor"),
    "protocol": ("evaluate",),
    "paper": ("evaluate_paper", "PAPER_METRICS"),
    "paper_loader": ("paper_input", "PaperInput", "PaperTestSet", "PAPER_TEST_SETS"),
    "tables": ("write_table", "results_table", "load_reports", "DATASET_TITLES", "TABLE_METRICS"),
    "baseline": ("canonical_to_metric", "metric3d_focal", "Metric3DBaseline"),
    "cli": ("main",),
}
_EXPORTS = {name: module for module, names in _BY_MODULE.items() for name in names}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
