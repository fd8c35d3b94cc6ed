"""Scale-out for ``dcdp train``: several processes (DistributedDataParallel) and mixed precision.

One process per device, started by ``torchrun`` (which sets ``RANK``, ``WORLD_SIZE``,
``LOCAL_RANK``, ``MASTER_ADDR``, ``MASTER_PORT``). Without those variables everything here is a
no-op and training runs in one process, as before.

- Backend from the device: NCCL for ``--device cuda`` (rank r uses ``cuda:LOCAL_RANK``), gloo for
  ``--device cpu``.
- Data: a :class:`~torch.utils.data.DistributedSampler` (also with one process, so that a run
  is the same sequence of global batches whatever the number of processes): each epoch is a
  permutation seeded by (seed, epoch), rank r takes every world-th item from position r. Rank r's
  step-s batch is therefore its share of the global batch the single process would see at step s
  (global batch = per-rank ``--batch`` × world size).
- BatchNorm: converted to SyncBatchNorm on NCCL (statistics over the global batch). torch's
  SyncBatchNorm runs on GPUs only, so on gloo/CPU each rank normalises with the statistics of its
  own per-rank batch (and DDP copies rank 0's running statistics to the others at each forward).
- Mixed precision (float16 autocast + GradScaler) on CUDA only; CPU runs stay float32.
- Only rank 0 writes files and prints progress; :func:`broadcast` hands its results to the others.
"""

from __future__ import annotations

import atexit
import datetime
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import Dataset, DistributedSampler

from ..devices import torch_device
from ..errors import DcdpError

TIMEOUT_MIN = 60  # long validation on rank 0 keeps the other ranks waiting in broadcast()


@dataclass(frozen=True)
class DistContext:
    """Where this process stands: rank, world size, its device and the backend (None: one process)."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device
    backend: str | None = None

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.backend is not None


def launched_by_torchrun() -> bool:
    return "RANK" in os.environ and "WORLD_SIZE" in os.environ


def is_main_process() -> bool:
    """True in a single process and on rank 0 (reads torchrun's RANK; usable before setup)."""
    return int(os.environ.get("RANK", "0")) == 0


def setup(device_name: str) -> DistContext:
    """Join the process group torchrun describes (once per process), or stay single-process.

    ``device_name``: the ``--device`` option; under torchrun ``cuda`` means ``cuda:LOCAL_RANK``.
    """
    if not launched_by_torchrun():
        return DistContext(0, 1, 0, torch_device(device_name))
    rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    local_rank = int(os.environ.get("LOCAL_RANK", rank))
    if device_name.startswith("cuda"):
        if ":" in device_name:
            raise DcdpError(f"--device {device_name}: under torchrun give --device cuda; each process takes cuda:LOCAL_RANK.")
        if not torch.cuda.is_available() or torch.cuda.device_count() <= local_rank:
            raise DcdpError(f"--device cuda: process {rank} needs cuda:{local_rank}, but {torch.cuda.device_count()} GPU(s) are visible.")
        device, backend = torch.device("cuda", local_rank), "nccl"
        torch.cuda.set_device(device)
    elif device_name == "cpu":
        device, backend = torch.device("cpu"), "gloo"
    else:
        raise DcdpError(f"--device {device_name}: multi-process training runs on cpu (gloo) or cuda (NCCL).")
    if not dist.is_initialized():
        try:
            dist.init_process_group(backend, rank=rank, world_size=world, timeout=datetime.timedelta(minutes=TIMEOUT_MIN))
        except (RuntimeError, ValueError) as exc:
            raise DcdpError(f"could not join the {backend} process group at "
                            f"{os.environ.get('MASTER_ADDR')}:{os.environ.get('MASTER_PORT')} ({str(exc)[:160]}).") from None
        atexit.register(cleanup)
    return DistContext(rank, world, local_rank, device, dist.get_backend())


def cleanup() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def wrap_model(model: nn.Module, ctx: DistContext) -> nn.Module:
    """The module to call in training: ``model`` itself, or DDP around it (SyncBatchNorm on NCCL).

    The conversion swaps BatchNorm children in place and keeps their parameters and state-dict
    names, so ``model`` (for checkpoints, ``model.inputs``, ``model.config``) stays the same object.
    ``static_graph``: every variant runs the same graph each step; it also lets a variant leave
    parameters out of its forward without the per-step search of ``find_unused_parameters``.
    """
    if not ctx.distributed:
        return model
    if ctx.backend == "nccl":
        converted = nn.SyncBatchNorm.convert_sync_batchnorm(model)
        assert converted is model, "the top-level module must not itself be a BatchNorm"
    ids = [ctx.device.index] if ctx.device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids, static_graph=True)


def make_sampler(dataset: Dataset, ctx: DistContext, seed: int, shuffle: bool = True) -> DistributedSampler:
    """Rank ``ctx.rank``'s share of each epoch's permutation (call ``set_epoch`` every epoch).

    The permutation's tail beyond a multiple of the world size is dropped (up to world − 1 items,
    other ones each epoch), not padded with repeats: with padding, N ranks could see one global
    batch more per epoch than one process at the same global batch (e.g. 11 items, 2 × 2 vs 4).
    """
    if len(dataset) < ctx.world_size:
        raise DcdpError(f"{len(dataset)} training sample(s) cannot be shared by {ctx.world_size} processes; use fewer processes.")
    return DistributedSampler(dataset, num_replicas=ctx.world_size, rank=ctx.rank, shuffle=shuffle, seed=seed, drop_last=True)


def mean_across(value: float, ctx: DistContext) -> float:
    """The mean of a per-rank number (e.g. the epoch's training loss) over all ranks."""
    if not ctx.distributed:
        return value
    t = torch.tensor([float(value)], dtype=torch.float64, device=ctx.device)
    dist.all_reduce(t)
    return float(t.item()) / ctx.world_size


def broadcast(obj, ctx: DistContext):
    """Rank 0's ``obj`` on every rank (a picklable object, e.g. the epoch's log row)."""
    if not ctx.distributed:
        return obj
    box = [obj if ctx.is_main else None]
    dist.broadcast_object_list(box, src=0, device=ctx.device if ctx.backend == "nccl" else None)
    return box[0]


def use_amp(ctx: DistContext, enabled: bool = True) -> bool:
    """Mixed precision only where it pays and is supported here: CUDA (float16 + loss scaling)."""
    return enabled and ctx.device.type == "cuda"


def autocast(ctx: DistContext, amp: bool):
    """float16 autocast on CUDA when ``amp``; a no-op context elsewhere."""
    return torch.autocast(device_type=ctx.device.type, dtype=torch.float16, enabled=amp)


def grad_scaler(amp: bool) -> torch.amp.GradScaler:
    """Loss scaling for float16 gradients; disabled it passes ``scale``/``step`` straight through."""
    return torch.amp.GradScaler("cuda", enabled=amp)
