"""Why the DP cue was not learned: a pure "DP shift -> inverse depth" toy under several losses.

The left view is a random smooth texture, the right view the same texture shifted along x by
d = gain · (2·inv − 1) px (bilinear warp), the inverse depth a smooth field plus two
rectangles; the texture is independent of depth, so only the shift predicts it (the same toy
as tests/difuse/test_dp_cue.py, at 64x64). Each row trains one network from the same
initialisation (Adam, lr 5e-4, batch 8) with DeepSupervisionLoss and a λ schedule
(losses.lam_schedule) and reports the validation 1-SRCC (2 fixed batches) before and after.
Networks: ``dp`` = the DP-only DiFuse variant (paper configuration), ``dpcross`` = the same with
WBiPAM's values from the other view (``attention_values="cross"``), ``plain`` = a 4-layer
full-resolution CNN on the stacked views (a reference that has no attention at all).

    OMP_NUM_THREADS=1 .venv/bin/python tools/probe_dp_cue.py --out /tmp/dcdp_bench/probe \
        --runs plain:30:0 plain:0:0 dp:30:0 dp:0:0 dp:30:0.5 --steps 150

A run is MODEL:LAMBDA:DELAY[:ALIGNMENT] (DELAY = the fraction of steps trained with λ = 0 first;
ALIGNMENT = the loss's, median by default, or lstsq); ``dpstrips`` is ``dp`` with the paper's
non-overlapping strips (``attention_span="window"``) in place of the default bands.
``--gain`` sets the largest shift in px. Output: OUT/table.md, OUT/runs.json.

``--trainer`` instead runs ``dcdp train --model dp`` itself, on its defaults apart from
``--epochs``, on toy shards (the same toy, along y, 128x96, written as 16-bit DP views), and scores
a held-out toy shard with ``dcdp eval``'s metrics: the untrained network, the trained one, and the
trained one with the DP shift removed (dp_right := dp_left):

    OMP_NUM_THREADS=1 .venv/bin/python tools/probe_dp_cue.py --out /tmp/dcdp_bench/probe_cli --trainer \
        --epochs 30 [--count 48] [--train-args "--alignment lstsq"]
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import torch
from torch import nn

from dcdp_capture.difuse.losses import DeepSupervisionLoss, lam_schedule
from dcdp_capture.difuse.model import create_model
from dcdp_capture.testing.dp_toy import dp_shift_batch, held_out_score, mean_one_minus_srcc, write_toy_shard


def toy_batch(gen: torch.Generator, b: int = 8, size: int = 64, gain_px: float = 2.0):
    """(dp_left, dp_right, inv_depth), each (b, 1, size, size), shifted along x (difuse.toy)."""
    return dp_shift_batch(gen, b, size, "x", gain_px, rect_px=(12, 32), margin_px=16)


class PlainCNN(nn.Module):
    """Reference: 4 convolutions at full resolution on the stacked views, sigmoid output."""

    inputs = ("dp_left", "dp_right")

    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(2, 32, 5, padding=2), nn.ReLU(), nn.Conv2d(32, 32, 5, padding=2), nn.ReLU(),
                                 nn.Conv2d(32, 32, 5, padding=4, dilation=2), nn.ReLU(), nn.Conv2d(32, 1, 3, padding=1))

    def forward(self, rgb, dp_left, dp_right):
        return [torch.sigmoid(self.net(torch.cat([dp_left, dp_right], 1) * 4 - 2))]


def run(model_name: str, lam: float, delay: float, steps: int, gain: float, say, alignment: str = "median") -> dict:
    torch.manual_seed(0)
    if model_name == "plain":
        model = PlainCNN()
    else:  # "dp" (the paper's A_lr F_l), "dpcross" (PAM's A_lr F_r), "dpstrips" (the paper's strips)
        model = create_model("dp", dp_axis="x", attention_values="cross" if model_name == "dpcross" else "self",
                             attention_span="window" if model_name == "dpstrips" else "band")
    val = [toy_batch(torch.Generator().manual_seed(100 + k), gain_px=gain) for k in range(2)]
    before = mean_one_minus_srcc(model, val)
    opt = torch.optim.Adam(model.parameters(), lr=5e-4)
    loss_fn, probe = DeepSupervisionLoss(lam=lam, alignment=alignment), DeepSupervisionLoss(lam=1.0, alignment=alignment)
    gen, t0, losses = torch.Generator().manual_seed(1), time.perf_counter(), []
    for step in range(steps):
        left, right, inv = toy_batch(gen, gain_px=gain)
        loss_fn.lam = lam_schedule(lam, delay, step, steps)
        preds = model(None, left, right)
        loss, _ = loss_fn(preds, inv, torch.ones_like(inv, dtype=torch.bool))
        if step in (0, steps - 1):  # both terms, whatever the schedule computes (λ = 0 skips L_grad)
            with torch.no_grad():
                losses.append(probe([p.detach() for p in preds], inv, torch.ones_like(inv, dtype=torch.bool))[1])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    after = mean_one_minus_srcc(model, val)
    first, last = losses[0], losses[-1]
    say(f"{model_name} λ {lam} delay {delay} {alignment}: 1-SRCC {before:.3f} -> {after:.3f} ({time.perf_counter() - t0:.0f} s)")
    return {"model": model_name, "lam": lam, "delay": delay, "alignment": alignment, "steps": steps, "gain_px": gain,
            "before": before, "after": after,
            "first_ssi": first["ssi"], "first_grad": first["grad"], "last_ssi": last["ssi"], "last_grad": last["grad"]}


def run_trainer(out: Path, epochs: int, gain: float, train_args: str, say, count: int = 48, axis: str = "y") -> dict:
    """``dcdp train --model dp`` on toy shards, then held-out scores (see the module docstring)."""
    import subprocess

    from dcdp_capture.difuse.checkpoint import load_checkpoint

    train_shard = write_toy_shard(out / "toy_train.h5", count, 0, gain, axis=axis)
    val_shard = write_toy_shard(out / "toy_heldout.h5", 16, 1, gain, axis=axis)
    run_dir = out / "run"
    cmd = [str(Path(sys.executable).with_name("dcdp")), "train", "--data", str(train_shard), "--out", str(run_dir),
           "--model", "dp", "--epochs", str(epochs), "--json", *shlex.split(train_args)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    torch.manual_seed(0)
    untrained = create_model("dp", dp_axis=axis)
    trained, record = load_checkpoint(run_dir / "last.pt")
    row = {"command": shlex.join(["dcdp", *cmd[1:]]), "count": count, "train": record["train_config"], "seconds": round(seconds, 1),
           "untrained": held_out_score(untrained, val_shard), "trained": held_out_score(trained, val_shard),
           "trained_no_shift": held_out_score(trained, val_shard, same_views=True),
           "val_log": [r.get("val_one_minus_srcc") for r in record["log"]]}
    say(f"held-out 1-SRCC: untrained {row['untrained']:.3f}, trained {row['trained']:.3f}, "
        f"shift removed {row['trained_no_shift']:.3f} ({seconds:.0f} s)")
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--runs", nargs="+", default=["plain:30:0", "plain:0:0", "dp:30:0", "dp:0:0", "dp:30:0.5"])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--gain", type=float, default=2.0)
    ap.add_argument("--trainer", action="store_true", help="run `dcdp train --model dp` on toy shards instead (see above)")
    ap.add_argument("--epochs", type=int, default=30, help="--trainer: dcdp train --epochs")
    ap.add_argument("--train-args", default="", help="--trainer: more dcdp train options, e.g. '--alignment lstsq'")
    ap.add_argument("--count", type=int, default=48, help="--trainer: toy samples in the training shard (a quarter validates)")
    ap.add_argument("--axis", choices=("x", "y"), default="y", help="--trainer: the toy's DP axis")
    a = ap.parse_args()
    torch.set_num_threads(1)
    a.out.mkdir(parents=True, exist_ok=True)
    say = lambda m: print(m, file=sys.stderr)  # noqa: E731
    if a.trainer:
        row = run_trainer(a.out, a.epochs, a.gain, a.train_args, say, a.count, a.axis)
        (a.out / "trainer.json").write_text(json.dumps(row, indent=1))
        print(json.dumps({k: row[k] for k in ("command", "seconds", "untrained", "trained", "trained_no_shift")}, indent=1))
        return
    rows = []
    for spec in a.runs:
        name, lam, delay, *align = spec.split(":")
        rows.append(run(name, float(lam), float(delay), a.steps, a.gain, say, *(align or ["median"])))
    lines = [f"Command: `OMP_NUM_THREADS=1 .venv/bin/python tools/probe_dp_cue.py {shlex.join(sys.argv[1:])}`", "",
             f"{a.steps} steps, batch 8, 64x64, shifts up to ±{a.gain} px along x, lr 5e-4; validation 1-SRCC (chance ≈ 1).", "",
             "| network | λ | λ = 0 for the first | alignment | val 1-SRCC untrained | trained | L_ssi first → last | L_grad first → last |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['lam']:g} | {r['delay']:.0%} | {r['alignment']} | {r['before']:.3f} | {r['after']:.3f} | "
                     f"{r['first_ssi']:.3f} → {r['last_ssi']:.3f} | {r['first_grad']:.3f} → {r['last_grad']:.3f} |")
    text = "\n".join(lines) + "\n"
    (a.out / "table.md").write_text(text)
    (a.out / "runs.json").write_text(json.dumps(rows, indent=1))
    print(text)


if __name__ == "__main__":
    main()
