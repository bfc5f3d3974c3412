"""The test-resolution rule and the per-camera inference plan.

An :class:`InferencePlan` holds everything about one ``(camera, pitch, roll, mask, device)``
that does not change from frame to frame: the forward patch and its metric factor, the
forward sampling map (image -> patch), the back-projection map (image pixel -> patch
coordinates), the patch's validity, support, longitude/latitude and the image's rays and
range -> z factors.  Building it costs a few full-image unprojections; using it costs a
couple of remaps per frame.  :class:`PlanCache` is the small LRU the predictor keeps them in.

Sampling.  On the CPU (``sampler="cv2"``) both warps are ``cv2.remap`` calls with
fixed-point maps (:class:`camgeo.Warper`; OpenCV quantises the bilinear weights to 1/32
pixel); on a GPU -- or with ``sampler="torch"`` -- they are ``grid_sample`` calls with grids
cached on the device (exact float weights).  The maps themselves are camgeo's exact maps.
"""

from __future__ import annotations

import hashlib
import math
from typing import TYPE_CHECKING, Any, Optional, Tuple

import numpy as np

from camgeo._cache import LRUCache

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel
    from camgeo.cameras.equirectangular import Equirectangular

__all__ = ["forward_ratio", "InferencePlan", "PlanCache", "SAMPLERS"]

SAMPLERS = ("auto", "cv2", "torch")


def forward_ratio(canonical_hw: Tuple[int, int], train_hw: Tuple[int, int], rule: Any = "train",
                  image_hw: Optional[Tuple[int, int]] = None) -> float:
    """The test-resolution factor ``r``: forward ERP height / canonical ERP height.

    Args:
        canonical_hw: ``(h, w)`` of the patch at the canonical ERP height.
        train_hw: the training patch size (``config.patch_size``).
        rule: ``"train"`` (default) -- ``r = min(1, min(train_hw) / min(canonical_hw))``: the
            patch's shorter side becomes the training patch's shorter side, never upsampled;
            ``"area"`` -- ``r = min(1, sqrt(area_train / area_patch))``; ``"canonical"`` -- ``r = 1``;
            ``"paper"`` -- the paper's test-resolution rule on the input image
            (:func:`dac_models.resolution.paper_forward_ratio`; needs ``image_hw``);
            a number in ``(0, 1]`` -- that ratio.
        image_hw: ``(H, W)`` of the input image (the ``"paper"`` rule only).

    Returns:
        ``r`` in ``(0, 1]``.

    Example:
        >>> round(forward_ratio((933, 1400), (500, 700)), 4)   # ScanNet++ -> 500 x 750
        0.5359
        >>> forward_ratio((474, 632), (500, 700))                # NYU: kept at canonical size
        1.0
    """
    hc, wc = (int(v) for v in canonical_hw)
    ht, wt = (int(v) for v in train_hw)
    if min(hc, wc, ht, wt) <= 0:
        raise ValueError(f"sizes must be positive, got canonical {canonical_hw}, train {train_hw}")
    if isinstance(rule, str):
        if rule == "train":
            return min(1.0, min(ht, wt) / min(hc, wc))
        if rule == "area":
            return min(1.0, math.sqrt((ht * wt) / (hc * wc)))
        if rule == "canonical":
            return 1.0
        if rule == "paper":
            from ..resolution import paper_forward_ratio

            return paper_forward_ratio((hc, wc), image_hw if image_hw is not None else (hc, wc), (ht, wt))
        raise ValueError(f"resolution must be 'train', 'area', 'canonical', 'paper' or a ratio in (0, 1], "
                         f"got {rule!r}")
    if isinstance(rule, bool) or not isinstance(rule, (int, float)):
        raise TypeError(f"resolution must be a rule name or a number, got {rule!r}")
    r = float(rule)
    if not (0 < r <= 1):
        raise ValueError(f"resolution ratio must lie in (0, 1] (the model is never run above its canonical "
                         f"resolution), got {rule!r}")
    return r


def mask_digest(mask: Optional[np.ndarray]) -> Optional[str]:
    """A short content hash of a boolean mask (``None`` for no mask): part of a plan's cache key."""
    if mask is None:
        return None
    m = np.ascontiguousarray(mask, dtype=bool)
    h = hashlib.blake2b(np.packbits(m).tobytes(), digest_size=12)
    h.update(repr(m.shape).encode())
    return h.hexdigest()


def resolve_sampler(sampler: str, device: Any) -> str:
    """``"auto"`` -> ``"cv2"`` on the CPU when OpenCV is importable, else ``"torch"``."""
    if sampler not in SAMPLERS:
        raise ValueError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
    if sampler != "auto":
        if sampler == "cv2" and str(device).split(":")[0] != "cpu":
            raise ValueError(f"sampler 'cv2' runs on the CPU only, but the device is {device}")
        return sampler
    if str(device).split(":")[0] != "cpu":
        return "torch"
    try:
        import cv2  # noqa: F401
    except ImportError:  # pragma: no cover - opencv is a dependency
        return "torch"
    return "cv2"


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class InferencePlan:
    """Where and at which resolution the network sees one camera, with every map cached.

    Build one with :meth:`create` (or :meth:`DepthAnyCamera.plan <dac_models.infer.DepthAnyCamera.plan>`,
    which caches them); the arrays are read-only and shared by every prediction that uses it.

    Attributes:
        camera: the input camera.
        patch: the forward ERP patch (an :class:`camgeo.Equirectangular` camera).
        canonical_hw: ``(h, w)`` of the covering patch at the canonical ERP height.
        canonical_height: the model's canonical ERP height ``H_c``.
        forward_height: the forward ERP height ``H_f`` (``patch.fy * pi``).
        scale: the metric factor ``H_f / H_c``.
        view: the camera's :class:`camgeo.ErpView` (its pitch and roll; no augmentation).
        pitch: camera pitch (radians), ``view.pitch``.
        roll: camera roll (radians), ``view.roll``.
        R_erp_from_cam: ``R_x(pitch) @ R_z(roll)``, the warps' rotation.
        device: the Torch device of the network inputs.
        sampler: ``"cv2"`` (``cv2.remap`` on CPU NumPy arrays) or ``"torch"`` (``grid_sample``).
        resample: back-mapping, ``"bilinear"`` (valid-only bilinear) or ``"nearest"``.
        mask: the read-only boolean image mask folded into every map, or ``None``.
        forward: :class:`camgeo.Warper` image -> patch (its fixed-point maps / device grids).
        back: :class:`camgeo.Warper` patch -> image; ``back.map_uv`` is the back-projection map
            (patch coordinates of every image pixel).
        erp_valid: ``(h, w)`` bool: patch pixels that show image content.
        erp_support: ``(h, w)`` bool: ``erp_valid`` grown by one pixel (what is mapped back).
        erp_valid_t: ``erp_valid`` as a tensor on ``device``.
        erp_support_t: ``erp_support`` as a tensor on ``device``.
        lonlat: ``(2, h, w)`` float32 tensor of the patch's longitude / latitude on ``device``.
        rays: ``(H, W, 3)`` float32 unit rays of the camera (zeros where invalid).
        valid: ``(H, W)`` bool: pixels that receive a depth when the network's output is positive
            on the whole support (ray valid, inside ``mask``, nearest patch pixel in the support).
        z_valid: ``valid & (ray_z > 0)``.
        z_factor: ``(H, W)`` float32 ``range -> z`` factor (``ray_z`` where ``z_valid``, else 0).
    """

    def __init__(self, camera: CameraModel, patch: Equirectangular, canonical_hw: Tuple[int, int], canonical_height: int,
                 pitch: float = 0.0, roll: float = 0.0, *, mask: Optional[np.ndarray] = None,
                 device: Any = "cpu", sampler: str = "auto", resample: str = "bilinear",
                 view: Optional[Any] = None) -> None:
        import torch
        import torch.nn.functional as F

        import camgeo
        from camgeo.warping.view import ErpView

        if resample not in ("bilinear", "nearest"):
            raise ValueError(f"resample must be 'bilinear' or 'nearest', got {resample!r}")
        self.camera, self.patch = camera, patch
        self.canonical_hw = (int(canonical_hw[0]), int(canonical_hw[1]))
        self.canonical_height = int(canonical_height)
        self.forward_height = int(round(patch.fy * math.pi))
        self.scale = self.forward_height / self.canonical_height
        self.view = view if view is not None else ErpView.from_angles(pitch=pitch, roll=roll)
        self.pitch, self.roll = self.view.pitch, self.view.roll
        self.device = torch.device(device)
        self.sampler = resolve_sampler(sampler, self.device)
        self.resample = resample
        self.mask = None if mask is None else _read_only(np.array(mask, dtype=bool))
        self.R_erp_from_cam = _read_only(np.array(self.view.rotation))
        R = self.R_erp_from_cam
        self.forward = camgeo.Warper(camera, patch, R=R, interpolation="bilinear", src_mask=self.mask)
        self.erp_valid = _read_only(np.array(self.forward.valid, dtype=bool))
        support = F.max_pool2d(torch.from_numpy(self.forward.valid)[None, None].float(), 3, stride=1, padding=1)
        self.erp_support = _read_only(support[0, 0].numpy() > 0)
        like = torch.zeros((), dtype=torch.float32, device=self.device)
        self.lonlat = torch.stack(patch.lonlat_grid(like)).float()
        self.erp_valid_t = torch.from_numpy(self.erp_valid.copy()).to(self.device)
        self.erp_support_t = torch.from_numpy(self.erp_support.copy()).to(self.device)
        # image side: rays, the back-projection map, its nearest patch pixel, the fixed weights
        rays, ray_ok = camera.rays()
        self.rays = _read_only(np.asarray(rays, dtype=np.float32))
        self.back = camgeo.Warper(patch, camera, R=R.T, interpolation="bilinear")
        uv = self.back.map_uv
        iu = np.clip(np.rint(uv[..., 0]), 0, patch.width - 1).astype(np.int64)
        iv = np.clip(np.rint(uv[..., 1]), 0, patch.height - 1).astype(np.int64)
        self._nearest = iv * patch.width + iu  # flat index of every image pixel's nearest patch pixel
        base = self.back.valid & np.asarray(ray_ok, dtype=bool)
        if self.mask is not None:
            base &= self.mask
        self._base_valid = base
        self._den = self._back_sample(self.erp_support.astype(np.float32))
        self.valid = _read_only(self._valid_for(self.erp_support, self._den))
        self.z_valid = _read_only(self.valid & (self.rays[..., 2] > 0))
        self.z_factor = _read_only(np.where(self.z_valid, self.rays[..., 2], np.float32(0)).astype(np.float32))

    # ---------------------------------------------------------------- building
    @classmethod
    def create(cls, camera: CameraModel, *, erp_height: int, patch_size: Tuple[int, int], resolution: Any = "train",
               pitch: float = 0.0, roll: float = 0.0, min_patch: int = 8, mask: Optional[np.ndarray] = None,
               device: Any = "cpu", sampler: str = "auto", resample: str = "bilinear",
               view: Optional[Any] = None) -> InferencePlan:
        """The plan of ``camera`` for a model of canonical ERP height ``erp_height`` trained on ``patch_size``.

        Args:
            camera: a ``camgeo`` camera.
            erp_height: the model's canonical ERP height ``H_c``.
            patch_size: the model's training patch ``(h, w)``.
            resolution: test-resolution rule, see :func:`forward_ratio`.
            pitch: camera pitch up (radians).
            roll: camera roll (radians).
            min_patch: smallest allowed side of the forward patch.
            mask: optional boolean ``(H, W)`` mask of usable image pixels.
            device: Torch device of the network inputs.
            sampler: ``"auto"``, ``"cv2"`` or ``"torch"`` (see the module notes).
            resample: ``"bilinear"`` or ``"nearest"`` back-mapping.
            view: the camera's pose as a :class:`camgeo.ErpView` instead of ``pitch`` / ``roll``.

        Raises:
            ValueError: the camera has no valid pixel, its FoV is too narrow for the model, or the
                mask does not have the camera's size.
        """
        from camgeo.erp import patch_window
        from camgeo.warping.view import ErpView

        view = ErpView.of(view, pitch=pitch, roll=roll)
        hc_erp = int(erp_height)
        try:  # the camera's extent is unprojected once, for both patches
            window = patch_window(camera, view=view)
            canon = window.patch(hc_erp)
        except ValueError as exc:
            raise ValueError(f"cannot build an ERP patch for {camera!r}: {exc}") from exc
        r = forward_ratio((canon.height, canon.width), patch_size, resolution, image_hw=(camera.height, camera.width))
        hf_erp = max(1, int(round(r * hc_erp)))
        patch = window.patch(hf_erp)
        if min(patch.height, patch.width) < min_patch:
            raise ValueError(
                f"the camera's field of view is too narrow for this model: it covers only {canon.height}x"
                f"{canon.width} px of the model's canonical ERP (height {hc_erp}, "
                f"{math.degrees(math.pi / hc_erp):.3g} deg/px), but the network needs at least "
                f"{min_patch} px per side; running it would need upsampling beyond the resolution it was "
                "trained for"
            )
        if mask is not None and tuple(np.shape(mask)) != (camera.height, camera.width):
            raise ValueError(f"mask has shape {tuple(np.shape(mask))} but the camera is "
                             f"{camera.height}x{camera.width} (HxW)")
        return cls(camera, patch, (canon.height, canon.width), hc_erp, mask=mask, device=device, sampler=sampler,
                   resample=resample, view=view)

    def erp_masks(self, like: Any) -> Tuple[Any, Any]:
        """``(erp_valid, erp_support)`` as ``like`` holds arrays: NumPy for a NumPy array, the plan's
        device tensors for a tensor (both kept once, built with the plan)."""
        if isinstance(like, np.ndarray):
            return self.erp_valid, self.erp_support
        return self.erp_valid_t, self.erp_support_t

    # ---------------------------------------------------------------- sampling
    def _back_sample(self, erp: Any) -> Any:
        """``erp`` (h, w) float32 sampled at every image pixel (0 where the map is invalid)."""
        if self.sampler == "cv2":
            return self.back(np.ascontiguousarray(erp, dtype=np.float32))[0]
        import torch

        t = erp if isinstance(erp, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(erp))
        return self.back(t.to(self.device, torch.float32)[None])[0][0]

    def _valid_for(self, support: np.ndarray, den: Any) -> np.ndarray:
        """The validity rule of :func:`camgeo.warp_depth`: the nearest patch pixel is in ``support``."""
        ok = self._base_valid & support.reshape(-1)[self._nearest]
        if self.resample == "bilinear":
            d = den.detach().cpu().numpy() if not isinstance(den, np.ndarray) else den
            ok &= d > 0
        return ok

    def warp_image(self, image: Any) -> Any:
        """The image in the forward patch, ``(3, h, w)`` float32 in [0, 1], 0 outside :attr:`erp_valid`.

        Args:
            image: float32 ``(H, W, 3)`` NumPy in ``[0, 1]`` (:func:`~dac_models.infer.images.image_array`).

        Returns:
            A NumPy array (``sampler="cv2"``) or a tensor on :attr:`device` (``sampler="torch"``).
        """
        if self.sampler == "cv2":
            if not isinstance(image, np.ndarray):
                raise TypeError(f"image must be a NumPy (H, W, 3) float32 array, got {type(image).__name__}")
            return np.ascontiguousarray(self.forward(image)[0].transpose(2, 0, 1))
        import torch

        t = image if isinstance(image, torch.Tensor) else torch.from_numpy(np.asarray(image)).permute(2, 0, 1)
        return self.forward(t.to(self.device, torch.float32))[0]

    def to_image(self, erp_range: Any, support: Any = None) -> Tuple[np.ndarray, np.ndarray]:
        """Map metric patch range back into the image: ``(range (H, W) float32, valid (H, W) bool)``.

        Args:
            erp_range: ``(h, w)`` metric range, 0 outside ``support`` (NumPy for ``sampler="cv2"``,
                a tensor on :attr:`device` for ``"torch"``).
            support: ``(h, w)`` bool, the patch pixels to map back (the plan's :attr:`erp_support`
                where the network's output is finite and positive); ``None`` means
                :attr:`erp_support` itself.  Only then are the cached weights and validity used.

        Returns:
            NumPy range (0 where invalid) and validity (a fresh array).
        """
        torch_in = not isinstance(erp_range, np.ndarray)
        if torch_in != (self.sampler == "torch"):
            want = "tensors" if self.sampler == "torch" else "NumPy arrays"
            raise TypeError(f"erp_range: a {self.sampler!r} plan maps {want} back, got {type(erp_range).__name__}")
        sup = None
        if support is not None and support is not self.erp_support and support is not self.erp_support_t:
            sup = support.detach().cpu().numpy() if torch_in else np.asarray(support, dtype=bool)
            if np.array_equal(sup, self.erp_support):
                sup = None
        if self.resample == "nearest":
            valid = self.valid if sup is None else self._valid_for(sup, None)
            e = erp_range.detach().cpu().numpy() if torch_in else erp_range
            rng = np.where(valid, e.reshape(-1)[self._nearest], np.float32(0)).astype(np.float32)
            return rng, valid.copy()
        if sup is None:
            den, valid = self._den, self.valid
        else:
            den = self._back_sample(sup.astype(np.float32))
            valid = self._valid_for(sup, den)
        num = self._back_sample(erp_range)
        if torch_in:
            import torch

            vt = torch.from_numpy(np.array(valid)).to(num.device)
            safe = torch.where(vt, den, torch.ones_like(den))
            return torch.where(vt, num / safe, torch.zeros_like(num)).cpu().numpy().astype(np.float32), valid.copy()
        rng = np.zeros(valid.shape, np.float32)
        np.divide(num, den, out=rng, where=valid)
        return rng, valid.copy()

    @property
    def nbytes(self) -> int:
        """Approximate bytes held: the arrays here plus each warper's maps (counted as three times its ``map_uv``)."""
        arrays = [self.rays, self.valid, self.z_valid, self.z_factor, self._nearest, self._base_valid,
                  self.erp_valid, self.erp_support, self.forward.valid, self.back.valid]
        n = sum(int(a.nbytes) for a in arrays) + 3 * (self.forward.map_uv.nbytes + self.back.map_uv.nbytes)
        den = self._den
        n += int(den.nbytes) if isinstance(den, np.ndarray) else int(den.numel() * den.element_size())
        return n

    def __repr__(self) -> str:
        return (f"InferencePlan({self.camera.model} {self.camera.width}x{self.camera.height} -> patch "
                f"{self.patch.height}x{self.patch.width}, pitch={self.pitch:.4g}, roll={self.roll:.4g}, "
                f"scale={self.scale:.4g}, device={str(self.device)!r}, sampler={self.sampler!r})")


class PlanCache(LRUCache):
    """The predictor's bounded least-recently-used cache of plans: camgeo's one :class:`~camgeo._cache.LRUCache`.

    Args:
        maxsize: most plans kept (``0`` disables caching: every lookup builds).

    Attributes:
        hits: lookups answered from the cache.
        builds: plans built (misses).
    """

    def __init__(self, maxsize: int = 4) -> None:
        if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 0:
            raise ValueError(f"plan_cache_size must be a non-negative integer, got {maxsize!r}")
        super().__init__(maxsize)
