"""Cross-modal transfer learning (CmTL, DiFuse-Net §III): dp -> rgb -> joint, and the one weight loader.

Stages (``dcdp train --stage dp|rgb|joint``, or ``--cmtl`` for all three):

1. dp: the DP-only variant on DP -> depth (RGB-DP-D shards, their RGB unused);
2. rgb: the RGB-only variant on RGB-D data (RGB-D shards, or any dcdp shard without its DP);
3. joint: DiFuse-Net with ``dp_encoder.*`` from stage 1 and ``rgb_encoder.*`` from stage 2;
   fusion and decoder freshly initialised (as in a new model), whatever the stages' decoders learned.

:func:`init_from_stages` is the only place that moves weights between models (like timm's
one ``load_pretrained``): it copies every parameter and buffer under a prefix, refuses a
checkpoint whose tensors do not cover that prefix with the same shapes or whose DP axis/sign
differ, and re-initialises the parts that are not transferred.
"""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path
from typing import Any, Callable

import torch
from torch import nn

from ..errors import DcdpError

Say = Callable[[str], None]
TRANSFERRED = {"dp": "dp_encoder.", "rgb": "rgb_encoder."}
REINITIALISED = ("fusion", "decoder")
# DP-encoder switches a DP-only stage must share with the joint model for its encoder to load
DP_STAGE_KEYS = ("window", "dp_axis", "dp_sign", "attention_values", "dp_kernel", "dp_first_hidden",
                 "dp_attention", "attention_span", "attention_direction", "cost_volume_px")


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


def read_stage(path: str | Path) -> dict[str, Any]:
    """A checkpoint record (``trainer.save_checkpoint``): model_name, model_config, state_dict."""
    path = Path(path)
    try:
        record = torch.load(path, map_location="cpu", weights_only=False)
        record["state_dict"], record["model_name"]
    except FileNotFoundError:
        raise DcdpError(f"{path}: no such checkpoint.") from None
    except (pickle.UnpicklingError, KeyError, RuntimeError, EOFError, ValueError, TypeError) as exc:
        raise DcdpError(f"{path}: not a dcdp DiFuse checkpoint ({type(exc).__name__}).") from None
    return record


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
        record = read_stage(path)
        keys = copy_prefix(model, record, TRANSFERRED[stage], path)
        report["copied"][stage] = len(keys)
        report["sources"][stage] = {"checkpoint": str(path), "model": record["model_name"]}
        say(f"CmTL: {len(keys)} tensors of {TRANSFERRED[stage].rstrip('.')} from {path} ({record['model_name']})")
    for part in REINITIALISED:
        report["reinitialised"][part] = fresh_init(getattr(model, part))
    return report


def run_cmtl(data: list[Path], out_dir: Path, cfg, rgb_data: list[Path] | None = None,
             epochs: tuple[int, int, int] | None = None, progress: Say | None = None,
             stage_checkpoint: str = "best") -> dict[str, Any]:
    """The three stages into ``out_dir/{dp,rgb,joint}``; each stage's checkpoint feeds the joint one.

    ``cfg`` is a ``trainer.TrainConfig`` whose ``model`` is the joint model (default "difuse");
    ``rgb_data`` is the RGB-D data of stage 2 (default: ``data`` without its DP); ``epochs`` per
    stage (default ``cfg.epochs`` for each). ``stage_checkpoint`` "best" (the stage's lowest
    validation 1-SRCC, ``dcdp train --cmtl``) or "last" (its final epoch: no choice made on the
    validation split, as tools/bench_difuse.py compares). Re-running resumes every stage.
    """
    from .model import create_model
    from .trainer import train

    if stage_checkpoint not in ("best", "last"):
        raise DcdpError(f"stage_checkpoint must be 'best' or 'last', not {stage_checkpoint!r}.")
    say = progress or (lambda _m: None)
    e_dp, e_rgb, e_joint = epochs or (cfg.epochs,) * 3
    joint_cfg = dataclasses.asdict(create_model(cfg.model, **cfg.model_overrides).config)
    dp_overrides = {k: joint_cfg[k] for k in DP_STAGE_KEYS if k in joint_cfg and k not in ("dp_axis", "dp_sign")}
    runs = {}
    say("CmTL stage 1/3: DP-only")
    runs["dp"] = train(data, out_dir / "dp", dataclasses.replace(cfg, model="dp", epochs=e_dp, model_overrides=dp_overrides,
                                                                 init_dp=None, init_rgb=None), progress)
    say("CmTL stage 2/3: RGB-only")
    runs["rgb"] = train(rgb_data or data, out_dir / "rgb", dataclasses.replace(cfg, model="rgb", epochs=e_rgb, model_overrides={},
                                                                               init_dp=None, init_rgb=None), progress)
    say(f"CmTL stage 3/3: joint ({cfg.model})")
    init = {f"init_{s}": runs[s][f"{stage_checkpoint}_checkpoint"] for s in ("dp", "rgb")}
    runs["joint"] = train(data, out_dir / "joint", dataclasses.replace(cfg, epochs=e_joint, **init), progress)
    return {"stages": runs, "best_checkpoint": runs["joint"]["best_checkpoint"], "last": runs["joint"]["last"],
            "run": str(out_dir), "epochs_done": runs["joint"]["epochs_done"]}
