"""The DP cue can be learned: a DP-only model maps a pure DP shift to inverse depth.

Toy data with no other depth cue: a random smooth texture as the left view, the right view
the same texture shifted along the DP axis by d = gain · (2·inv − 1) px (bilinear warp), the
inverse depth a smooth field plus two rectangles (no ties, so 1-SRCC is meaningful). The
texture is independent of depth, so only the left/right displacement predicts it; a control
run on views WITHOUT the shift must stay near chance. Trained with the trainer's default loss:
the paper's λ = 30 from the first step, median/MAD alignment (docs/train.md, "The loss's
alignment"); under the least-squares alignment, the default before, the same training does not
learn the cue (the last test).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcdp_capture.difuse.losses import DeepSupervisionLoss, lam_schedule
from dcdp_capture.difuse.model import create_model
from dcdp_capture.testing.dp_toy import dp_shift_batch, mean_one_minus_srcc

SIZE = 32


def toy_batch(gen: torch.Generator, b: int, axis: str, shift: bool = True):
    return dp_shift_batch(gen, b, SIZE, axis, shift=shift)


def train_toy(axis: str, shift: bool, steps: int = 400, lam_delay: float = 0.0, **loss) -> tuple[float, float]:
    """(untrained, trained) validation 1-SRCC of a small DP-only model on the toy; ``loss``: DeepSupervisionLoss's
    settings other than its defaults."""
    torch.manual_seed(0)
    model = create_model("dp", dp_axis=axis, dp_channels=(12, 16), dp_first_hidden=16,
                         decoder_channels=(8, 8, 8, 8, 16, 8))
    val = [toy_batch(torch.Generator().manual_seed(100 + k), 8, axis, shift=shift) for k in range(2)]
    before = mean_one_minus_srcc(model, val)
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    loss_fn = DeepSupervisionLoss(**loss)
    gen = torch.Generator().manual_seed(1)
    for step in range(steps):
        left, right, inv = toy_batch(gen, 4, axis, shift=shift)
        loss_fn.lam = lam_schedule(30.0, lam_delay, step, steps)
        loss, _ = loss_fn(model(None, left, right), inv, torch.ones_like(inv, dtype=torch.bool))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return before, mean_one_minus_srcc(model, val)


# ~30 s on one core: the paper's axis (y) by default, x with `make test-slow`
# (test_wbipam checks that the two axes are the same computation, transposed)
@pytest.mark.parametrize("axis", ["y", pytest.param("x", marks=pytest.mark.slow)])
def test_dp_only_learns_the_dp_shift_with_the_default_loss(axis):
    assert DeepSupervisionLoss().lam == 30.0  # the paper's λ, from the first step
    before, after = train_toy(axis, shift=True)
    _, control = train_toy(axis, shift=False)
    # chance is ~1. The control (same training, views without the shift) can only learn a
    # layout prior (the rectangles favour the centre); the shift must do far better.
    assert before > 0.8, before
    assert after < 0.5, (before, after)
    assert control - after > 0.2, (after, control)


@pytest.mark.slow
def test_least_squares_alignment_does_not_learn_the_dp_shift():
    """Why the default changed: the same training under the old alignment stays near chance."""
    before, after = train_toy("y", shift=True, alignment="lstsq")
    assert after > 0.85, (before, after)


def test_lam_schedule():
    assert [lam_schedule(30.0, 0.5, s, 10) for s in (0, 4, 5, 9)] == [0.0, 0.0, 30.0, 30.0]
    assert lam_schedule(30.0, 0.0, 0, 10) == 30.0  # the paper: constant λ from the first step
    with pytest.raises(ValueError, match="lam_delay"):
        lam_schedule(30.0, 1.5, 0, 10)


def test_train_cli_lam_delay(tmp_path, run_cli):
    """The default --lam-delay 0.5 reaches the trainer: λ = 0 in the first half, the full loss in validation."""
    import csv
    import json

    from dcdp_capture.shards import ShardWriter

    attrs = {"source": "test", "K": np.eye(3), "provenance": {"command": "pytest"}, "dp_axis": "x", "dp_sign": 1,
             "dp_black_level": 0, "dp_white_level": 60000}
    gen = torch.Generator().manual_seed(0)
    with ShardWriter(tmp_path / "toy.h5", "dpd", (SIZE, SIZE), attrs | {"session": "toy"}) as writer:
        left, right, inv = toy_batch(gen, 6, "x")
        for i in range(6):
            u16 = lambda t: (t[i, 0].numpy() * 60000).round().astype(np.uint16)  # noqa: E731
            writer.add({"dp_left": u16(left), "dp_right": u16(right),
                        "inv_depth": inv[i, 0].numpy(), "mask": np.ones((SIZE, SIZE), np.uint8)}, f"{i + 1:04d}")
    out = tmp_path / "run"
    result = run_cli("train", "--data", tmp_path / "toy.h5", "--out", out, "--model", "dp", "--size", f"{SIZE}x{SIZE}",
                     "--epochs", "2", "--batch-size", "2")
    assert result.exit_code == 0, result.output
    assert json.loads((out / "config.json").read_text())["train"]["lam_delay"] == 0.5
    rows = list(csv.DictReader(open(out / "log.csv")))
    # epoch 1 trains on L_ssi alone; validation always adds 30 · L_grad (a toy with edges)
    assert float(rows[0]["train_loss"]) * 3 < float(rows[0]["val_loss"])
    assert run_cli("train", "--dry-run", "--lam-delay", "1.5").exit_code == 2


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_dcdp_train_defaults_learn_the_dp_cue(tmp_path, run_cli, seed):
    """`dcdp train --model dp` on its defaults learns the toy's DP cue from scratch (docs/train.md, "The
    delay as the default"): 48 toy samples as 16-bit DP shards, 30 epochs; held-out 1-SRCC well below
    chance, and a lot worse with the shift removed. Seed 0 did not learn it with λ = 30 from the first step."""
    from dcdp_capture.difuse.checkpoint import load_checkpoint
    from dcdp_capture.testing.dp_toy import held_out_score, write_toy_shard

    train_shard = write_toy_shard(tmp_path / "toy_train.h5", 48, 0, 2.0)
    held_out = write_toy_shard(tmp_path / "toy_heldout.h5", 16, 1, 2.0)
    result = run_cli("train", "--data", train_shard, "--out", tmp_path / "run", "--model", "dp", "--epochs", "30",
                     "--seed", str(seed))
    assert result.exit_code == 0, result.output
    trained, _ = load_checkpoint(tmp_path / "run" / "last.pt")
    score, without_shift = held_out_score(trained, held_out), held_out_score(trained, held_out, same_views=True)
    assert score < 0.5 and without_shift - score > 0.2, (score, without_shift)
