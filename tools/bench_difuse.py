"""Seeds comparison: DiFuse-Net (RGB + DP) against the RGB-only variant, trained the same way.

For each model and seed, ``dcdp_capture.difuse.trainer.train`` runs on the same simulated
rgbdpd shard (`dcdp simulate-shards`) with the same crops, epochs, batch and learning rate;
the validation metrics of the FINAL epoch (no best-epoch selection, which would favour the
noisier model) are collected, and the table gives mean ± std over seeds. Output: OUT/runs.json
and OUT/table.md (the markdown table and the command, for docs/train.md).

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_difuse.py --data /tmp/dcdp_bench/sim_dp.h5 \
        --out /tmp/dcdp_bench/seeds --models difuse rgb --seeds 0 1 2 --epochs 10 --lr 5e-4 --lam 0

``--lam`` / ``--lam-delay`` set the loss schedule (docs/train.md, "Why the DP cue was not
learned"). For every model that takes DP views, the last column of the per-run table scores the
same final checkpoint on the same validation crops with dp_right := dp_left: if the model uses
the DP shift, removing it must make it worse.

``--cmtl E_DP E_RGB E_JOINT`` trains every model with DP and RGB encoders (difuse) by the paper's
cross-modal transfer learning (``cmtl.run_cmtl``: DP-only stage, RGB-only stage, joint stage
initialised from the two stages' FINAL checkpoints, all on ``--data``), and every other model
(rgb, dp) from scratch for E_DP + E_RGB + E_JOINT epochs: the same total number of optimiser
steps, since every stage has the same split, crops and batch. ``--epochs`` is then unused.

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_difuse.py --data /tmp/dcdp_bench/sim_dp_f010.h5 \
        --out /tmp/dcdp_bench/cmtl --models difuse rgb --seeds 0 1 2 --cmtl 10 5 5 --lr 5e-4 --lam 0
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from dcdp_capture.difuse.checkpoint import load_checkpoint
from dcdp_capture.difuse.cmtl import run_cmtl
from dcdp_capture.difuse.model import create_model
from dcdp_capture.difuse.trainer import TrainConfig, make_loss, split_indices, train, validate
from dcdp_capture.shards.dataset import ShardDataset

METRICS = (("val_one_minus_srcc", "1-SRCC"), ("val_aiwe1", "AIWE(1)"), ("val_aiwe2", "AIWE(2)"))


class SameViews(torch.nn.Module):
    """A trained model fed dp_right := dp_left: the DP shift removed, everything else kept."""

    def __init__(self, model: torch.nn.Module):
        super().__init__()
        self.model, self.inputs = model, model.inputs

    def forward(self, rgb, dp_left, dp_right):
        return self.model(rgb, dp_left, dp_left)


def no_shift_score(data: list[Path], run_dir: Path, cfg: TrainConfig) -> float:
    """Validation 1-SRCC of ``run_dir``/last.pt on the trainer's validation crops with equal DP views."""
    crop_hw = (cfg.crop_wh[1], cfg.crop_wh[0])
    full = ShardDataset(data, crop_hw=crop_hw, flip=True, seed=cfg.seed)
    val_view = ShardDataset(data, crop_hw=crop_hw, flip=False, seed=cfg.seed + 1)  # as trainer.train builds it
    _, val_idx = split_indices(full, cfg.val_fraction)
    loader = DataLoader(Subset(val_view, val_idx), batch_size=cfg.batch_size)
    model, _ = load_checkpoint(run_dir / "last.pt")
    return validate(SameViews(model), loader, make_loss(cfg), torch.device("cpu"))["val_one_minus_srcc"]


def table(runs: list[dict], command: str, note: str) -> str:
    lines = [f"Command: `{command}`", "", note, "",
             "| model | seeds | " + " | ".join(f"val {label} (mean ± std)" for _, label in METRICS) + " | s / run |",
             "|---|---|" + "---|" * (len(METRICS) + 1)]
    for model in dict.fromkeys(label(r) for r in runs):
        rs = [r for r in runs if label(r) == model]
        cells = []
        for key, _ in METRICS:
            v = np.array([r["last"][key] for r in rs], float)
            cells.append(f"{v.mean():.4f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.4f}")
        secs = np.mean([r["seconds"] for r in rs])
        lines.append(f"| {model} | {', '.join(str(r['seed']) for r in rs)} | " + " | ".join(cells) + f" | {secs:.0f} |")
    lines += ["", "Per run (final epoch; last column: the same checkpoint and validation crops with dp_right := dp_left,",
              "i.e. the DP shift removed):", "",
              "| model | seed | " + " | ".join(l for _, l in METRICS) + " | 1-SRCC, DP views made equal |",
              "|---|---|" + "---|" * (len(METRICS) + 1)]

    for r in runs:
        same = f" | {r['no_shift']:.4f}" if "no_shift" in r else " | –"
        lines.append(f"| {label(r)} | {r['seed']} | " + " | ".join(f"{r['last'][k]:.4f}" for k, _ in METRICS) + same + " |")
    for model in dict.fromkeys(label(r) for r in runs if "no_shift" in r):
        same = [r["no_shift"] - r["last"]["val_one_minus_srcc"] for r in runs if "no_shift" in r and label(r) == model]
        lines += ["", f"Removing the DP shift from {model} changes its val 1-SRCC by {np.mean(same):+.4f} ± "
                      f"{np.std(same, ddof=1) if len(same) > 1 else 0.0:.4f} (per seed: {', '.join(f'{d:+.4f}' for d in same)}; "
                      f"positive = worse without the shift)."]
    stages = [r for r in runs if "dp_stage" in r]
    if stages:
        lines += ["", "CmTL DP-only stages (final epoch; the DP encoder the joint stage starts from): "
                      + "; ".join(f"seed {r['seed']}: 1-SRCC {r['dp_stage']['val_one_minus_srcc']:.4f}, "
                                  f"{r['dp_stage']['no_shift']:.4f} with equal views" for r in stages) + "."]
    return "\n".join(lines) + "\n"


def label(run: dict) -> str:
    """Table name of a run: the model, and its CmTL stage epochs when it was trained that way."""
    return f"{run['model']} (CmTL {'+'.join(map(str, run['cmtl']))})" if run.get("cmtl") else run["model"]


def uses_cmtl(model: str, cmtl: list[int] | None) -> bool:
    """CmTL applies to the models that have both a DP and an RGB encoder (the joint stage's)."""
    return bool(cmtl) and {"rgb", "dp_left"} <= set(create_model(model).inputs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, nargs="+", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--models", nargs="+", default=["difuse", "rgb"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--epochs", type=int, default=15)
    ap.add_argument("--size", default="128x96")
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--lam", type=float, default=30.0,
                    help="weight of the gradient-matching term (the paper's 30 by default)")
    ap.add_argument("--init-dp", help="difuse only: DP encoder from this checkpoint (a CmTL joint stage)")
    ap.add_argument("--init-rgb", help="difuse only: RGB encoder from this checkpoint (a CmTL joint stage)")
    ap.add_argument("--alignment", choices=["median", "lstsq"], default="median", help="the loss's alignment (dcdp train --alignment)")
    ap.add_argument("--lam-delay", type=float, default=TrainConfig.lam_delay,
                    help="fraction of the steps trained with λ = 0 first (default: the trainer's; 0 = the paper; docs/train.md)")
    ap.add_argument("--cmtl", type=int, nargs=3, metavar=("E_DP", "E_RGB", "E_JOINT"),
                    help="difuse by CmTL with these stage epochs; the other models from scratch for their sum")
    a = ap.parse_args()
    if a.cmtl and (a.init_dp or a.init_rgb):
        ap.error("--cmtl trains its own stages; leave out --init-dp / --init-rgb")
    if a.cmtl and min(a.cmtl) < 1:
        ap.error("--cmtl stage epochs must be at least 1")
    w, h = (int(v) for v in a.size.lower().split("x"))
    a.out.mkdir(parents=True, exist_ok=True)
    runs_path = a.out / "runs.json"
    runs = json.loads(runs_path.read_text()) if runs_path.is_file() else []
    done = {(r["model"], r["seed"]) for r in runs}
    for model in a.models:
        for seed in a.seeds:
            if (model, seed) in done:
                continue
            epochs = sum(a.cmtl) if a.cmtl else a.epochs
            cfg = TrainConfig(model=model, crop_wh=(w, h), epochs=epochs, batch_size=a.batch_size, lr=a.lr, lam=a.lam,
                              lam_delay=a.lam_delay, alignment=a.alignment, seed=seed,
                              **({"init_dp": a.init_dp, "init_rgb": a.init_rgb} if model == "difuse" else {}))
            say = lambda m: print(m, file=sys.stderr)  # noqa: E731
            t0 = time.perf_counter()
            if uses_cmtl(model, a.cmtl):
                res = run_cmtl(list(a.data), a.out / f"{model}_cmtl_seed{seed}", cfg, epochs=tuple(a.cmtl), progress=say,
                               stage_checkpoint="last")
                run = {"run": str(a.out / f"{model}_cmtl_seed{seed}" / "joint"), "cmtl": list(a.cmtl),
                       "dp_stage": dict(res.stages["dp"].last, run=res.stages["dp"].run)}
            else:
                res, run = train(list(a.data), a.out / f"{model}_seed{seed}", cfg, progress=say), {}
            runs.append({"model": model, "seed": seed, "epochs": epochs, "last": res.last,
                         "seconds": round(time.perf_counter() - t0, 1), **run})
            runs_path.write_text(json.dumps(runs, indent=1))
            print(f"{model} seed {seed}: " + ", ".join(f"{l} {res.last[k]:.4f}" for k, l in METRICS), file=sys.stderr)
    for r in runs:  # the ablation needs no training: added to finished runs too
        cfg = TrainConfig(model=r["model"], crop_wh=(w, h), batch_size=a.batch_size, seed=r["seed"])
        if r["model"] != "rgb" and "no_shift" not in r:
            r["no_shift"] = no_shift_score(list(a.data), Path(r.get("run", a.out / f"{r['model']}_seed{r['seed']}")), cfg)
            runs_path.write_text(json.dumps(runs, indent=1))
        if "dp_stage" in r and "no_shift" not in r["dp_stage"]:
            r["dp_stage"]["no_shift"] = no_shift_score(list(a.data), Path(r["dp_stage"]["run"]), cfg)
            runs_path.write_text(json.dumps(runs, indent=1))
    command = "OMP_NUM_THREADS=1 .venv/bin/python tools/bench_difuse.py " + shlex.join(sys.argv[1:])
    recipe = (f"difuse by CmTL: DP-only {a.cmtl[0]} + RGB-only {a.cmtl[1]} + joint {a.cmtl[2]} epochs (joint stage from the "
              f"stages' final checkpoints), the other models {sum(a.cmtl)} epochs from scratch" if a.cmtl else f"{a.epochs} epochs")
    delay = f" (0 for the first {a.lam_delay:.0%} of the steps)" if a.lam_delay else ""
    note = (f"{recipe}, crops {w}x{h}, batch {a.batch_size}, lr {a.lr}, λ {a.lam}{delay}, {a.alignment} alignment, CPU, 1 thread; "
            f"validation = the trainer's held-out pairs, random crops; values of the final epoch.")
    text = table(runs, command, note)
    (a.out / "table.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
