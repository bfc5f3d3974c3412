"""The exported computations as ``nn.Module`` objects: the whole fixed-camera predictor and the bare network.

:class:`FixedCameraGraph` is :meth:`DepthAnyCamera.predict <dac_models.infer.DepthAnyCamera.predict>`
with ``sampler="torch"`` and ``precision="fp32"`` for one :class:`~dac_models.infer.InferencePlan`,
written as one traceable function: every array of the plan is a buffer (an ONNX constant), every step
is the predictor's own (the grids are the plan's warpers' grids, the validity rule is the plan's).
Nothing here derives geometry.

Steps, for a uint8 ``(H, W, 3)`` RGB image:

1. ``x = image / 255`` as float32, CHW; bilinear sampling through the forward grid (zeros outside,
   ``align_corners=False``; invalid entries of the plan's grids lie far outside the image).
2. ``(x - mean) / std`` times ``erp_valid``; the network on it with the patch's longitude / latitude
   and ``mask=erp_valid``.
3. ``support = erp_support & isfinite(d) & (d > 0)``; ``erp = d * scale`` on ``support``, else 0.
4. One bilinear sampling of ``[erp, support]`` through the back grid gives numerator and weight;
   ``valid = base_valid & support[nearest] & (weight > 0)`` (bilinear; ``nearest``: without the weight
   and ``range = erp[nearest]``); ``range = num / weight`` on ``valid``, else 0; ``z = range * z_factor``.

How the two bilinear samplings are written (``sampling``): ``"grid_sample"`` (the default) is ONNX
``GridSample`` (opset 16) with the grids as constants.  ``"gather"`` turns each fixed grid into its
four taps once, at export -- flat source indices and bilinear weights, the weights of taps outside the
source 0, exactly ``grid_sample``'s zero padding -- and the graph does a ``GatherElements``, a multiply
and a sum per call (:func:`bilinear_taps`): no ``GridSample`` op, so it exports at opset 11 and runs on
runtimes and accelerator compilers without that op, for 2.4x the constant bytes; onnxruntime runs it
faster than ``GridSample``, OpenVINO slower (``benchmarks/bench_export_speed.py``, docs/dac/deploy.md).
Both give ``grid_sample``'s values to float rounding.
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Tuple, cast

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["FixedCameraGraph", "NetworkGraph", "SAMPLINGS", "bilinear_taps", "plan_constants"]

#: how :class:`FixedCameraGraph` writes its two bilinear samplings (see the module notes).
SAMPLINGS = ("grid_sample", "gather")


def _depth_of(out: Any) -> torch.Tensor:
    """The ``(B, 1, h, w)`` depth of a model output (a tensor or a dict with ``"depth"``)."""
    depth = out["depth"] if isinstance(out, Mapping) else out
    if not isinstance(depth, torch.Tensor):
        raise TypeError(f"the model returned {type(depth).__name__}; expected a tensor or a dict with 'depth'")
    return depth.float()


def plan_constants(plan: Any) -> Dict[str, torch.Tensor]:
    """The plan's arrays that the graph holds, as CPU tensors (what :func:`constant_bytes` counts).

    Args:
        plan: a ``sampler="torch"`` :class:`~dac_models.infer.InferencePlan` on the CPU.

    Returns:
        ``{name: tensor}``: ``fwd_grid`` ``(1, h, w, 2)``, ``erp_valid`` / ``erp_support`` ``(h, w)``
        bool, ``lonlat`` ``(1, 2, h, w)``, ``back_grid`` ``(1, H, W, 2)``, ``base_valid``
        ``(H, W)`` bool, ``nearest`` ``(H, W)`` int32 flat patch index, ``z_factor``
        ``(H, W)`` float32.
    """
    like = torch.zeros((), dtype=torch.float32)
    fwd_grid, _ = plan.forward._grid(like)  # invalid entries lie far outside: zeros, masked below
    back_grid, _ = plan.back._grid(like)
    h, w = plan.patch.height, plan.patch.width
    H, W = plan.camera.height, plan.camera.width
    if int(np.max(plan._nearest)) >= 2**31:  # pragma: no cover - refused earlier by the size check
        raise ValueError("the patch is too large for int32 indices")
    return {
        "fwd_grid": fwd_grid.reshape(1, h, w, 2).contiguous(),
        "erp_valid": torch.from_numpy(plan.erp_valid.copy()),
        "erp_support": torch.from_numpy(plan.erp_support.copy()),
        "lonlat": plan.lonlat.detach().cpu().float()[None].contiguous(),
        "back_grid": back_grid.reshape(1, H, W, 2).contiguous(),
        "base_valid": torch.from_numpy(np.ascontiguousarray(plan._base_valid, dtype=bool).reshape(H, W)),
        "nearest": torch.from_numpy(plan._nearest.astype(np.int32).reshape(H, W)),
        "z_factor": torch.from_numpy(np.array(plan.z_factor, dtype=np.float32)),
    }


def bilinear_taps(grid: torch.Tensor, source_hw: Tuple[int, int]) -> Tuple[torch.Tensor, torch.Tensor]:
    """The four taps of ``grid_sample(bilinear, zeros, align_corners=False)`` through a fixed grid.

    Args:
        grid: ``(1, h, w, 2)`` float32 normalised ``(x, y)`` sampling positions (``grid_sample``'s).
        source_hw: ``(H, W)`` of the sampled image.

    Returns:
        ``(index, weight)``: ``index`` ``(4 * h * w,)`` int32 flat source pixels (tap-major: all
        north-west taps, then north-east, south-west, south-east), ``weight`` ``(4, h * w)`` float32;
        a tap outside the source (or of a non-finite position) has weight 0 and index 0.  The sampled
        value of pixel ``i`` is ``sum_k weight[k, i] * source.flat[index[k * h * w + i]]``.
    """
    H, W = (int(v) for v in source_hw)
    g = grid.reshape(-1, 2).to(torch.float32)
    finite = torch.isfinite(g).all(dim=1)
    g = torch.where(finite[:, None], g, torch.full_like(g, -4.0))
    # grid_sample's unnormalisation and weights, in the same float32 operations
    ix = ((g[:, 0] + 1) * W - 1) / 2
    iy = ((g[:, 1] + 1) * H - 1) / 2
    x0, y0 = torch.floor(ix), torch.floor(iy)
    x1, y1 = x0 + 1, y0 + 1
    taps = ((x0, y0, (x1 - ix) * (y1 - iy)), (x1, y0, (ix - x0) * (y1 - iy)),
            (x0, y1, (x1 - ix) * (iy - y0)), (x1, y1, (ix - x0) * (iy - y0)))
    index, weight = [], []
    for x, y, wt in taps:
        inside = (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1) & finite
        xi = torch.where(inside, x, torch.zeros_like(x)).to(torch.int64)  # exact: no float products
        yi = torch.where(inside, y, torch.zeros_like(y)).to(torch.int64)
        index.append(yi * W + xi)
        weight.append(torch.where(inside, wt, torch.zeros_like(wt)))
    if H * W >= 2**31:
        raise ValueError(f"source {W}x{H} is too large for int32 tap indices")
    return torch.cat(index).to(torch.int32), torch.stack(weight)


def _sample_taps(x: torch.Tensor, index: torch.Tensor, weight: torch.Tensor, out_hw: Tuple[int, int]) -> torch.Tensor:
    """``(1, C, h, w)`` bilinear samples of ``x`` ``(1, C, H, W)`` through :func:`bilinear_taps`."""
    c = x.shape[1]
    # torch.gather (ONNX GatherElements), not index_select (Gather): onnxruntime's Gather copies one element
    # per index
    flat_index = index.to(torch.int64)[None].expand(c, -1)
    taken = torch.gather(x.reshape(c, -1), 1, flat_index).reshape(c, 4, -1)
    return (taken * weight).sum(dim=1).reshape(1, c, out_hw[0], out_hw[1])


class FixedCameraGraph(nn.Module):
    """The whole predictor for one camera: uint8 image in, metric range / z / validity out.

    Args:
        model: the DAC network (``model(image, lonlat, mask=mask)``, see
            :class:`~dac_models.infer.DepthAnyCamera`).
        plan: the camera's ``sampler="torch"`` CPU :class:`~dac_models.infer.InferencePlan`.
        mean: the three normalisation means (RGB in ``[0, 1]``).
        std: the three normalisation standard deviations.

        erp_outputs: also return the patch-side ``erp_range`` ``(h, w)`` float32 (metres, 0 off the
            support) and ``erp_support`` ``(h, w)`` bool (what
            :class:`~dac_models.infer.DepthPrediction` holds as ``erp_range`` / ``erp_support``).
        sampling: ``"grid_sample"`` or ``"gather"`` (:data:`SAMPLINGS`, the module notes).

    ``forward(image)``: ``image`` uint8 ``(H, W, 3)`` RGB; returns ``(range, z, valid, z_valid)``:
    ``(H, W)`` float32 metres (0 where invalid), float32 z-depth, bool, bool (``valid`` and the ray
    in front of the camera); then ``(erp_range, erp_support)`` with ``erp_outputs``.
    """

    fwd_grid: torch.Tensor
    erp_valid: torch.Tensor
    support_mask: torch.Tensor
    lonlat: torch.Tensor
    back_grid: torch.Tensor
    base_valid: torch.Tensor
    nearest: torch.Tensor
    z_factor: torch.Tensor
    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, model: nn.Module, plan: Any, mean: Any, std: Any, erp_outputs: bool = False,
                 sampling: str = "grid_sample") -> None:
        super().__init__()
        if sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {SAMPLINGS}, got {sampling!r}")
        self.model = model
        self.erp_outputs = bool(erp_outputs)
        self.sampling = sampling
        self.nearest_mode = plan.resample == "nearest"
        self.scale = float(plan.scale)
        for name, t in plan_constants(plan).items():
            # "support_mask": the name erp_support is the graph's output (dynamo refuses a duplicate name)
            self.register_buffer("support_mask" if name == "erp_support" else name, t, persistent=False)
        self.register_buffer("mean", torch.tensor(np.asarray(mean, np.float32).reshape(1, 3, 1, 1)), persistent=False)
        self.register_buffer("std", torch.tensor(np.asarray(std, np.float32).reshape(1, 3, 1, 1)), persistent=False)
        self.patch_hw = (plan.patch.height, plan.patch.width)
        self.image_hw = (plan.camera.height, plan.camera.width)
        if sampling == "gather":
            for name, grid, src in (("fwd", self.fwd_grid, self.image_hw), ("back", self.back_grid, self.patch_hw)):
                index, weight = bilinear_taps(grid, src)
                self.register_buffer(f"{name}_index", index, persistent=False)
                self.register_buffer(f"{name}_weight", weight, persistent=False)
            del self.fwd_grid, self.back_grid  # not graph constants with taps

    def _bilinear(self, x: torch.Tensor, which: str) -> torch.Tensor:
        """The forward (``"fwd"``) or back (``"back"``) bilinear sampling of ``x`` ``(1, C, H, W)``."""
        out_hw = self.patch_hw if which == "fwd" else self.image_hw
        if self.sampling == "gather":
            return _sample_taps(x, getattr(self, f"{which}_index"), getattr(self, f"{which}_weight"), out_hw)
        return F.grid_sample(x, getattr(self, f"{which}_grid"), mode="bilinear", padding_mode="zeros",
                             align_corners=False)

    def network_input(self, image: torch.Tensor) -> torch.Tensor:
        """``(1, 3, h, w)`` normalised, masked patch of a uint8 ``(H, W, 3)`` image (the predictor's
        ``image_array`` -> ``warp_image`` -> normalisation)."""
        if self.sampling == "gather":  # gather the taps from the HWC bytes: no full-size float copy of the image
            index = cast(torch.Tensor, self.fwd_index)  # a buffer: nn.Module types it Tensor | Module
            weight = cast(torch.Tensor, self.fwd_weight)
            rows = index.to(torch.int64)[:, None].expand(-1, 3)  # GatherElements, as in _sample_taps
            taps = torch.gather(image.reshape(-1, 3), 0, rows).to(torch.float32)
            rgb = (taps.reshape(4, -1, 3) * weight[..., None]).sum(dim=0) / 255.0
            erp = rgb.transpose(0, 1).reshape(1, 3, self.patch_hw[0], self.patch_hw[1])
        else:
            x = (image.to(torch.float32) / 255.0).permute(2, 0, 1)[None]
            erp = self._bilinear(x, "fwd")
        return ((erp - self.mean) / self.std) * self.erp_valid.to(torch.float32)

    def forward(self, image: torch.Tensor) -> Tuple[torch.Tensor, ...]:
        x = self.network_input(image)
        out = self.model(x, self.lonlat, mask=self.erp_valid[None, None])
        d = _depth_of(out)[0, 0]
        support = self.support_mask & torch.isfinite(d) & (d > 0)
        erp = torch.where(support, d * self.scale, torch.zeros_like(d))
        # torch.gather (ONNX GatherElements): onnxruntime's Gather copies one element per index, 2.3 of ~40 ms
        # per call for the 512x512 default on one thread; GatherElements takes 0.3 ms
        nearest = self.nearest.reshape(-1).to(torch.int64)
        flat_support = torch.gather(support.reshape(-1), 0, nearest).reshape(self.nearest.shape)
        valid = self.base_valid & flat_support
        if self.nearest_mode:
            rng = torch.gather(erp.reshape(-1), 0, nearest).reshape(self.nearest.shape)
        else:
            both = torch.stack([erp, support.to(torch.float32)])[None]
            sampled = self._bilinear(both, "back")
            num, den = sampled[0, 0], sampled[0, 1]
            valid = valid & (den > 0)
            rng = num / torch.where(valid, den, torch.ones_like(den))
        rng = torch.where(valid, rng, torch.zeros_like(rng))
        z = rng * self.z_factor
        if self.erp_outputs:
            return rng, z, valid, valid & (self.z_factor > 0), erp, support
        return rng, z, valid, valid & (self.z_factor > 0)


class NetworkGraph(nn.Module):
    """The bare network on its ERP input (``--network-only``).

    ``forward(image, lonlat, mask)``: ``image`` ``(1, 3, h, w)`` float32 normalised RGB
    (``(rgb / 255 - mean) / std``, 0 outside the mask), ``lonlat`` ``(1, 2, h, w)`` float32 longitude
    and latitude (radians) of every patch pixel, ``mask`` ``(1, 1, h, w)`` bool; returns ``depth``
    ``(1, 1, h, w)`` float32 range at the canonical scale (multiply by the metadata's ``scale`` for
    metres at this resolution).
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, image: torch.Tensor, lonlat: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return _depth_of(self.model(image, lonlat, mask=mask))
