"""What the authors' test pipeline feeds the network and scores, rebuilt from its formulas.

``dac eval --protocol dac`` reproduces Table 2 of the paper, so it rebuilds, for every test
view, the network input and the scored pixels exactly as the released test loaders
(``dac/dataloders/{m3d,gv2,scannetpp_erp,kitti360_erp,nyu_erp,kitti_erp}.py``) and test
configs (``configs/test/dac_*_test_<set>.json``) define them -- including the parts that our
exact geometry (:mod:`dac_models.infer`, ``--protocol camgeo``) does differently:

* **The patch.**  A gnomonic ERP window of ``patch_h x patch_w`` pixels of a full ERP of
  height ``cano_h`` (``cano_sz[0]``, 1400), centred at longitude 0 and latitude 0 (the test
  loaders use no pitch), whose pixel rows and columns are ``linspace`` *including both
  ends* of the window's angular span ``(patch_h / cano_h) pi`` x ``(patch_w / (2 cano_h)) 2 pi``
  -- so the row spacing is ``span / (patch_h - 1)``, not ``span / patch_h``.  Its width: the
  whole ERP (Pano3D), ``cano_h`` columns = 180 deg (ScanNet++, KITTI-360),
  ``int(cano_h (wFoV + 0.314) / pi)`` (NYU, ``wFoV = 1.105``) or
  ``int(cano_h (wFoV + 0.628) / pi)`` (KITTI, ``wFoV = 2 atan(W / 2 fx)``); its height
  ``int(patch_w fwd_h / fwd_w)``.
* **The sampling.**  Each patch pixel's ray is projected with the authors' camera formulas
  (pinhole ``f x / z + c``; Kannala-Brandt on ``theta = acos(z)``; Mei with the tangential
  terms added *one after the other* on the radially distorted values, which moves KITTI-360
  samples by up to 0.16 px against OpenCV's order) and normalised as
  ``g = (u - W / 2) / (W / 2)`` for ``grid_sample(align_corners=True)`` -- that samples image
  column ``u (W - 1) / W``, not ``u``.  ScanNet++'s nerfstudio ``cx`` counts from the pixel
  corner (ours = theirs - 0.5).  RGB is bilinear, depth and masks nearest, and everything
  outside ``|g| < 1`` is zero.  The sampling grid is float32 like theirs.
* **The resize.**  Their ``resize_for_input``: scale ``s = min(fwd_h / c_h, fwd_w / c_w)``
  (``c`` the patch, or ``cano_sz`` after a ``cano_h / H`` step for Pano3D and KITTI-360),
  ``int(s h) x int(s w)`` with OpenCV's linear (RGB) and nearest (depth, mask) resize, padded
  to ``fwd_sz`` (ScanNet++: 499 rows + 1 black row).  RGB is quantised to 8 bits (truncation)
  before the resize (ScanNet++, KITTI-360) or after it (NYU, KITTI).  ``s`` is the metric
  factor (``pred_scale_factor``).
* **Ground truth.**  Range in the patch: NYU and KITTI z-depth converted as
  ``z sqrt((u - cx)^2 + (v - cy)^2 + fx^2) / fx`` (``fx`` for both axes), ScanNet++ z divided
  by the ``z`` of the scene's ``grid_fisheye.npy`` ray table (cubic-upsampled; exact rays when
  the table is absent); scored where ``0.01 < gt < cap``, inside the NYU Eigen crop
  ``[45:471, 41:601]`` or KITTI's Garg crop *of the network input*.
* **Attention mask.**  The resized ``|g| < 1`` mask (absent for Pano3D, where the network
  thresholds the image).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Tuple

import numpy as np

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

__all__ = ["PaperTestSet", "PAPER_TEST_SETS", "PaperInput", "paper_input", "dac_sampling_grid", "patch_size",
           "IMAGENET_MEAN_255"]

#: ``resize_for_input``'s default padding colour (ImageNet mean, 0-255).
IMAGENET_MEAN_255 = (123.675, 116.28, 103.53)


@dataclasses.dataclass(frozen=True)
class PaperTestSet:
    """One released test configuration (``configs/test/dac_*_test_<set>.json`` + its loader).

    Attributes:
        name: our registry name.
        fwd_size: ``fwd_sz``, the network input ``(H, W)``.
        cano_size: ``cano_sz``.
        patch: ``"full"`` (the input is a full ERP), ``"half"`` (``cano_h`` columns, 180 deg),
            ``"fov"`` (the image's horizontal FoV plus ``fov_margin``).
        fov_margin: radians added to the FoV (``"fov"`` patches).
        fov: fixed horizontal FoV (NYU's 1.105 rad), else from the camera.
        crop: evaluation crop on the network input (``"eigen_nyu"``, ``"garg"`` or ``None``).
        quantize: ``"before"`` / ``"after"`` the resize (8-bit truncation), ``"none"`` (uint8 input).
        pad_rgb: padding colour of the resize (0-255).
        resize_from: ``"patch"`` (canonical shape = the patch) or ``"cano"`` (``cano_sz`` after a
            ``cano_h / patch_h`` step).
        crop_anchor: ``preprocess_crop``'s window: ``"top_left"`` or ``"bottom_center"``.
        attn_mask: the loader gives the network an attention mask.
        cx_offset: the authors' principal point minus ours (nerfstudio: +0.5).
        gt: ``"range"`` (as read), ``"pinhole_fx"`` or ``"kb_grid"`` (see the module notes).
        config: the released test config it reproduces.
    """

    name: str
    fwd_size: Tuple[int, int]
    cano_size: Tuple[int, int]
    patch: str
    crop: Optional[str] = None
    quantize: str = "before"
    pad_rgb: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    resize_from: str = "patch"
    crop_anchor: str = "top_left"
    attn_mask: bool = True
    cx_offset: float = 0.0
    gt: str = "range"
    fov_margin: float = 0.0
    fov: Optional[float] = None
    config: str = ""


def _pano(name: str, short: str) -> PaperTestSet:
    return PaperTestSet(name, (512, 1024), (1400, 2800), "full", quantize="none", pad_rgb=IMAGENET_MEAN_255,
                        resize_from="cano", attn_mask=False, config=f"configs/test/dac_*_indoor_test_{short}.json")


#: The six released test configurations, by registry name.
PAPER_TEST_SETS: Dict[str, PaperTestSet] = {
    "matterport3d": _pano("matterport3d", "m3d"),
    "gv2": _pano("gv2", "gv2"),
    "scannetpp": PaperTestSet("scannetpp", (500, 750), (1400, 1400), "half", cx_offset=0.5, gt="kb_grid",
                              config="configs/test/dac_*_indoor_test_scannetpp.json"),
    "kitti360": PaperTestSet("kitti360", (700, 700), (1400, 1400), "half", pad_rgb=IMAGENET_MEAN_255,
                             resize_from="cano", crop_anchor="bottom_center",
                             config="configs/test/dac_*_outdoor_test_kitti360.json"),
    "nyu": PaperTestSet("nyu", (480, 640), (1400, 1400), "fov", crop="eigen_nyu", quantize="after",
                        gt="pinhole_fx", fov_margin=0.314, fov=1.105,
                        config="configs/test/dac_*_indoor_test_nyu.json"),
    "kitti": PaperTestSet("kitti", (300, 1000), (1400, 1400), "fov", crop="garg", quantize="after",
                          crop_anchor="bottom_center", gt="pinhole_fx", fov_margin=0.628,
                          config="configs/test/dac_resnet101_outdoor_test_kitti.json (Swin-L: crop '')"),
}


@dataclasses.dataclass
class PaperInput:
    """One view as the authors' test loader hands it to the network and the metrics.

    Attributes:
        image: ``(h, w, 3)`` uint8 network input (before ImageNet normalisation).
        attn_mask: ``(h, w)`` bool attention mask, or ``None`` (Pano3D).
        lat_range: ``(first, last)`` latitude of the patch rows (radians, positive down).
        long_range: ``(first, last)`` longitude of the patch columns.
        gt: ``(h, w)`` float32 ground-truth range (0 where none).
        mask: ``(h, w)`` bool: the scored pixels.
        scale: ``pred_scale_factor`` (metric = network output x scale).
        patch_hw: the ERP patch before the resize.
        pad: ``(top, bottom, left, right)`` padding rows / columns.
        notes: how the ground truth was made (``gt``), the ego mask used (``ego_mask``).
    """

    image: np.ndarray
    attn_mask: Optional[np.ndarray]
    lat_range: Tuple[float, float]
    long_range: Tuple[float, float]
    gt: np.ndarray
    mask: np.ndarray
    scale: float
    patch_hw: Tuple[int, int]
    pad: Tuple[int, int, int, int]
    notes: Dict[str, Any] = dataclasses.field(default_factory=dict)


# ------------------------------------------------------------------ geometry
def patch_size(ts: PaperTestSet, camera: CameraModel) -> Tuple[int, int]:
    """``(patch_h, patch_w)`` of the test set's ERP window for ``camera`` (not used for ``"full"``)."""
    cano_h = int(ts.cano_size[0])
    fh, fw = ts.fwd_size
    if ts.patch == "half":
        w = int(cano_h)
    elif ts.patch == "fov":
        if ts.fov is not None:
            fov = float(ts.fov)
        else:  # 2 atan(W / 2 / fx) in float32, as the loader computes it from a float32 tensor
            fx = np.float32(camera.params["fx"])
            fov = float(np.float32(2) * np.arctan(np.float32(np.float32(camera.width / 2) / fx)))
        w = int(cano_h * (fov + ts.fov_margin) / np.pi)
    else:
        raise ValueError(f"{ts.name}: patch kind {ts.patch!r} has no window size")
    return int(w * fh / fw), w


def _project(camera: CameraModel, X: Any, Y: Any, Z: Any, cx_offset: float) -> Tuple[Any, Any]:
    """The authors' projection of rays ``(X, Y, Z)`` (float32 tensors) to their pixel coordinates."""
    import torch

    p = camera.params
    fx, fy = float(p["fx"]), float(p["fy"])
    cx, cy = float(p["cx"]) + cx_offset, float(p["cy"]) + cx_offset
    model = camera.model
    if model == "pinhole":
        return fx * (X / Z) + cx, fy * (Y / Z) + cy
    if model == "kannala_brandt":
        # the loader takes the root and the angle with NumPy's float32 functions, the rest with Torch
        r = torch.from_numpy(np.sqrt((X * X + Y * Y).numpy()))
        t = torch.from_numpy(np.arccos(Z.numpy()))
        td = t * (1 + p["k1"] * t * t + p["k2"] * t ** 4 + p["k3"] * t ** 6 + p["k4"] * t ** 8)
        return fx * (td * X / r) + cx, fy * (td * Y / r) + cy
    if model == "mei":
        xi = float(p["xi"])
        pu, pv = X / (Z + xi), Y / (Z + xi)
        r2 = pu * pu + pv * pv
        g = 1 + p["k1"] * r2 + p["k2"] * r2 * r2
        pu, pv = pu * g, pv * g
        # both tangential terms are summed before they are added; v then uses the updated u
        pu = pu + (2 * p["p1"] * pu * pv + p["p2"] * (r2 + 2 * pu * pu))
        pv = pv + (p["p1"] * (r2 + 2 * pv * pv) + 2 * p["p2"] * pu * pv)
        return fx * pu + cx, fy * pv + cy
    raise ValueError(f"the dac protocol reproduces the authors' pinhole, Kannala-Brandt and Mei projections; a "
                     f"{model!r} camera has none (use --protocol camgeo)")


@functools.lru_cache(maxsize=4)
def dac_sampling_grid(camera: CameraModel, patch_hw: Tuple[int, int], erp_height: int, cx_offset: float = 0.0
                      ) -> Tuple[Any, Any, np.ndarray, np.ndarray]:
    """The authors' ``grid_sample`` grid of an ERP window centred at (0, 0) for ``camera``.

    Cached (a test set has one or two cameras); the returned arrays are shared, not to be modified.

    Returns:
        ``(grid (1, h, w, 2) float32 tensor, active (h, w) bool tensor, lat (h,), lon (w,))``.
    """
    import torch

    h, w = (int(v) for v in patch_hw)
    hfov = h / erp_height * math.pi
    wfov = w / (2 * erp_height) * 2 * math.pi
    lat = torch.linspace(-hfov / 2, hfov / 2, h)
    lon = torch.linspace(-wfov / 2, wfov / 2, w)
    la, lo = (t.contiguous() for t in torch.meshgrid(lat, lon, indexing="ij"))
    # the ray of (lat, lon) in a camera looking at latitude 0, longitude 0
    Z = torch.cos(la) * torch.cos(lo)
    X = torch.cos(la) * torch.sin(lo)
    Y = torch.sin(la)
    u, v = _project(camera, X, Y, Z, cx_offset)
    W, H = camera.width, camera.height
    gx = (u - W / 2) / (W / 2)
    gy = (v - H / 2) / (H / 2)
    active = (gx > -1) & (gx < 1) & (gy > -1) & (gy < 1)
    return torch.stack([gx, gy], -1)[None].float(), active, lat.numpy(), lon.numpy()


def _warp(arr: np.ndarray, grid: Any, active: Any, mode: str) -> np.ndarray:
    """``grid_sample`` of an ``(H, W[, C])`` float32 array, zero outside ``active``."""
    import torch
    import torch.nn.functional as F

    t = torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float32))
    t = t[None, None] if t.ndim == 2 else t.permute(2, 0, 1)[None]
    out = F.grid_sample(t, grid, mode=mode, padding_mode="border", align_corners=True) * active.float()
    out = out[0]
    return (out[0] if arr.ndim == 2 else out.permute(1, 2, 0)).numpy()


def _fit(image: np.ndarray, depth: np.ndarray, masks: List[np.ndarray], out_hw: Tuple[int, int],
         canonical_hw: Tuple[float, float], to_canonical: float, pad_rgb: Tuple[float, float, float]
         ) -> Tuple[np.ndarray, np.ndarray, List[np.ndarray], Tuple[int, int, int, int], float]:
    """The authors' ``resize_for_input``: scale into ``out_hw`` (no crop), pad; returns the scale too."""
    import cv2

    h, w = image.shape[:2]
    s = min(out_hw[0] / canonical_hw[0], out_hw[1] / canonical_hw[1])
    ratio = to_canonical * s
    nh, nw = int(ratio * h), int(ratio * w)
    ph, pw = max(out_hw[0] - nh, 0), max(out_hw[1] - nw, 0)
    top, left = int(ph / 2), int(pw / 2)
    pad = (top, ph - top, left, pw - left)

    def fit(a: np.ndarray, interpolation: int, value: Any) -> np.ndarray:
        a = cv2.resize(a, (nw, nh), interpolation=interpolation)
        return cv2.copyMakeBorder(a, pad[0], pad[1], pad[2], pad[3], cv2.BORDER_CONSTANT, value=value)

    image = fit(image, cv2.INTER_LINEAR, list(pad_rgb))
    depth = fit(depth, cv2.INTER_NEAREST, 0)
    return image, depth, [fit(m, cv2.INTER_NEAREST, 0) for m in masks], pad, float(s)


def _window(a: np.ndarray, out_hw: Tuple[int, int], anchor: str) -> np.ndarray:
    """``preprocess_crop``: the ``out_hw`` window at the top left or bottom centre (a no-op at that size)."""
    h, w = a.shape[:2]
    if anchor == "bottom_center":
        r0, c0 = int(h - out_hw[0]), int((w - out_hw[1]) / 2)
    else:
        r0, c0 = 0, 0
    return a[r0:r0 + out_hw[0], c0:c0 + out_hw[1]]


def _z_to_range_fx(z: np.ndarray, camera: CameraModel) -> np.ndarray:
    """The loaders' pinhole conversion ``z |(u - cx, v - cy, fx)| / fx`` (``fx`` for both axes)."""
    p = camera.params
    u, v = np.meshgrid(np.arange(z.shape[1]), np.arange(z.shape[0]))
    fx, cx, cy = float(np.float32(p["fx"])), float(np.float32(p["cx"])), float(np.float32(p["cy"]))
    return (z * np.sqrt((u - cx) ** 2 + (v - cy) ** 2 + fx ** 2) / fx).astype(np.float32)


def _kb_grid_range(sample: Any, z: np.ndarray) -> Tuple[np.ndarray, str]:
    """ScanNet++: z over the ``z`` of the scene's ``grid_fisheye.npy`` (cubic to full size), else exact rays."""
    import cv2

    dslr = Path(str(sample.meta.get("image_path", ""))).parent.parent
    grid_path = dslr / "grid_fisheye.npy"
    if grid_path.is_file():
        grid = np.load(grid_path, allow_pickle=False)
        if grid.ndim != 3 or grid.shape[2] < 3:
            raise ValueError(f"{grid_path}: expected an (H/2, W/2, 4) ray table, got shape {grid.shape}")
        gz = cv2.resize(np.ascontiguousarray(grid[:, :, 2]), (z.shape[1], z.shape[0]), interpolation=cv2.INTER_CUBIC)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (z / gz).astype(np.float32), f"z / ray z of {grid_path}"
    r = sample.to_range()
    return np.where(r.valid, r.depth, np.float32(0)).astype(np.float32), "z / exact Kannala-Brandt ray z " \
        "(grid_fisheye.npy not found)"


def _ground_truth(sample: Any, ts: PaperTestSet) -> Tuple[np.ndarray, str]:
    z = np.where(sample.valid, sample.depth, np.float32(0)).astype(np.float32)
    if ts.gt == "pinhole_fx" and sample.depth_kind == "z":
        if sample.camera.model != "pinhole":
            raise ValueError(f"{ts.name}: expected a pinhole camera, got {sample.camera.model!r}")
        return _z_to_range_fx(z, sample.camera), "z |(u - cx, v - cy, fx)| / fx"
    if ts.gt == "kb_grid" and sample.depth_kind == "z":
        return _kb_grid_range(sample, z)
    if sample.depth_kind != "range":
        r = sample.to_range()
        return np.where(r.valid, r.depth, np.float32(0)).astype(np.float32), "z / exact ray z"
    return z, "range as stored"


def _crop(h: int, w: int, name: Optional[str]) -> Optional[np.ndarray]:
    """The evaluation crop of the network input; NYU's ``[45:471, 41:601]`` as fractions when not 480 x 640."""
    from ..data.testsets import crop_mask

    if not name:
        return None
    if name == "eigen_nyu" and (h, w) != (480, 640):
        m = np.zeros((h, w), dtype=bool)
        m[int(45 / 480 * h):int(471 / 480 * h), int(41 / 640 * w):int(601 / 640 * w)] = True
        return m
    return crop_mask(h, w, name)


def _quantize(image_float: np.ndarray) -> np.ndarray:
    return (image_float * 255.0).astype(np.uint8)


def paper_input(sample: Any, ts: PaperTestSet, *, crop: Any = "default", ego_mask: Optional[np.ndarray] = None
                ) -> PaperInput:
    """The network input and the scored pixels of one view, as the authors' test loader builds them.

    Args:
        sample: a :class:`~dac_models.data.Sample` of the test set (our adapters).
        ts: its :class:`PaperTestSet`.
        crop: the evaluation crop on the network input; ``"default"``: the test set's
            (NYU Eigen, KITTI Garg), or ``"eigen_nyu"``, ``"garg"``, ``"eigen"``, ``None``.
        ego_mask: ``(H, W)`` bool mask of the *image* pixels to exclude (KITTI-360's ego
            vehicle); warped like the depth, removed from the scored pixels and the attention mask.

    Returns:
        :class:`PaperInput`.
    """
    gt_img, gt_note = _ground_truth(sample, ts)
    cap = float(sample.depth_cap)
    rgb = np.asarray(sample.image)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"{ts.name}: expected an (H, W, 3) uint8 image, got {rgb.dtype} {rgb.shape}")
    keep = None if ego_mask is None else (~np.asarray(ego_mask, dtype=bool)).astype(np.float32)
    if keep is not None and keep.shape != gt_img.shape:
        raise ValueError(f"ego mask has shape {keep.shape}, the image is {gt_img.shape}")
    cano_h = int(ts.cano_size[0])
    masks: List[np.ndarray] = []  # [active, keep] where present
    if ts.patch == "full":
        if sample.camera.model != "equirectangular" or rgb.shape[1] != 2 * rgb.shape[0]:
            raise ValueError(f"{ts.name}: expected a full 2:1 equirectangular image, got {sample.camera.model!r} "
                             f"{rgb.shape[1]}x{rgb.shape[0]}")
        patch_hw: Tuple[int, int] = (rgb.shape[0], rgb.shape[1])
        image, depth = rgb, gt_img
        lat_r = (float(np.float32(-math.pi / 2)), float(np.float32(math.pi / 2)))
        lon_r = (float(np.float32(-math.pi)), float(np.float32(math.pi)))
        if keep is not None:
            masks = [keep]
    else:
        patch_hw = patch_size(ts, sample.camera)
        grid, act, lat, lon = dac_sampling_grid(sample.camera, patch_hw, cano_h, ts.cx_offset)
        image = _warp(rgb.astype(np.float32) / 255.0, grid, act, "bilinear")
        depth = _warp(gt_img, grid, act, "nearest")
        masks = [act.numpy().astype(np.float32)] + ([] if keep is None else [_warp(keep, grid, act, "nearest")])
        lat_r, lon_r = (float(lat.min()), float(lat.max())), (float(lon.min()), float(lon.max()))
        if ts.quantize == "before":
            image = _quantize(image)
    if ts.resize_from == "cano":
        canonical, to_cano = ts.cano_size, cano_h / patch_hw[0]
    else:
        canonical, to_cano = patch_hw, 1.0
    image, depth, masks, pad, scale = _fit(image, depth, masks, ts.fwd_size, canonical, to_cano, ts.pad_rgb)
    if ts.quantize == "after":
        image = _quantize(image)
    masks = [_window(m, ts.fwd_size, ts.crop_anchor) > 0 for m in masks]
    act_f = masks[0] if ts.patch != "full" else None
    keep_f = masks[-1] if keep is not None else None
    image = _window(image, ts.fwd_size, ts.crop_anchor)
    depth = _window(depth, ts.fwd_size, ts.crop_anchor).astype(np.float32)
    with np.errstate(invalid="ignore"):
        mask = (depth > 0.01) & (depth < cap)
    crop_name = ts.crop if crop == "default" else crop
    cm = _crop(depth.shape[0], depth.shape[1], crop_name)
    if cm is not None:
        mask &= cm
    attn = act_f if ts.attn_mask else None
    if keep_f is not None:
        mask &= keep_f
        attn = keep_f if attn is None else attn & keep_f
    notes = {"gt": gt_note, "crop": crop_name or None, "ego_mask": keep is not None}
    return PaperInput(np.ascontiguousarray(image), attn, lat_r, lon_r, depth, mask, scale,
                      (int(patch_hw[0]), int(patch_hw[1])), pad, notes)
