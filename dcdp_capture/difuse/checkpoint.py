"""Saving and loading DiFuse-Net models, and the one place that moves weights between models.

A checkpoint is a dict {"model_name", "model_config", "state_dict", ...}; training adds the
optimizer, epoch, step, log and its TrainConfig (``last.pt``, resumable) or the epoch and its
validation row (``best.pt``). :func:`load_checkpoint` rebuilds the model from its name and
config. :func:`init_from_stages` is the CmTL joint stage's loader (like timm's one
``load_pretrained``): it copies every parameter and buffer under a prefix, refuses a checkpoint
whose tensors do not cover that prefix with the same shapes or whose DP axis/sign differ, and
re-initialises the parts that are not transferred.
"""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ..devices import torch_device
from ..errors import DcdpError
from ..fsutil import atomic_path
from ..progress import Say
from .model import create_model

TRANSFERRED = {"dp": "dp_encoder.", "rgb": "rgb_encoder."}
REINITIALISED = ("fusion", "decoder")


def save_checkpoint(path: Path, model: torch.nn.Module, name: str, **extra: Any) -> None:
    """Write atomically: {model_name, model_config, state_dict, **extra} (training adds its optimizer and log)."""
    record = {"model_name": name, "model_config": dataclasses.asdict(model.config), "state_dict": model.state_dict(), **extra}
    with atomic_path(path) as tmp:
        torch.save(record, tmp)


def load_checkpoint(path: str | Path, device: str = "cpu") -> tuple[torch.nn.Module, dict[str, Any]]:
    """A model from a checkpoint written by :func:`save_checkpoint`, in eval mode."""
    path = Path(path)
    try:
        record = torch.load(path, map_location=torch_device(device), weights_only=False)
        config = {k: (tuple(v) if isinstance(v, list) else v) for k, v in record["model_config"].items() if k != "variant"}
        model = create_model(record["model_name"], **config)
        model.load_state_dict(record["state_dict"])
    except FileNotFoundError:
        raise DcdpError(f"{path}: no such checkpoint.") from None
    except (pickle.UnpicklingError, KeyError, RuntimeError, EOFError, ValueError, TypeError) as exc:
        raise DcdpError(f"{path}: not a dcdp DiFuse checkpoint ({type(exc).__name__}: {str(exc)[:120]}).") from None
    return model.to(torch_device(device)).eval(), record


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A checkpoint record (:func:`save_checkpoint`): model_name, model_config, state_dict, ... (on the CPU)."""
    path = Path(path)
    try:
        record = torch.load(path, map_location="cpu", weights_only=False)
        record["state_dict"], record["model_name"]
    except FileNotFoundError:
        raise DcdpError(f"{path}: no such checkpoint.") from None
    except (pickle.UnpicklingError, KeyError, RuntimeError, EOFError, ValueError, TypeError) as exc:
        raise DcdpError(f"{path}: not a dcdp DiFuse checkpoint ({type(exc).__name__}).") from None
    return record


def fresh_init(module: nn.Module) -> int:
    """Re-draw every parameter and buffer of ``module`` as a freshly built model has them.

    Each submodule's own ``reset_parameters`` (PyTorch's defaults: convs Kaiming-uniform with
    a = sqrt(5), i.e. std 1 / sqrt(3 fan_in), biases uniform in ±1 / sqrt(fan_in); BN weight 1,
    bias 0, running statistics reset; PReLU 0.25), so the joint stage's new parts start like a
    from-scratch DiFuse-Net's. Not Kaiming-normal with fan-out (this module's first choice): on
    the one-channel sigmoid heads of the decoder (fan-out = 9) that gives pre-sigmoid values of
    std ~5, 15-37 % of the pixels beyond |z| > 4 where the sigmoid's gradient is < 0.02, and the
    joint stage did not learn (docs/train.md, CmTL). Returns the tensors touched.
    """
    touched = 0
    for m in module.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m.reset_parameters()  # weight 1, bias 0, running mean 0 / var 1
            touched += 2
        elif isinstance(m, (nn.Conv2d, nn.Linear, nn.PReLU)):
            m.reset_parameters()
            touched += sum(1 for _ in m.parameters(recurse=False))
    return touched


def copy_prefix(model: nn.Module, record: dict[str, Any], prefix: str, path: str | Path) -> list[str]:
    """Copy every tensor of ``model.state_dict()`` under ``prefix`` from ``record``; returns the keys."""
    src, dst = record["state_dict"], model.state_dict()
    keys = [k for k in dst if k.startswith(prefix)]
    missing = [k for k in keys if k not in src]
    if len(missing) == len(keys):
        raise DcdpError(f"{path}: a '{record['model_name']}' checkpoint with no '{prefix.rstrip('.')}' weights to transfer.")
    wrong = [k for k in keys if k in src and tuple(src[k].shape) != tuple(dst[k].shape)]
    if missing or wrong:
        k = (missing or wrong)[0]
        raise DcdpError(f"{path}: its '{prefix.rstrip('.')}' does not match this model's ({len(missing)} tensors missing, "
                        f"{len(wrong)} of another shape, e.g. {k}); train that stage with the same encoder settings.")
    for name in ("dp_axis", "dp_sign"):
        theirs, ours = record.get("model_config", {}).get(name), getattr(model.config, name, None)
        if prefix == TRANSFERRED["dp"] and theirs is not None and theirs != ours:
            raise DcdpError(f"{path}: trained with {name} {theirs!r}, these shards have {ours!r}.")
    with torch.no_grad():
        for k in keys:
            dst[k].copy_(src[k])
    return keys


def init_from_stages(model: nn.Module, dp_checkpoint: str | Path | None = None,
                     rgb_checkpoint: str | Path | None = None, say: Say | None = None) -> dict[str, Any]:
    """The joint stage's initialisation of ``model`` (a DiFuseNet) from the dp and rgb stages.

    Returns {"copied": {"dp": n, "rgb": n}, "reinitialised": {part: n tensors}, "sources": {...}}.
    """
    say = say or (lambda _m: None)
    if not (hasattr(model, "dp_encoder") and hasattr(model, "rgb_encoder")):
        raise DcdpError(f"CmTL initialises a model with DP and RGB encoders; '{model.config.variant}' has not both.")
    report: dict[str, Any] = {"copied": {}, "reinitialised": {}, "sources": {}}
    for stage, path in (("dp", dp_checkpoint), ("rgb", rgb_checkpoint)):
        if path is None:
            continue
        record = read_checkpoint(path)
        keys = copy_prefix(model, record, TRANSFERRED[stage], path)
        report["copied"][stage] = len(keys)
        report["sources"][stage] = {"checkpoint": str(path), "model": record["model_name"]}
        say(f"CmTL: {len(keys)} tensors of {TRANSFERRED[stage].rstrip('.')} from {path} ({record['model_name']})")
    for part in REINITIALISED:
        report["reinitialised"][part] = fresh_init(getattr(model, part))
    return report
