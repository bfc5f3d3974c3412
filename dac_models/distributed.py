"""Process-group helpers for ``torchrun``: training, and inputs sharded across processes.

``torchrun --nproc_per_node N -m dac_models.train --config CONFIG`` (or ``-m dac_models
predict ...``) sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR`` and
``MASTER_PORT``; :func:`init_distributed` reads them and starts a ``gloo`` (CPU) or ``nccl``
(CUDA) process group.  Without those variables everything runs as a single process.

Sharding inputs (prediction, evaluation): item ``i`` belongs to rank ``i % world_size``
(:func:`shard_indices`, :func:`owns`); each rank works on its own items and
:func:`gather_to_main` / :func:`merge_shards` put the results back in input order on rank 0,
so a sharded run computes exactly what one process computes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Iterable, List, Optional, Sequence, Tuple

__all__ = ["DistInfo", "init_distributed", "cleanup", "is_main_process", "barrier", "all_reduce_mean", "unwrap",
           "current", "shard_indices", "owns", "gather_to_main", "gather_all", "merge_shards", "all_ranks"]


@dataclass(frozen=True)
class DistInfo:
    """Where this process stands.

    Attributes:
        rank: global rank.
        world_size: number of processes.
        local_rank: rank on this node (selects the CUDA device).
        backend: ``"gloo"``, ``"nccl"`` or ``None`` (single process).
    """

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    backend: Optional[str] = None

    @property
    def distributed(self) -> bool:
        """Whether a process group is in use."""
        return self.backend is not None

    @property
    def is_main(self) -> bool:
        """Rank 0 (writes checkpoints and logs)."""
        return self.rank == 0


def init_distributed(device_type: str = "cpu", backend: Optional[str] = None) -> DistInfo:
    """Start the process group described by the torchrun environment variables.

    Args:
        device_type: ``"cpu"`` (default backend gloo) or ``"cuda"`` (nccl).
        backend: explicit backend name.

    Returns:
        :class:`DistInfo`; ``backend=None`` when ``WORLD_SIZE`` is unset or 1.
    """
    import torch.distributed as dist

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", str(rank)))
    backend = backend or ("nccl" if device_type == "cuda" else "gloo")
    if not dist.is_initialized():
        if device_type == "cuda":
            import torch

            torch.cuda.set_device(local)
        dist.init_process_group(backend=backend, rank=rank, world_size=world)
    return DistInfo(rank=rank, world_size=world, local_rank=local, backend=backend)


def cleanup() -> None:
    """Destroy the process group if one is running."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def is_main_process() -> bool:
    """True unless this is a non-zero rank of a running process group."""
    import torch.distributed as dist

    return not (dist.is_available() and dist.is_initialized()) or dist.get_rank() == 0


def barrier() -> None:
    """``dist.barrier()`` when distributed, else nothing."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.barrier()


def all_reduce_mean(value: Any) -> Any:
    """Mean of a tensor over all ranks (the tensor itself when not distributed)."""
    import torch.distributed as dist

    if not (dist.is_available() and dist.is_initialized()):
        return value
    v = value.detach().clone()
    dist.all_reduce(v)
    return v / dist.get_world_size()


def unwrap(model: Any) -> Any:
    """The module inside a ``DistributedDataParallel`` wrapper (or the model)."""
    return getattr(model, "module", model)


# ----------------------------------------------------------------- sharding inputs
def current() -> DistInfo:
    """The running process group as a :class:`DistInfo` (a single process when none runs).

    Never imports Torch: without ``torch.distributed`` loaded no process group can be running.
    """
    import sys

    dist = sys.modules.get("torch.distributed")
    if dist is None or not (dist.is_available() and dist.is_initialized()):
        return DistInfo()
    rank, world = dist.get_rank(), dist.get_world_size()
    return DistInfo(rank=rank, world_size=world, local_rank=int(os.environ.get("LOCAL_RANK", str(rank))),
                    backend=str(dist.get_backend()))


def shard_indices(n: int, info: Optional[DistInfo] = None) -> range:
    """Indices of ``n`` items that this rank handles: ``rank, rank + world, ...``.

    Example:
        >>> list(shard_indices(5, DistInfo(rank=1, world_size=2, backend="gloo")))
        [1, 3]
    """
    info = current() if info is None else info
    return range(info.rank, int(n), info.world_size)


def owns(index: int, info: Optional[DistInfo] = None) -> bool:
    """Whether item ``index`` belongs to this rank (``index % world_size == rank``)."""
    info = current() if info is None else info
    return int(index) % info.world_size == info.rank


def gather_to_main(obj: Any, info: Optional[DistInfo] = None) -> Optional[List[Any]]:
    """Every rank's ``obj`` on rank 0 (a list in rank order), ``None`` on the others.

    A single process gets ``[obj]``.  Objects are pickled (``dist.gather_object``).
    """
    info = current() if info is None else info
    if not info.distributed:
        return [obj]
    import torch.distributed as dist

    out: Optional[List[Any]] = [None] * info.world_size if info.is_main else None
    dist.gather_object(obj, out, dst=0)
    return out


def gather_all(obj: Any, info: Optional[DistInfo] = None) -> List[Any]:
    """Every rank's ``obj`` on every rank (a list in rank order); a single process gets ``[obj]``."""
    info = current() if info is None else info
    if not info.distributed:
        return [obj]
    import torch.distributed as dist

    out: List[Any] = [None] * info.world_size
    dist.all_gather_object(out, obj)
    return out


def merge_shards(parts: Sequence[Iterable[Tuple[int, Any]]]) -> List[Any]:
    """``(index, value)`` pairs from every rank -> the values in index order.

    Example:
        >>> merge_shards([[(0, "a"), (2, "c")], [(1, "b")]])
        ['a', 'b', 'c']
    """
    pairs = sorted((p for part in parts for p in part), key=lambda p: p[0])
    idx = [i for i, _ in pairs]
    if len(set(idx)) != len(idx):
        raise ValueError("merge_shards: an index appears in more than one shard")
    return [v for _, v in pairs]


def all_ranks(flag: bool, info: Optional[DistInfo] = None) -> bool:
    """Whether ``flag`` is true on every rank (a single process: ``flag``)."""
    info = current() if info is None else info
    if not info.distributed:
        return bool(flag)
    import torch
    import torch.distributed as dist

    device = f"cuda:{info.local_rank}" if info.backend == "nccl" else "cpu"
    t = torch.tensor([0 if flag else 1], dtype=torch.int64, device=device)
    dist.all_reduce(t)
    return int(t.item()) == 0
