"""The training loop: :class:`Trainer` (model, optimiser, schedule, EMA, DDP, logs, checkpoints) and :func:`train`."""

from __future__ import annotations

import contextlib
import copy
import csv
import os
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, Iterable, List, Mapping, Sequence, Union, cast

from ..weights.checkpoint import (
    latest_checkpoint,
    load_checkpoint_weights,
    read_train_state,
    write_training_checkpoint,
)
from .config import TrainConfig, load_train_config
from .data import StepBatchSampler, TrainStream, _ValSet, _worker_init, build_dataset, collate_deferred

if TYPE_CHECKING:
    from torch.utils.data import Dataset

__all__ = ["EMA", "Trainer", "train"]


class EMA:
    """Exponential moving average of a model's parameters (buffers are copied).

    Args:
        model: the model to track (its current weights start the average).
        decay: ``shadow = decay * shadow + (1 - decay) * param``.
    """

    def __init__(self, model: Any, decay: float) -> None:
        import torch

        self.decay = float(decay)
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self._torch = torch

    def update(self, model: Any) -> None:
        """Fold the current weights of ``model`` into the average."""
        with self._torch.no_grad():
            for e, p in zip(self.model.parameters(), model.parameters()):
                e.mul_(self.decay).add_(p.detach(), alpha=1 - self.decay)
            for e, b in zip(self.model.buffers(), model.buffers()):
                e.copy_(b)



def _resolve_precision(precision: str, device: Any) -> str:
    """``train.precision`` as run: ``auto`` is bf16 only where the CPU computes it natively (emulated bf16
    trained ~12x slower on the 2-core AVX2 EPYC), fp32 elsewhere -- the predictor's rule."""
    if precision != "auto":
        return precision
    from ..infer.predictor import default_precision

    return default_precision(device)


class Trainer:
    """Builds everything from a config and runs the loop.

    Args:
        config: anything :func:`~dac_models.train.config.load_train_config` accepts (a preset, a
            file, a mapping, a :class:`~dac_models.train.config.TrainConfig`); re-validated.
        callbacks: callables ``cb(trainer, step, logs)`` run after every optimiser step
            (after that step's checkpoint); raising stops training (used to test resume).
        **overrides: dotted config keys, e.g. ``**{"train.steps": 5}``.
    """

    def __init__(self, config: Any = None, callbacks: Iterable[Callable[..., Any]] = (), **overrides: Any) -> None:
        import torch

        #: the typed config; :attr:`config` is its plain dict (``config.yaml``, checkpoints)
        self.cfg: TrainConfig = load_train_config(config, overrides)
        self.config = self.cfg.to_dict()
        cfg = self.cfg
        self.callbacks = list(callbacks)
        t = cfg.train
        if t.threads:
            torch.set_num_threads(int(t.threads))
        dev = t.device
        if dev == "auto":
            dev = "cuda" if torch.cuda.is_available() else "cpu"
        self.device_type = "cuda" if str(dev).startswith("cuda") else "cpu"
        from ..distributed import init_distributed

        self.dist = init_distributed(self.device_type)
        if self.device_type == "cuda":
            self.device = torch.device("cuda", self.dist.local_rank) if dev == "cuda" else torch.device(dev)
        else:
            self.device = torch.device("cpu")
        if t.precision == "fp16" and self.device_type == "cpu":
            raise ValueError("train.precision 'fp16' needs CUDA; use 'bf16' on CPU")
        self.out_dir = Path(str(cfg.log.out_dir).format(name=cfg.name))
        self.step = 0
        self._build()

    # ------------------------------------------------------------- building
    def _build(self) -> None:
        import torch

        from ..data.transforms import build_transform
        from ..factory import create_model
        from ..losses import build_loss

        cfg = self.cfg
        seed = int(cfg.seed)
        torch.manual_seed(seed)
        m = cfg.model
        kw = dict(m.overrides or {})
        if m.pretrained:
            kw["pretrained"] = m.pretrained
        model = create_model(m.name, **kw)
        if m.init_from:
            model.load_state_dict(load_checkpoint_weights(m.init_from), strict=True)
        self.model_config = model.config
        model.to(self.device)
        self.raw_model = model
        self.ema = EMA(model, cfg.train.ema.decay) if cfg.train.ema.enabled else None
        if self.dist.distributed:
            from torch.nn.parallel import DistributedDataParallel as DDP

            if cfg.train.sync_bn:
                if self.device_type == "cuda":
                    model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
                    self.raw_model = model
                else:
                    warnings.warn("train.sync_bn is ignored on CPU (SyncBatchNorm needs CUDA)", stacklevel=2)
            ids = [self.device.index] if self.device_type == "cuda" else None
            self.model: Any = DDP(model, device_ids=ids, broadcast_buffers=True)
        else:
            self.model = model
        mean = torch.tensor(self.model_config.image_mean, device=self.device).view(1, 3, 1, 1)
        std = torch.tensor(self.model_config.image_std, device=self.device).view(1, 3, 1, 1)
        self._mean, self._std = mean, std
        loss_cfg = dict(cfg.loss)
        self.loss_fn = build_loss(loss_cfg.pop("name", "silog"), **loss_cfg)

        # optimiser: backbone and the rest in two groups (official lr_dedicated)
        o = cfg.optim
        enc = [p for n, p in self.raw_model.named_parameters() if n.startswith("pixel_encoder.") and p.requires_grad]
        rest = [p for n, p in self.raw_model.named_parameters() if not n.startswith("pixel_encoder.") and p.requires_grad]
        blr = o.backbone_lr if o.backbone_lr is not None else o.lr
        groups: List[Dict[str, Any]] = [g for g in ({"params": enc, "lr": blr}, {"params": rest, "lr": o.lr}) if g["params"]]
        self.max_lrs = [g["lr"] for g in groups]
        self.optimizer = torch.optim.AdamW(groups, lr=o.lr, betas=(o.betas[0], o.betas[1]), weight_decay=o.weight_decay)
        steps = cfg.train.steps
        self.scheduler: torch.optim.lr_scheduler.LRScheduler
        if o.schedule == "onecycle":
            self.scheduler = torch.optim.lr_scheduler.OneCycleLR(
                self.optimizer, max_lr=self.max_lrs, total_steps=steps, pct_start=o.pct_start,
                div_factor=o.div_factor, final_div_factor=o.final_div_factor,
                cycle_momentum=o.cycle_momentum, base_momentum=o.base_momentum,
                max_momentum=o.max_momentum)
        elif o.schedule == "cosine":
            self.scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(self.optimizer, T_max=steps)
        else:
            self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, lambda _: 1.0)
        #: the precision the run uses (``train.precision``, with ``auto`` resolved)
        self.precision = prec = _resolve_precision(cfg.train.precision, self.device)
        self.amp_dtype = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}[prec]
        self.scaler = torch.amp.GradScaler("cuda", enabled=(prec == "fp16"))

        # data
        tcfg = cfg.transform
        train_tf_cfg = dict(tcfg.train or {})
        self.train_transform = build_transform(tcfg.kind, train_tf_cfg)
        self.val_transform = build_transform(tcfg.kind, {**train_tf_cfg, **dict(tcfg.val or {})}, augment=False)
        d = cfg.data
        self.train_data = build_dataset(d.train, seed)
        self.val_data = None
        if d.val:
            val_spec = d.val
            if isinstance(val_spec, Mapping) and val_spec.get("cameras") is None and isinstance(d.train, Mapping):
                val_spec = {**val_spec, "cameras": d.train.get("cameras")}
            self.val_data = build_dataset(val_spec, seed + 1)
        self.stream = TrainStream(self.train_data, None if tcfg.on_device else self.train_transform, seed)

    # -------------------------------------------------------------- helpers
    def _autocast(self) -> Any:
        import torch

        if self.amp_dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device_type, dtype=self.amp_dtype)

    def _forward(self, model: Any, batch: Mapping[str, Any]) -> Any:
        image = (batch["image"] - self._mean) / self._std
        lonlat = batch.get("lonlat")
        with self._autocast():
            out = model(image, lonlat=lonlat, mask=batch["valid"])
        return out["depth"].float()

    def _to_device(self, batch: Mapping[str, Any]) -> Dict[str, Any]:
        import torch

        return {k: (v.to(self.device, non_blocking=True) if isinstance(v, torch.Tensor) else v)
                for k, v in batch.items()}

    def _loader(self, start: int) -> Any:
        import torch
        from torch.utils.data import DataLoader, default_collate

        t = self.cfg.train
        sampler = StepBatchSampler(start, t.steps, t.batch_size, t.accum_steps, self.dist.rank,
                                   self.dist.world_size)
        nw = int(self.cfg.data.num_workers)
        # "spawn": forked workers can deadlock once the parent has run OpenMP / OpenCV threads
        ctx = self.cfg.data.mp_context if nw else None
        deferred = self.stream.transform is None
        # TrainStream is a map-style dataset by protocol (__getitem__, __len__), not by subclassing
        loader: DataLoader[Any] = DataLoader(cast("Dataset[Any]", self.stream), batch_sampler=sampler, num_workers=nw,
                            collate_fn=collate_deferred if deferred else default_collate,
                            worker_init_fn=_worker_init if nw else None, persistent_workers=False,
                            multiprocessing_context=ctx,
                            pin_memory=not deferred and self.device_type == "cuda" and torch.cuda.is_available())
        if not deferred:
            return loader
        # transform.on_device: each micro-batch of (sample, rng) pairs is converted in one call on
        # the training device, with the draws the per-sample transform would make
        return (self.train_transform.batch([s for s, _ in b], [r for _, r in b], device=self.device)
                for b in loader)

    # --------------------------------------------------------- checkpoints
    def save_checkpoint(self) -> Path:
        """Write the checkpoint of the current step (rank 0) and return its directory."""
        import torch

        meta = {"step": self.step, "train_config": self.config, "model_config": self.model_config.to_dict(),
                "world_size": self.dist.world_size}
        state = {
            "step": self.step,
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict(),
            "torch_rng": torch.get_rng_state(),
        }
        return write_training_checkpoint(self.out_dir, self.step, self.raw_model, meta, state,
                                         ema_model=None if self.ema is None else self.ema.model,
                                         keep_last=int(self.cfg.log.keep_last))

    def load_checkpoint(self, path: Union[str, os.PathLike]) -> None:
        """Restore weights, EMA, optimiser, scheduler, scaler and step from a checkpoint directory."""
        import torch

        p = Path(path)
        self.raw_model.load_state_dict(load_checkpoint_weights(p), strict=True)
        if self.ema is not None and (p / "ema.safetensors").is_file():
            self.ema.model.load_state_dict(load_checkpoint_weights(p, ema=True), strict=True)
        state = read_train_state(p)
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.scaler.load_state_dict(state["scaler"])
        torch.set_rng_state(state["torch_rng"])
        self.step = int(state["step"])

    def _maybe_resume(self) -> None:
        r = self.cfg.log.resume
        if r in (False, None, "never", "false"):
            return
        if r in (True, "auto", "true"):
            p = latest_checkpoint(self.out_dir)
            if p is None:
                if r is True or r == "true":
                    raise ValueError(f"log.resume is set but {str(self.out_dir)!r} has no checkpoint")
                return
        else:
            p = Path(str(r))
            if not (p / "model.safetensors").is_file():
                raise ValueError(f"log.resume: no checkpoint at {str(p)!r}")
        self.load_checkpoint(p)

    # ------------------------------------------------------------ logging
    def _open_logs(self, start: int) -> None:
        self._csv: Dict[str, Any] = {}
        self._tb = None
        if not self.dist.is_main:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        import yaml

        (self.out_dir / "config.yaml").write_text(yaml.safe_dump(self.config, sort_keys=False), encoding="utf-8")
        for split in ("train", "val"):
            p = self.out_dir / f"{split}.csv"
            if p.is_file():  # drop rows a killed run wrote after its last checkpoint
                with open(p, newline="", encoding="utf-8") as fh:
                    rows = [r for r in csv.reader(fh)]
                if rows:
                    keep = [rows[0]] + [r for r in rows[1:] if r and int(r[0]) <= start]
                    with open(p, "w", newline="", encoding="utf-8") as fh:
                        csv.writer(fh).writerows(keep)
        if self.cfg.log.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self._tb = SummaryWriter(str(self.out_dir / "tb"), purge_step=start + 1 if start else None)
            except Exception as exc:  # tensorboard missing or broken: CSV only
                warnings.warn(f"TensorBoard logging disabled ({exc})", stacklevel=2)

    def _log(self, split: str, step: int, values: Mapping[str, float]) -> None:
        if not self.dist.is_main:
            return
        p = self.out_dir / f"{split}.csv"
        keys = ["step"] + sorted(values)
        new = not p.is_file() or p.stat().st_size == 0
        if not new:
            with open(p, newline="", encoding="utf-8") as fh:
                header = next(csv.reader(fh), None)
            if header != keys:  # a different set of columns: start a fresh file section
                new = True
                p = self.out_dir / f"{split}-{step}.csv"
        with open(p, "a", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(keys)
            w.writerow([step] + [f"{values[k]:.6g}" for k in sorted(values)])
        if self._tb is not None:
            for k, v in values.items():
                self._tb.add_scalar(f"{split}/{k}", v, step)

    # --------------------------------------------------------------- loop
    def train_step(self, micro_batches: Sequence[Mapping[str, Any]]) -> Dict[str, float]:
        """One optimiser step on this rank's micro-batches (see the module docstring)."""
        import torch

        from ..data.transforms import resize_batch

        ratios = [float(r) for r in self.cfg.multi_res_ratios]
        accum = len(micro_batches)
        self.model.train()
        totals = {r: 0.0 for r in ratios}
        loss_sum = 0.0
        for a, batch in enumerate(micro_batches):
            batch = self._to_device(batch)
            sync = self.dist.distributed and a < accum - 1
            ctx = self.model.no_sync() if sync else contextlib.nullcontext()
            with ctx:
                loss: Any = 0.0  # a Tensor from the first ratio's loss on
                for r in ratios:
                    b = resize_batch(batch, r) if r != 1.0 else batch
                    pred = self._forward(self.model, b)
                    lr_ = self.loss_fn(pred, b["depth"], b["mask"])
                    totals[r] += float(lr_.detach()) / accum
                    loss = loss + lr_
                loss = loss / len(ratios) / accum
                loss_sum += float(loss.detach())
                self.scaler.scale(loss).backward()
        self.scaler.unscale_(self.optimizer)
        clip = self.cfg.optim.grad_clip
        params = [p for p in self.raw_model.parameters() if p.requires_grad]
        if clip:
            gnorm = float(torch.nn.utils.clip_grad_norm_(params, float(clip)))
        else:
            sq = sum((p.grad.detach().float() ** 2).sum() for p in params if p.grad is not None)
            gnorm = float(torch.sqrt(torch.as_tensor(sq)))  # as_tensor: the int 0 when no parameter has a gradient
        lr_used = float(self.optimizer.param_groups[-1]["lr"])
        self.scaler.step(self.optimizer)
        self.scaler.update()
        if self.step + 1 < self.cfg.train.steps:  # OneCycle has exactly `steps` values
            self.scheduler.step()
        self.optimizer.zero_grad(set_to_none=True)
        self.step += 1
        ema = self.cfg.train.ema
        if self.ema is not None and self.step % int(ema.every) == 0:
            self.ema.update(self.raw_model)
        logs = {"loss": loss_sum, "grad_norm": gnorm, "lr": lr_used}
        if len(ratios) > 1:
            logs.update({f"loss_r{r:g}": v for r, v in totals.items()})
        return logs

    def validate(self) -> Dict[str, float]:
        """Metrics on the validation set (rank 0; EMA weights when ``ema.eval``)."""
        import torch
        from torch.utils.data import DataLoader, default_collate

        if self.val_data is None:
            return {}
        lg = self.cfg.log
        use_ema = self.ema is not None and self.cfg.train.ema.eval
        model = self.ema.model if use_ema and self.ema is not None else self.raw_model
        was = model.training
        model.eval()
        ds = _ValSet(self.val_data, self.val_transform, lg.val_batches * lg.val_batch_size)
        loader: DataLoader[Any] = DataLoader(cast("Dataset[Any]", ds), batch_size=lg.val_batch_size, collate_fn=default_collate)
        sums = {"silog": 0.0, "abs_rel": 0.0, "rmse": 0.0, "delta1": 0.0}
        npx = nimg = nb = 0
        with torch.no_grad():
            for batch in loader:
                batch = self._to_device(batch)
                pred = self._forward(model, batch)
                m = batch["mask"].bool()
                sums["silog"] += float(self.loss_fn(pred, batch["depth"], m))
                nb += 1
                s = batch["scale"].view(-1, 1, 1, 1)
                p, g = (pred / s).clamp_min(1e-6), batch["depth"] / s
                pv, gv = p[m], g[m]
                if gv.numel() == 0:
                    continue
                sums["abs_rel"] += float(((pv - gv).abs() / gv).sum())
                sums["delta1"] += float((torch.maximum(pv / gv, gv / pv) < 1.25).float().sum())
                npx += gv.numel()
                for i in range(p.shape[0]):
                    mi = m[i]
                    if mi.any():
                        sums["rmse"] += float(torch.sqrt(((p[i][mi] - g[i][mi]) ** 2).mean()))
                        nimg += 1
        model.train(was)
        if nb == 0:
            return {}
        return {"silog": sums["silog"] / nb, "abs_rel": sums["abs_rel"] / max(npx, 1),
                "delta1": sums["delta1"] / max(npx, 1), "rmse": sums["rmse"] / max(nimg, 1)}

    def fit(self) -> Dict[str, Any]:
        """Run (or resume) training to ``train.steps``; returns the last logs."""
        from ..distributed import barrier

        self._maybe_resume()
        cfg, lg = self.cfg, self.cfg.log
        steps, accum = cfg.train.steps, cfg.train.accum_steps
        start = self.step
        self._open_logs(start)
        bar = None
        if self.dist.is_main and lg.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=steps, initial=start, desc=cfg.name, dynamic_ncols=True, leave=False)
        last: Dict[str, Any] = {}
        buf: List[Any] = []
        t0 = time.perf_counter()
        tlast, slast = t0, start
        try:
            for batch in self._loader(start):
                buf.append(batch)
                if len(buf) < accum:
                    continue
                logs = self.train_step(buf)
                buf = []
                now = time.perf_counter()
                sps = cfg.train.batch_size * (self.step - slast) / max(now - tlast, 1e-9)
                logs["samples_per_s"] = sps
                last = dict(logs)
                if lg.log_every and (self.step % lg.log_every == 0 or self.step == steps):
                    self._log("train", self.step, logs)
                    tlast, slast = now, self.step
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(loss=f"{logs['loss']:.4f}", sps=f"{sps:.1f}")
                if lg.val_every and (self.step % lg.val_every == 0 or self.step == steps):
                    if self.dist.is_main:
                        v = self.validate()
                        if v:
                            self._log("val", self.step, v)
                            last.update({f"val_{k}": x for k, x in v.items()})
                    barrier()
                if (lg.ckpt_every and self.step % lg.ckpt_every == 0) or self.step == steps:
                    if self.dist.is_main:
                        self.save_checkpoint()
                    barrier()
                for cb in self.callbacks:
                    cb(self, self.step, logs)
        finally:
            if bar is not None:
                bar.close()
            tb = getattr(self, "_tb", None)
            if tb is not None:
                tb.close()
        last["step"] = self.step
        last["rank"] = self.dist.rank
        last["out_dir"] = str(self.out_dir)
        last["elapsed_s"] = time.perf_counter() - t0
        return last


def train(config: Any = None, callbacks: Iterable[Callable[..., Any]] = (), **overrides: Any) -> Dict[str, Any]:
    """Train from a config (preset name, file, or dict); returns the last logs.

    Args:
        config: see :func:`~dac_models.train.config.load_train_config`.
        callbacks: see :class:`Trainer`.
        **overrides: dotted keys, e.g. ``train(cfg, **{"train.steps": 10})``.
    """
    from ..distributed import cleanup

    trainer = Trainer(config, callbacks=callbacks, **overrides)
    try:
        return trainer.fit()
    finally:
        if trainer.dist.distributed:
            cleanup()
