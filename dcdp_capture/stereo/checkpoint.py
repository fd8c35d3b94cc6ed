"""Saving and loading stereo networks: one loader for every checkpoint kind dcdp accepts.

A dcdp checkpoint is a dict {"format": "dcdp-stereo", "format_version", "config",
"model", ...} (training adds optimizer state and the step). The loader also takes a bare
state dict (with ``variant=``), strips "module." / "_orig_mod." prefixes (DataParallel,
torch.compile), and casts half-precision weights (the shipped file) back to float32.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from ..errors import DcdpError
from ..fsutil import atomic_path
from .model import DEFAULT_VARIANT, HALF_LEVEL_MODULES, DcdpStereo, config_from_dict, config_to_dict, get_config

FORMAT = "dcdp-stereo"
FORMAT_VERSION = 1


def save_checkpoint(path: str | os.PathLike, model: DcdpStereo, *, half: bool = False, **extra: Any) -> None:
    """Write atomically; ``half`` stores weights as float16 (for shipping: half the size)."""
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in model.state_dict().items()}
    record = {"format": FORMAT, "format_version": FORMAT_VERSION, "config": config_to_dict(model.cfg), "model": state}
    record.update(extra)
    with atomic_path(path) as tmp:
        torch.save(record, tmp)


def read_checkpoint(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise DcdpError(f"stereo model {path} not found (give a checkpoint file, 'sgbm' or 'shipped').")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle, zip and torch errors all mean the same to a user
        raise DcdpError(f"stereo model {path} is not a readable PyTorch checkpoint ({type(exc).__name__}).") from None
    if not isinstance(obj, dict):
        raise DcdpError(f"stereo model {path} holds a {type(obj).__name__}, not a checkpoint dict.")
    return obj


def _strip_prefixes(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    out = {}
    for k, v in state.items():
        for prefix in ("module.", "_orig_mod."):
            while k.startswith(prefix):
                k = k[len(prefix) :]
        out[k] = v
    return out


def model_from_record(obj: dict, source: str = "checkpoint", variant: str | None = None) -> DcdpStereo:
    if obj.get("format") == FORMAT:
        if int(obj.get("format_version", 0)) > FORMAT_VERSION:
            raise DcdpError(f"{source} was written by a newer dcdp (stereo format {obj['format_version']}); upgrade dcdp.")
        cfg = config_from_dict(obj["config"])
        state = obj["model"]
    elif all(isinstance(v, torch.Tensor) for v in obj.values()):
        cfg = get_config(variant or DEFAULT_VARIANT)  # a bare state dict: the caller names the layout
        state = obj
    else:
        raise DcdpError(f"{source} is not a dcdp stereo checkpoint (no 'format': '{FORMAT}' key).")
    model = DcdpStereo(cfg)
    state = {k: v.float() if v.is_floating_point() else v for k, v in _strip_prefixes(state).items()}
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or unexpected or wrong:
        detail = (missing and f"missing {missing[:3]}") or (unexpected and f"unexpected {unexpected[:3]}") or f"shape of {wrong[:3]}"
        raise DcdpError(f"{source} does not fit the '{cfg.name}' network ({detail}).")
    model.load_state_dict(state)
    return model.eval()


def load_model(path: str | os.PathLike, variant: str | None = None) -> DcdpStereo:
    """The network stored at ``path`` (any kind above), in eval mode on the CPU."""
    return model_from_record(read_checkpoint(path), source=f"stereo model {path}", variant=variant)


def init_from(model: DcdpStereo, path: str | os.PathLike) -> None:
    """Fine-tuning: copy the weights at ``path`` into ``model`` (in place).

    The checkpoint must be of the same layout, or of the same layout without the 1/2 level
    (a -s network into -s2): the 1/2 level then keeps its no-op initialisation.
    """
    start = load_model(path, variant=model.cfg.name).state_dict()
    own = model.state_dict()
    new = {k for k in own if k.split(".")[0] in HALF_LEVEL_MODULES and k not in start}
    if set(start) != set(own) - new or any(start[k].shape != own[k].shape for k in start):
        raise DcdpError(f"--init {path} does not fit the '{model.cfg.name}' network (another variant's layout).")
    model.load_state_dict({**own, **start})
