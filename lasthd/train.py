"""Training: AdamW, linear warm-up and cosine decay, gradient clipping, bf16 autocast on CUDA,
exact resume, metrics to CSV and TensorBoard, a progress bar, DDP/FSDP under ``torchrun``.

A run folder ``OUT`` holds ``config.json``, ``metrics.csv`` (one row per logged step),
``tb/`` (TensorBoard events) and ``checkpoints/`` (:mod:`lasthd.checkpoint`). Resuming
(``resume=True``) continues from ``checkpoints/latest`` with the model, optimiser, scheduler
and RNG states and the data position (the step: :mod:`lasthd.data.mixture` draws batch
``step`` from ``(seed, step, rank)``), so an interrupted run ends with exactly the
parameters of an uninterrupted one (on the same device and process count).
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from lasthd import checkpoint, distributed
from lasthd._torch import torch
from lasthd.config import Config
from lasthd.data.dataset import DatasetError
from lasthd.data.mixture import DatasetSource, Mixture, open_sources, resolve_spaces
from lasthd.data.targets_format import dataset_fingerprint

METRICS = ("step", "lr", "loss", "action_loss", "latent_loss", "grad_norm", "samples_per_s",
           "elapsed_s")  # fmt: skip


class TrainError(RuntimeError):
    """A run that cannot start or continue (the message says why)."""


@dataclass
class TrainOptions:
    out: Path
    sources: list[DatasetSource]
    device: str = "auto"  # auto: cuda when available, else cpu
    resume: bool = False
    init: str | None = None  # a checkpoint whose weights (and action spaces) start the run
    latents: str | None = "default"  # latent targets' name beside each dataset; None: ignore
    allow_new_spaces: bool = False
    stop_at: int | None = None  # end this invocation at that step (checkpointed); resume later
    progress: bool = True
    tensorboard: bool = True
    extra: dict = field(default_factory=dict)  # stored in every checkpoint


def lr_factor(step: int, warmup: int, total: int, min_ratio: float) -> float:
    """Multiplier of the base rate at ``step``: linear warm-up over ``warmup`` steps, then a
    cosine from 1 down to ``min_ratio`` at ``total``."""
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    span = max(1, total - warmup)
    progress = min(1.0, (step - warmup) / span)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def resolve_device(name: str, local_rank: int = 0) -> str:
    if name == "auto":
        return f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise TrainError("--device cuda asked for, but this PyTorch sees no CUDA device")
    if name == "cuda":
        return f"cuda:{local_rank}"
    return name


def _autocast(device: str, precision: str):
    on_cuda = device.startswith("cuda")
    if precision == "bf16" or (precision == "auto" and on_cuda):
        if not on_cuda:
            raise TrainError("bf16 autocast is used on CUDA only; use --precision fp32 on CPU")
        return torch.autocast("cuda", dtype=torch.bfloat16)
    if precision not in ("auto", "fp32"):
        raise TrainError(f"precision {precision!r}: auto, bf16 or fp32")
    return torch.autocast("cpu", enabled=False)


def _param_groups(model, weight_decay: float):
    decay, no_decay = [], []
    for p in model.parameters():
        if p.requires_grad:
            (decay if p.dim() >= 2 else no_decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay},
            {"params": no_decay, "weight_decay": 0.0}]  # fmt: skip


def _to_device(batch: dict, device: str) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items() if torch.is_tensor(v)}


class _Metrics:
    """metrics.csv (rows after step ``start`` dropped on resume) and TensorBoard, on rank 0."""

    def __init__(self, out: Path, start: int, tensorboard: bool) -> None:
        self.path = out / "metrics.csv"
        rows = []
        if start and self.path.is_file():
            with open(self.path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= start]
        self.file = open(self.path, "w", newline="")  # noqa: SIM115 (closed in close())
        self.csv = csv.DictWriter(self.file, fieldnames=METRICS)
        self.csv.writeheader()
        self.csv.writerows(rows)
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(out / "tb"), purge_step=start or None)

    def log(self, row: dict) -> None:
        self.csv.writerow({k: row[k] for k in METRICS})
        self.file.flush()
        if self.tb is not None:
            for k in METRICS[1:]:
                self.tb.add_scalar(f"train/{k}", row[k], row["step"])

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


def _wrap(model, cfg: Config, d: distributed.Dist, device: str):
    if not d.enabled:
        return model
    if cfg.train.sharding == "fsdp":
        from torch.distributed.fsdp import fully_shard

        for layer in [*model.backbone.layers, *model.vision.encoder.layers]:
            fully_shard(layer)
        return fully_shard(model)
    from torch.nn.parallel import DistributedDataParallel

    ids = [torch.device(device).index] if device.startswith("cuda") else None
    return DistributedDataParallel(model, device_ids=ids)


def _sharded(cfg: Config) -> bool:
    """FSDP in use (fully_shard changes the model in place, so ask the process group)."""
    return cfg.train.sharding == "fsdp" and torch.distributed.is_initialized()


def _state(wrapped, model, optimizer, cfg: Config):
    """Full (unsharded) model and optimiser state dicts, also under FSDP."""
    if _sharded(cfg):
        from torch.distributed.checkpoint.state_dict import StateDictOptions, get_state_dict

        opts = StateDictOptions(full_state_dict=True, cpu_offload=True)
        return get_state_dict(wrapped, optimizer, options=opts)
    return model.state_dict(), optimizer.state_dict()


def _restore(wrapped, model, optimizer, ckpt: dict, cfg: Config) -> None:
    if _sharded(cfg):
        from torch.distributed.checkpoint.state_dict import StateDictOptions, set_state_dict

        opts = StateDictOptions(full_state_dict=True)
        set_state_dict(wrapped, optimizer, model_state_dict=ckpt["model"],
                       optim_state_dict=ckpt["optimizer"], options=opts)  # fmt: skip
        return
    model.load_state_dict(ckpt["model"])
    optimizer.load_state_dict(ckpt["optimizer"])


def train(cfg: Config, opts: TrainOptions) -> dict:
    """Train (or resume) a run; returns the last logged metrics and the final checkpoint."""
    from lasthd.model.policy import LaSTHD
    from lasthd.model.tokenizer import make_tokenizer
    from lasthd.model.weights import load_llm, load_siglip

    out = Path(opts.out)
    d = distributed.init(opts.device if opts.device != "auto" else
                         ("cuda" if torch.cuda.is_available() else "cpu"))  # fmt: skip
    try:
        device = resolve_device(opts.device, d.local_rank)
        _autocast(device, cfg.train.precision)  # a precision the device cannot do: say so now
        resume_ckpt = None
        if opts.resume:
            found = checkpoint.latest(out)
            if found is None:
                raise TrainError(f"{out}: nothing to resume (no checkpoints/latest)")
            resume_ckpt = checkpoint.load(found)
            saved = checkpoint.config_of(resume_ckpt)
            if saved.model != cfg.model:
                raise TrainError(f"{found}: the model config differs from this run's; resume "
                                 "with the same preset and model options")  # fmt: skip
        init_ckpt = checkpoint.load(opts.init) if opts.init and not resume_ckpt else None
        if init_ckpt is not None and checkpoint.config_of(init_ckpt).model != cfg.model:
            raise TrainError(f"{opts.init}: its model config differs from this run's")
        base = resume_ckpt or init_ckpt
        tokenizer = make_tokenizer(cfg.model.text.kind, cfg.model.text.path)
        datasets = open_sources(opts.sources, cfg.model, tokenizer, latents=opts.latents)
        known = checkpoint.spaces_of(base) if base is not None else None
        spaces = resolve_spaces(datasets, known, cfg.model.max_action_spaces,
                                opts.allow_new_spaces)  # fmt: skip
        mixture = Mixture(datasets, [s.weight for s in opts.sources], spaces)

        # the same initial weights on every rank: DDP would broadcast rank 0's, but FSDP keeps
        # each rank's own shard, so a rank-dependent init would stitch two models together
        torch.manual_seed(cfg.train.seed)
        model = LaSTHD(cfg.model)
        torch.manual_seed(cfg.train.seed + d.rank)  # per-rank noise from here on
        if base is None:
            if cfg.model.vision.weights:
                load_siglip(model.vision, cfg.model.vision.weights)
            if cfg.model.backbone.weights:
                load_llm(model, cfg.model.backbone.weights)
        elif init_ckpt is not None:
            model.load_state_dict(init_ckpt["model"])
        model.to(device)
        wrapped = _wrap(model, cfg, d, device)
        t = cfg.train
        optimizer = torch.optim.AdamW(_param_groups(wrapped, t.weight_decay), lr=t.lr,
                                      betas=tuple(t.betas))  # fmt: skip
        scheduler = torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda s: lr_factor(s, t.warmup_steps, t.steps, t.min_lr_ratio)
        )
        start = 0
        if resume_ckpt is not None:
            _restore(wrapped, model, optimizer, resume_ckpt, cfg)
            scheduler.load_state_dict(resume_ckpt["scheduler"])
            checkpoint.set_rng_state(resume_ckpt["rng"][min(d.rank, len(resume_ckpt["rng"]) - 1)])
            start = int(resume_ckpt["step"])
        if start >= t.steps:
            raise TrainError(f"{out}: already at step {start} of {t.steps}; ask for more --steps")
        end = min(t.steps, opts.stop_at) if opts.stop_at else t.steps
        if end <= start:
            raise TrainError(f"{out}: --stop-at {opts.stop_at} is not past step {start}")

        meta = {
            "config": cfg.to_dict(),
            "action_spaces": [s.to_dict() for s in spaces],
            "datasets": [
                {"root": str(ds.root), "weight": src.weight,
                 "fingerprint": dataset_fingerprint(ds.root),
                 "space_id": spaces.index(ds.space),
                 "action_mean": ds.action_mean.tolist(), "action_std": ds.action_std.tolist(),
                 "state_mean": ds.state_mean.tolist(), "state_std": ds.state_std.tolist()}
                for ds, src in zip(datasets, opts.sources, strict=True)
            ],
            **opts.extra,
        }  # fmt: skip
        metrics = None
        if d.main:
            out.mkdir(parents=True, exist_ok=True)
            (out / "config.json").write_text(cfg.to_json() + "\n")
            metrics = _Metrics(out, start, opts.tensorboard)
        return _loop(cfg, opts, d, device, wrapped, model, optimizer, scheduler, mixture,
                     start, end, meta, metrics)  # fmt: skip
    except DatasetError as exc:
        raise TrainError(str(exc)) from None
    finally:
        distributed.shutdown(d)


def _save(out, step, wrapped, model, optimizer, scheduler, cfg, d, meta, rng=None):
    model_sd, optim_sd = _state(wrapped, model, optimizer, cfg)
    rngs = [rng or checkpoint.rng_state()]
    if d.enabled:  # every rank's RNG, so each resumes its own stream
        gathered = [None] * d.world
        torch.distributed.all_gather_object(gathered, rngs[0])
        rngs = gathered
    path = None
    if d.main:
        payload = {**meta, "model": model_sd, "optimizer": optim_sd,
                   "scheduler": scheduler.state_dict(), "rng": rngs}  # fmt: skip
        path = checkpoint.save(out, step, payload)
    distributed.barrier(d)
    return path


def _loop(cfg, opts, d, device, wrapped, model, optimizer, scheduler, mixture, start, end,
          meta, metrics) -> dict:  # fmt: skip
    t = cfg.train
    out = Path(opts.out)
    progress = None
    if opts.progress and d.main:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        progress = Progress(TextColumn("train"), BarColumn(), MofNCompleteColumn(),
                            TextColumn("{task.fields[info]}"), TimeRemainingColumn())  # fmt: skip
        progress.start()
        bar = progress.add_task("train", total=t.steps, completed=start, info="")
    last: dict = {}
    path = None
    completed, updating, rng_before = start, False, None
    t0 = time.perf_counter()
    try:
        wrapped.train()
        for step in range(start, end):
            rng_before = checkpoint.rng_state()  # an interrupt mid-step resumes from here
            ts = time.perf_counter()
            batch = _to_device(mixture.batch(step, t.batch_size, t.seed, d.rank, augment=True),
                               device)  # fmt: skip
            with _autocast(device, t.precision):
                losses = wrapped(batch)
            loss = losses["loss"]
            if not torch.isfinite(loss):
                raise TrainError(f"step {step}: the loss is {float(loss)}; lower the learning rate")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(wrapped.parameters(), t.grad_clip)
            lr = optimizer.param_groups[0]["lr"]
            updating = True
            with _interrupts_deferred():  # an interrupt here waits for the update to finish
                optimizer.step()
                scheduler.step()
                done = completed = step + 1
                updating = False
            rng_before = None
            if done % t.log_every == 0 or done == end:
                values = {k: float(losses[k].detach()) for k in ("loss", "action_loss",
                                                                 "latent_loss")}  # fmt: skip
                row = distributed.mean_across(d, {**values, "grad_norm": float(grad_norm)})
                dt = time.perf_counter() - ts
                row.update(step=done, lr=lr, samples_per_s=t.batch_size * d.world / dt,
                           elapsed_s=time.perf_counter() - t0)  # fmt: skip
                last = row
                if metrics is not None:
                    metrics.log(row)
            if progress is not None:
                progress.update(bar, completed=done, info=f"loss {float(loss.detach()):.4f}")
            if done % t.checkpoint_every == 0 or done == end:
                path = _save(out, done, wrapped, model, optimizer, scheduler, cfg, d, meta)
    except KeyboardInterrupt:
        # Keep what was learnt: the state after the last finished step, with the RNG as it
        # was when the unfinished one began, so --resume still matches an uninterrupted run.
        # Not when the interrupt fell inside the update itself (optimiser moved, scheduler
        # not), nor under torchrun (saving needs every rank): the periodic checkpoint stands.
        saved = path is not None and path.name == f"step-{completed:08d}.pt"
        if not updating and not d.enabled and completed > start and not saved:
            path = _save(out, completed, wrapped, model, optimizer, scheduler, cfg, d, meta,
                         rng=rng_before)  # fmt: skip
            print(f"lasthd train: interrupted; saved {path}", file=sys.stderr)
        raise
    finally:
        if progress is not None:
            progress.stop()
        if metrics is not None:
            metrics.close()
    return {**last, "checkpoint": str(path) if path else None}


def write_summary(out: Path, summary: dict) -> None:
    (Path(out) / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


@contextlib.contextmanager
def _interrupts_deferred():
    """Hold Ctrl-C and SIGTERM (the CLI turns both into KeyboardInterrupt) until the block
    ends, then raise it: an optimiser step and its scheduler step happen together or not at
    all, so an interrupted run can always save the last finished step. Main thread only (where
    Python delivers signals); elsewhere the block runs as is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    old = {sig: signal.signal(sig, lambda s, f: got.append(s))
           for sig in (signal.SIGINT, signal.SIGTERM)}  # fmt: skip
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if got:
        raise KeyboardInterrupt
