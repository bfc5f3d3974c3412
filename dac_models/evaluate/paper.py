"""``--protocol dac``: the paper's evaluation, as its released test script runs it.

:func:`evaluate_paper` runs a network (anything with DAC's call contract
``model(image, lat_range=, long_range=, mask=)``; the released checkpoints through
:func:`dac_models.load`) over one of the six test sets and scores it the way the authors'
``scripts/test_dac.py`` does:

* every view is rebuilt as its test loader hands it over (:func:`~.paper_loader.paper_input`:
  ERP patch at the published ``fwd_sz``, ground truth nearest-resampled into it, crops on it);
* the network output times ``pred_scale_factor`` is scored on the loader's mask only;
* metrics as ``dac/utils/metrics.py``: delta, AbsRel, SqRel, log10 pooled over the pixels of
  a batch and batches weighted by their image count, RMSE, RMSE-log and SILog per image,
  ``1e-6`` inside the square roots, SILog with the unbiased variance; the official command
  runs at batch size 1 (``aggregation=1``).

What differs from the authors' script, on purpose: an image without a scored pixel is
skipped and counted (theirs turns every metric into NaN), and a non-finite prediction raises.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np

from ..metrics import DATASET_CAPS, METRIC_NAMES, MIN_DEPTH, MetricAccumulator
from .paper_loader import PAPER_TEST_SETS, PaperInput, PaperTestSet, paper_input
from .report import EvalReport

__all__ = ["evaluate_paper", "paper_test_set", "find_ego_masks", "run_network", "PAPER_METRICS",
           "EGO_MASK_FILES"]

#: Metrics of Table 2.
PAPER_METRICS = ("d1", "d2", "d3", "abs_rel", "rmse", "log10")
#: KITTI-360's ego-vehicle masks in the DAC repository (``splits/kitti360/``), True = excluded.
EGO_MASK_FILES = {"image_02": "mask_left_fisheye.npy", "image_03": "mask_right_fisheye.npy"}


def paper_test_set(name: str) -> PaperTestSet:
    """The released test configuration of a test set (registry name)."""
    try:
        return PAPER_TEST_SETS[name]
    except KeyError:
        raise ValueError(f"the dac protocol knows the paper's test sets {sorted(PAPER_TEST_SETS)}, not {name!r} "
                         "(use --protocol camgeo)") from None


def find_ego_masks(root: Any, explicit: Any = None) -> Dict[str, np.ndarray]:
    """KITTI-360 ego-vehicle masks ``{camera_name: (H, W) bool, True = ego vehicle / border}``.

    Looked up in ``explicit`` (a folder) or at the dataset ``root`` and ``splits/kitti360/``
    beside it (the DAC repository's place); ``{}`` when absent.
    """
    from ..data.datasets.base import find_side_file
    from ..data.io import DatasetNotFoundError

    out: Dict[str, np.ndarray] = {}
    roots = [Path(explicit)] if explicit is not None else [Path(root)]
    for cam, fname in EGO_MASK_FILES.items():
        try:
            p = find_side_file(fname, roots, "kitti360", None, "KITTI-360 ego mask")
        except DatasetNotFoundError:
            continue
        m = np.load(p, allow_pickle=False)
        if m.ndim != 2:
            raise ValueError(f"{p}: an ego mask must be a 2-D array, got shape {m.shape}")
        out[cam] = m.astype(bool)
    return out


def _image_tensor(inp: PaperInput, mean: Sequence[float], std: Sequence[float], device: Any) -> Any:
    import torch

    x = torch.from_numpy(inp.image).to(device).permute(2, 0, 1)[None].float() / 255.0
    m = torch.tensor(list(mean), dtype=torch.float32, device=device).view(1, 3, 1, 1)
    s = torch.tensor(list(std), dtype=torch.float32, device=device).view(1, 3, 1, 1)
    return (x - m) / s


def run_network(model: Any, inp: PaperInput, device: Any = "cpu") -> np.ndarray:
    """Metric range of one view: the network on :class:`PaperInput` times its scale, ``(h, w)`` float64."""
    import torch

    cfg = model.config
    x = _image_tensor(inp, cfg.image_mean, cfg.image_std, device)
    lat = torch.tensor([inp.lat_range], dtype=torch.float32, device=device)
    lon = torch.tensor([inp.long_range], dtype=torch.float32, device=device)
    kw: Dict[str, Any] = {"lat_range": lat, "long_range": lon}
    if inp.attn_mask is not None:
        kw["mask"] = torch.from_numpy(inp.attn_mask).to(device)[None, None]
        if "fill_masked" in inspect.signature(model.forward).parameters:
            kw["fill_masked"] = False  # the official loaders' image is used as it is
    with torch.no_grad():
        out = model(x, **kw)
    depth = out["depth"] if isinstance(out, Mapping) else out
    d = depth.detach().float().cpu().numpy()
    while d.ndim > 2 and d.shape[0] == 1:
        d = d[0]
    if d.shape != inp.gt.shape:
        raise ValueError(f"the network returned depth of shape {d.shape} for an input of {inp.gt.shape}")
    return d.astype(np.float64) * inp.scale


def _for_model(ts: PaperTestSet, model: Any) -> PaperTestSet:
    """The test config for the model's canonical ERP height (the released models': 1400, as published).

    The network predicts range at its canonical resolution.  For a model with another canonical
    height ``H`` the config is scaled by ``H / 1400`` -- ``cano_sz`` and ``fwd_sz`` alike -- so the
    network sees each view at the same resolution relative to its canonical ERP as the released
    models do (e.g. NYU: 1.0127 x canonical); run unscaled, it would be several times off its
    training resolution and its metric output off by that factor.
    """
    h = int(getattr(model.config, "erp_height", ts.cano_size[0]) or ts.cano_size[0])
    h0 = ts.cano_size[0]
    if h == h0:
        return ts
    k = h / h0
    fwd = (max(1, int(round(ts.fwd_size[0] * k))), max(1, int(round(ts.fwd_size[1] * k))))
    cano = (h, 2 * h) if ts.cano_size[1] == 2 * h0 else (h, h)
    return dataclasses.replace(ts, cano_size=cano, fwd_size=fwd)


def _crop_for(name: str, model: Any, crop: Any) -> Any:
    if crop != "default":
        return None if crop in ("none", "") else crop
    # the released Swin-L outdoor KITTI config has crop "" (no crop); the ResNet-101 one "garg"
    if name == "kitti" and str(getattr(model.config, "backbone", "")).startswith("swin"):
        return None
    return "default"


def _samples(dataset: Any, max_samples: Optional[int], progress: bool) -> Iterable[Any]:
    n = len(dataset)
    if max_samples is not None:
        n = min(n, int(max_samples))
    it: Iterable[Any] = (dataset[i] for i in range(n))
    if progress:
        from tqdm import tqdm

        it = tqdm(it, total=n, desc="eval (dac protocol)")
    return it


def evaluate_paper(
    model: Any,
    dataset: Any,
    *,
    dataset_name: Optional[str] = None,
    method: Optional[str] = None,
    crop: Any = "default",
    ego_mask: Union[str, None, Mapping[str, np.ndarray]] = "auto",
    aggregation: Union[str, int] = 1,
    device: Any = "cpu",
    max_samples: Optional[int] = None,
    keep_per_image: bool = False,
    progress: bool = False,
) -> EvalReport:
    """Score ``model`` on one of the paper's test sets with the paper's protocol.

    Args:
        model: a DAC network (``.config`` a :class:`~dac_models.DACConfig`), e.g. ``dac_models.load(spec)``.
        dataset: the test set's adapter (``create_dataset("scannetpp", root)``) or a sequence of its samples.
        dataset_name: registry name (default: ``dataset.name``).
        method: table row name (default: the model config's name).
        crop: ``"default"`` (the released config's: NYU Eigen; KITTI Garg, none for Swin-L
            models), ``"none"``, ``"eigen_nyu"``, ``"garg"``, ``"eigen"``.
        ego_mask: KITTI-360 only: ``"auto"`` (the DAC repository's
            ``mask_{left,right}_fisheye.npy`` when found beside the root), ``None``, or
            ``{"image_02": mask, "image_03": mask}``.  The authors' test script does not load
            them, and their outdoor network ignores attention masks, so Table 2 has none.
        aggregation: DAC's batch size of the pooled metrics (1: the official command), or ``"pixels"``.
        device: Torch device of the model.
        max_samples: only the first views.
        keep_per_image: store per-image metrics.
        progress: progress bar.
    """
    name = dataset_name or getattr(dataset, "name", None) or ""
    ts = _for_model(paper_test_set(name), model)
    masks: Mapping[str, np.ndarray] = {}
    if name == "kitti360":
        if ego_mask == "auto":
            masks = find_ego_masks(getattr(dataset, "root", ".")) if getattr(dataset, "root", None) else {}
        elif isinstance(ego_mask, Mapping):
            masks = ego_mask
    crop_used = _crop_for(name, model, crop)
    acc = MetricAccumulator(aggregation=aggregation, keep_per_image=keep_per_image, min_depth=MIN_DEPTH,
                            invalid_pred="raise", silog_ddof=1, rmse_eps=1e-6)
    notes: List[Dict[str, Any]] = []
    n_gt = 0
    for i, sample in enumerate(_samples(dataset, max_samples, progress)):
        em = masks.get(str(sample.meta.get("camera_name", ""))) if masks else None
        inp = paper_input(sample, ts, crop=crop_used, ego_mask=em)
        pred = run_network(model, inp, device)
        acc.kwargs["max_depth"] = float(sample.depth_cap)
        n_gt += int(inp.mask.sum())
        acc.update(pred, inp.gt, inp.mask, index=i, image=str(sample.meta.get("image_path", "")))
        if not notes or notes[-1] != inp.notes:
            notes.append(dict(inp.notes))
    res = acc.compute()
    counts = {k: res[k] for k in ("n_images", "n_empty", "n_pixels", "n_dropped")}
    counts["n_gt_pixels"] = n_gt
    counts["coverage"] = res["n_pixels"] / n_gt if n_gt else float("nan")
    gt_notes = sorted({n["gt"] for n in notes})
    settings: Dict[str, Any] = {
        "protocol": "dac",
        "space": "erp",
        "test_config": ts.config,
        "fwd_size": list(ts.fwd_size),
        "cano_size": list(ts.cano_size),
        "cano_from": ("test config" if ts.cano_size[0] == PAPER_TEST_SETS[name].cano_size[0] else
                      f"model erp_height (test config scaled by {ts.cano_size[0]}/{PAPER_TEST_SETS[name].cano_size[0]})"),
        "patch": ts.patch,
        "crop": sorted({str(n["crop"]) for n in notes}) if notes else None,
        "ego_mask": sorted(masks) if masks and any(n["ego_mask"] for n in notes) else None,
        "ground_truth": gt_notes[0] if len(gt_notes) == 1 else gt_notes,
        "aggregation": aggregation,
        "min_depth": MIN_DEPTH,
        "max_depth": float(getattr(dataset, "cap", DATASET_CAPS.get(name, math.nan))),
        "rmse_eps": 1e-6,
        "silog_ddof": 1,
        "depth": "range",
        "max_samples": max_samples,
    }
    if settings["crop"] is not None and len(settings["crop"]) == 1:
        settings["crop"] = None if settings["crop"][0] == "None" else settings["crop"][0]
    info = getattr(model, "load_info", None)
    if info is not None and hasattr(info, "to_dict"):
        settings["model"] = info.to_dict()
    row = method or str(getattr(model.config, "name", type(model).__name__))
    metrics = {k: res[k] for k in METRIC_NAMES}
    return EvalReport(row, name, metrics, counts, settings, list(acc.per_image))

