"""Training data: datasets from config specs, the deterministic sample stream and the step sampler.

Data order is a pure function of ``(seed, step)`` (see :class:`TrainStream` and
:class:`StepBatchSampler`), so a resumed run sees the same data as an uninterrupted one.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np

if TYPE_CHECKING:
    from camgeo import Pinhole

__all__ = ["random_pinholes", "build_dataset", "TrainStream", "StepBatchSampler"]


def random_pinholes(n: int, size: Sequence[int], vfov_deg: Sequence[float] = (45.0, 90.0), seed: int = 0,
                    aspect_jitter: float = 0.0) -> List[Pinhole]:
    """``n`` perspective cameras of ``size = (H, W)`` with vertical FoV drawn from ``vfov_deg``.

    Args:
        n: number of cameras.
        size: image ``(height, width)``.
        vfov_deg: range of the vertical field of view (degrees).
        seed: seed of the draw.
        aspect_jitter: relative jitter of ``fx / fy`` (0: square pixels).

    Returns:
        List of ``camgeo.Pinhole`` (principal point at the image centre).
    """
    import camgeo

    h, w = (int(v) for v in size)
    lo, hi = (float(v) for v in vfov_deg)
    g = np.random.default_rng(np.random.SeedSequence([int(seed), 0x9147]))
    cams = []
    for _ in range(int(n)):
        fov = math.radians(g.uniform(lo, hi))
        fy = (h / 2) / math.tan(fov / 2)
        fx = fy * (1 + g.uniform(-aspect_jitter, aspect_jitter))
        cams.append(camgeo.Pinhole(width=w, height=h, fx=fx, fy=fy, cx=(w - 1) / 2, cy=(h - 1) / 2))
    return cams


def _cameras(spec: Any, seed: int) -> Optional[List[Any]]:
    from camgeo.cameras.base import camera_from_dict

    if spec is None:
        return None
    if isinstance(spec, Mapping) and "random_pinholes" in spec:
        kw = dict(spec["random_pinholes"])
        kw.setdefault("seed", seed)
        return random_pinholes(**kw)
    if isinstance(spec, Mapping):
        spec = [spec]
    return [camera_from_dict(c) for c in spec]


def build_dataset(spec: Mapping[str, Any], seed: int = 0) -> Any:
    """A dataset adapter from a config entry ``{dataset, kwargs, cameras}``.

    ``kwargs`` ending in ``_deg`` are converted to radians without the suffix
    (``max_pitch_deg: 30`` -> ``max_pitch=0.5236``).  ``cameras`` (for the synthetic
    adapter) is a list of camgeo camera dicts or ``{random_pinholes: {n, size, vfov_deg}}``.
    A list of entries is concatenated.
    """
    from dac_models.data import create_dataset

    if isinstance(spec, (list, tuple)):
        return _Concat([build_dataset(s, seed) for s in spec])
    if not isinstance(spec, Mapping) or "dataset" not in spec:
        raise ValueError(f"a data entry must be a mapping with a 'dataset' key, got {spec!r}")
    unknown = set(spec) - {"dataset", "kwargs", "cameras"}
    if unknown:
        raise ValueError(f"data entry: unknown key(s) {sorted(unknown)}; known: dataset, kwargs, cameras")
    kw: Dict[str, Any] = {}
    for k, v in dict(spec.get("kwargs") or {}).items():
        if k.endswith("_deg"):
            kw[k[:-4]] = math.radians(float(v))
        else:
            kw[k] = v
    cams = _cameras(spec.get("cameras"), seed)
    if cams is not None:
        kw["cameras"] = cams
    if spec["dataset"] == "synthetic":
        kw.setdefault("seed", seed)
    return create_dataset(spec["dataset"], **kw)


class _Concat:
    def __init__(self, parts: List[Any]) -> None:
        self.parts = parts
        self.offsets = np.cumsum([0] + [len(p) for p in parts])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, i: int) -> Any:
        k = int(np.searchsorted(self.offsets, i, side="right") - 1)
        return self.parts[k][int(i - self.offsets[k])]


class TrainStream:
    """Map-style dataset over the training *sample counter* ``j`` (not the dataset index).

    ``j`` reads dataset item ``perm_e[j mod N]`` with ``e = j // N`` (a permutation drawn
    from ``(seed, e)``) and transforms it with ``numpy.random.default_rng((seed, j))``.

    Args:
        adapter: ``len()`` and ``[i] -> Sample``.
        transform: ``(sample, rng) -> dict``; ``None`` defers it: items are ``(sample, rng)``
            pairs for a batch transform on the training device (``transform.on_device``).
        seed: base seed.
        shuffle: permute each epoch (else ``j mod N``).
    """

    def __init__(self, adapter: Any, transform: Optional[Callable[..., Any]], seed: int = 0,
                 shuffle: bool = True) -> None:
        self.adapter = adapter
        self.transform = transform
        self.seed = int(seed)
        self.shuffle = bool(shuffle)
        self.n = len(adapter)
        if self.n == 0:
            raise ValueError("the training dataset is empty")
        self._perm: Dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return 2**62

    def dataset_index(self, j: int) -> int:
        """Dataset item read by sample counter ``j``."""
        e, k = divmod(int(j), self.n)
        if not self.shuffle:
            return k
        perm = self._perm.get(e)
        if perm is None:
            if len(self._perm) > 2:
                self._perm.clear()
            perm = self._perm[e] = np.random.default_rng(np.random.SeedSequence([self.seed, 0x5E, e])).permutation(self.n)
        return int(perm[k])

    def __getitem__(self, j: int) -> Any:
        sample = self.adapter[self.dataset_index(j)]
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0xA6, int(j)]))
        if self.transform is None:  # deferred: the trainer transforms the batch on its device
            return sample, rng
        return self.transform(sample, rng)


def collate_deferred(items: Sequence[Tuple[Any, Any]]) -> List[Tuple[Any, Any]]:
    """``collate_fn`` of a deferred :class:`TrainStream`: the ``(sample, rng)`` pairs as a list."""
    return list(items)


class StepBatchSampler:
    """Batch sampler of :class:`TrainStream` counters for steps ``[start, stop)``.

    Step ``t`` uses counters ``t * B + [0, B)`` (``B`` the global batch) split into
    ``world * accum`` micro-batches; rank ``r`` yields micro-batches ``r * accum + a``,
    ``a = 0 .. accum - 1``, in that order.
    """

    def __init__(self, start: int, stop: int, global_batch: int, accum: int = 1, rank: int = 0, world: int = 1):
        if global_batch % (accum * world):
            raise ValueError(f"train.batch_size {global_batch} must be divisible by accum_steps * world_size "
                             f"= {accum * world}")
        self.start, self.stop, self.B, self.accum, self.rank, self.world = start, stop, global_batch, accum, rank, world
        self.micro = global_batch // (accum * world)

    def __len__(self) -> int:
        return max(0, self.stop - self.start) * self.accum

    def __iter__(self) -> Iterator[List[int]]:
        for t in range(self.start, self.stop):
            base = t * self.B
            for a in range(self.accum):
                c = self.rank * self.accum + a
                yield [base + c * self.micro + i for i in range(self.micro)]


class _ValSet:
    def __init__(self, adapter: Any, transform: Callable[..., Any], limit: int) -> None:
        self.adapter, self.transform, self.limit = adapter, transform, min(limit, len(adapter))

    def __len__(self) -> int:
        return self.limit

    def __getitem__(self, i: int) -> Any:
        return self.transform(self.adapter[i], None)


def _worker_init(_: int) -> None:
    import torch

    torch.set_num_threads(1)
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover
        pass
