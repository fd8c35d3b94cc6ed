"""The protocol of DiFuse-Net's Tables 1 (comparison) and 2 (ablations) on simulated data, >= 3 seeds.

Every row is trained by ``dcdp_capture.difuse.trainer.train`` (CmTL rows by
``dcdp_capture.difuse.cmtl.run_cmtl``) on the same simulated rgbdpd training shard with the same
crops, epochs, batch and learning rate, once per seed; the FINAL checkpoint (last.pt, no
best-epoch selection) is evaluated by ``dcdp_capture.difuse.evaluation.evaluate`` on a held-out
simulated test shard (whole samples, other scenes). Tables give mean ± sample std over seeds;
the paper's orderings (its proposed configuration ahead of each alternative) are checked one by
one and reported as found. Output: OUT/runs.json (resumable: finished runs are skipped),
DOCS/paper_tables.md (the generated part, between markers) and DOCS/paper_tables[_TAG]_table{1,2}.png.

    nice -n 2 env OMP_NUM_THREADS=1 .venv/bin/python tools/run_paper_tables.py --out runs/paper_tables \\
        --train-scenes 48 --test-scenes 16 --epochs 8 --seeds 0 1 2

A tiny end-to-end check (minutes): ``--tiny --out /tmp/pt --docs /tmp/pt/docs``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

METRICS = (("one_minus_srcc", "1-SRCC"), ("aiwe1", "AIWE(1)"), ("aiwe2", "AIWE(2)"))
# row key -> (label, how it is trained, model name)
ROWS = {
    "dpnet": ("DPNet (RGB+DP on channels)", "model", "dpnet"),
    "baseline": ("Baseline (DPNet + conv layers)", "model", "baseline"),
    "stereo": ("Stereo Baseline (cost volume ±8 px + recurrent update)", "model", "stereo"),
    "dp_only": ("DP-only (CmTL stage 1)", "stage", "dp"),
    "rgb_only": ("RGB-only (CmTL stage 2)", "stage", "rgb"),
    "difuse": ("DiFuse-Net, no CmTL", "model", "difuse"),
    "difuse_cmtl": ("DiFuse-Net + CmTL", "cmtl", "difuse"),
    # control: CmTL's pre-training stages are extra optimiser steps; this row gets extra steps without transfer
    "difuse_long": ("DiFuse-Net, no CmTL, 2x epochs", "long", "difuse"),
    # references without training: what an untrained network and a fixed image-row map score on the test shard
    "untrained": ("reference: DiFuse-Net untrained (random init)", "untrained", "difuse"),
    "row_prior": ("reference: image row, no network", "prior", "row"),
    "no_wbipam": ("no WBiPAM", "model", "difuse_no_wbipam"),
    "no_windows": ("no windows (whole axis)", "model", "difuse_no_windows"),
    "strips": ("the paper's strips (non-overlapping windows)", "model", "difuse_strips"),
    "unidirectional": ("unidirectional attention", "model", "difuse_unidirectional"),
    "fusion_pixel": ("pixel-wise fusion (recalibration per channel and pixel)", "model", "difuse_fusion_pixel"),
    "fusion_channel": ("channel-wise fusion (recalibration per channel)", "model", "difuse_fusion_channel"),
    **{f"dp{n}": (f"DP encoder: {n} block{'s' if n > 1 else ''}", "model", f"difuse_dp{n}") for n in (1, 3, 4, 5)},
}
TABLES = {
    1: ("Table 1: comparison", ["dpnet", "baseline", "stereo", "dp_only", "rgb_only", "difuse", "difuse_long", "difuse_cmtl",
                                "untrained", "row_prior"]),
    2: ("Table 2: ablations (DiFuse-Net = 2 DP blocks, WBiPAM with ±4 bands, bidirectional, attention fusion)",
        ["difuse", "difuse_cmtl", "no_wbipam", "no_windows", "strips", "unidirectional", "fusion_pixel", "fusion_channel",
         "dp1", "dp3", "dp4", "dp5"]),
}
# the paper's claims: (table, row expected to be better, row expected to be worse)
CLAIMS = [(1, "difuse_cmtl", r) for r in ("dpnet", "baseline", "stereo", "dp_only", "rgb_only", "difuse", "difuse_long")] + \
         [(1, "difuse", r) for r in ("dpnet", "baseline", "stereo", "rgb_only")] + [(1, "baseline", "dpnet")] + \
         [(2, "difuse", r) for r in TABLES[2][1] if r not in ("difuse", "difuse_cmtl")]
def markers(tag: str) -> tuple[str, str]:
    """The comments around one generated part of paper_tables.md (``--tag`` keeps several runs apart)."""
    name = f"run_paper_tables{':' + tag if tag else ''}"
    return f"<!-- {name}:start -->", f"<!-- {name}:end -->"


def figure_name(tag: str, table: int) -> str:
    return f"paper_tables{'_' + tag if tag else ''}_table{table}.png"


def make_data(out: Path, a, say) -> dict[str, Path]:
    """The three simulated shards (train, RGB-D for the CmTL rgb stage, test), rendered once."""
    from dcdp_capture.sim.dp_shards import make_sim_shard

    w, h = a.render_size
    plan = {"train": (a.train_scenes, 11, 1), "rgbd": (a.rgb_scenes, 12, 10001), "test": (a.test_scenes, 13, 20001)}
    paths = {}
    for name, (n, seed, first) in plan.items():
        path = out / "data" / f"sim_{name}_{n}_{w}x{h}.h5"
        if n > 0 and not path.is_file():
            say(f"rendering {n} {name} scenes at {w}x{h}")
            path.parent.mkdir(parents=True, exist_ok=True)
            # written atomically: only a complete shard gets the final name (re-runs skip it)
            make_sim_shard(out=path, count=n, size_wh=(w, h), dp_axis=a.dp_axis, dp_sign=1, f_number=a.f_number,
                           seed=seed, first=first)
        paths[name] = path
    if a.rgb_scenes <= 0:
        paths["rgbd"] = paths["train"]
    return paths


def run_row(row: str, seed: int, data: dict[str, Path], out: Path, a, say) -> dict:
    """Train one row for one seed (CmTL: its three stages) and evaluate its final checkpoint on the test shard."""
    from dcdp_capture.difuse.cmtl import run_cmtl
    from dcdp_capture.difuse.evaluation import evaluate
    from dcdp_capture.difuse.model import create_model, describe_model
    from dcdp_capture.difuse.trainer import TrainConfig, train

    label, how, model = ROWS[row]
    extra = {} if a.lam_delay is None else {"lam_delay": a.lam_delay}  # the trainer's default unless given
    cfg = TrainConfig(model=model, crop_wh=a.crop, epochs=a.epochs, batch_size=a.batch_size, lr=a.lr, lam=a.lam, seed=seed, **extra)
    t0 = time.perf_counter()
    if how == "prior":
        return {"row": row, "seed": seed, "model": "none", "params": 0, "test": row_prior_metrics(data["test"]),
                "test_samples": None, "val_last": {}, "seconds": round(time.perf_counter() - t0, 1)}
    if how == "untrained":
        import torch

        from dcdp_capture.difuse.checkpoint import save_checkpoint
        from dcdp_capture.shards.reader import ShardReader

        attrs = ShardReader(data["train"]).attrs
        torch.manual_seed(seed)
        net = create_model(model, dp_axis=attrs.get("dp_axis", "y"), dp_sign=int(attrs.get("dp_sign", 1)))
        ckpt = out / f"{row}_seed{seed}" / "last.pt"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        save_checkpoint(ckpt, net, model)
        ev = evaluate(ckpt, [data["test"]])
        return {"row": row, "seed": seed, "model": model, "params": describe_model(model)["total_params"], "test": ev.metrics,
                "test_samples": ev.samples, "val_last": {}, "seconds": round(time.perf_counter() - t0, 1)}
    if how == "cmtl":
        res = run_cmtl([data["train"]], out / f"cmtl_seed{seed}", cfg, rgb_data=[data["rgbd"]], progress=say)
        ckpt = Path(res.stages["joint"].run) / "last.pt"
    elif how == "stage":  # the CmTL stage models themselves, trained where run_cmtl trains them
        stage_data = data["rgbd"] if model == "rgb" else data["train"]
        run_dir = out / f"cmtl_seed{seed}" / model
        res = train([stage_data], run_dir, dataclasses.replace(cfg, model_overrides={}), progress=say)
        ckpt = run_dir / "last.pt"
    else:
        if how == "long":
            cfg = dataclasses.replace(cfg, epochs=2 * a.epochs)
        res = train([data["train"]], out / f"{row}_seed{seed}", cfg, progress=say)
        ckpt = out / f"{row}_seed{seed}" / "last.pt"
    seconds = time.perf_counter() - t0
    ev = evaluate(ckpt, [data["test"]])
    return {"row": row, "seed": seed, "model": model, "params": describe_model(model)["total_params"],
            "test": ev.metrics, "test_samples": ev.samples, "val_last": res.last, "seconds": round(seconds, 1)}


def row_prior_metrics(test: Path) -> dict[str, float]:
    """The metrics of the map 'image row' (the same for every scene) on the test shard: a layout prior."""
    from dcdp_capture.difuse.metrics import dp_metrics, mean_metrics
    from dcdp_capture.shards.dataset import ShardDataset

    ds = ShardDataset([test], crop_hw=None, flip=False)
    per = []
    for k in range(len(ds)):
        item = ds[k]
        gt, conf = item["inv_depth"][0].numpy(), item["mask"][0].float().numpy()
        rows = np.broadcast_to(np.arange(gt.shape[0], dtype=np.float32)[:, None], gt.shape).copy()
        if conf.sum() >= 16:
            per.append(dp_metrics(rows, gt, conf))
    return mean_metrics(per)


def _stats(runs: list[dict], row: str, key: str) -> np.ndarray:
    return np.array([r["test"][key] for r in runs if r["row"] == row], float)


def _cell(v: np.ndarray) -> str:
    return f"{v.mean():.4f} ± {v.std(ddof=1):.4f}" if len(v) > 1 else (f"{v.mean():.4f}" if len(v) else "—")


def claim_line(runs: list[dict], better: str, worse: str) -> tuple[str, str]:
    """The paper's 'better < worse' on 1-SRCC (primary) with AIWE(1)/(2) as found; returns (verdict, line)."""
    parts, verdict = [], "—"
    for key, name in METRICS:
        a, b = _stats(runs, better, key), _stats(runs, worse, key)
        if len(a) < 2 or len(b) < 2:
            return "not run", f"{ROWS[better][0]} vs {ROWS[worse][0]}: not run"
        diff = a.mean() - b.mean()
        z = diff / max(np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b)), 1e-12)
        if key == "one_minus_srcc":
            verdict = ("holds" if diff < 0 else "does not hold") + (" (|z| ≥ 2)" if abs(z) >= 2 else " (within noise, |z| < 2)")
        parts.append(f"{name} Δ = {diff:+.4f} (z = {z:+.1f})")
    return verdict, f"{ROWS[better][0]} better than {ROWS[worse][0]}: **{verdict}** — " + ", ".join(parts)


def _lam_delay_text(a) -> str:
    from dcdp_capture.difuse.trainer import TrainConfig

    delay = a.lam_delay if a.lam_delay is not None else getattr(TrainConfig(), "lam_delay", 0.0)
    align = f"{TrainConfig().alignment} alignment of the loss"
    return (f"λ = 0 for the first {delay:.0%} of each run's steps" if delay else "from the first step, as in the paper") + f"; {align}"


def markdown(runs: list[dict], a, command: str, data: dict[str, Path], wall_s: float) -> str:
    seeds = sorted({r["seed"] for r in runs})
    w, h = a.render_size
    total_s = sum(r["seconds"] for r in runs)
    mark_start, mark_end = markers(a.tag)
    lines = [mark_start, "", f"Command: `{command}` (training + evaluation time summed over the runs: {total_s / 60:.0f} min; "
             f"this invocation: {wall_s / 60:.0f} min)", "",
             f"Data: simulated rgbdpd shards (dcdp simulate-shards, rendered at {w}x{h}, DP grid {w // 2}x{h // 2}, DP axis "
             f"{a.dp_axis}, f/{a.f_number}): train {a.train_scenes} scenes (split by the trainer into train/validation pairs), "
             f"RGB-D set for the CmTL rgb stage {a.rgb_scenes if a.rgb_scenes > 0 else a.train_scenes} scenes"
             f"{'' if a.rgb_scenes > 0 else ' (the training shard without its DP)'}, test {a.test_scenes} other scenes "
             f"(whole samples). Training: {a.epochs} epochs per run (each CmTL stage too), crops {a.crop[0]}x{a.crop[1]}, "
             f"batch {a.batch_size}, Adam lr {a.lr} with polynomial decay, λ {a.lam} ({_lam_delay_text(a)}), "
             f"seeds {', '.join(map(str, seeds))}; final "
             "checkpoint evaluated. Lower is better for all metrics; ± is the sample std over seeds; z is the difference "
             "over its standard error. Compute: a CmTL row also trained its dp and rgb stages (the DP-only and RGB-only "
             "rows; their seconds are in those rows, the CmTL row's seconds are its joint stage); the '2x epochs' row is "
             "the control for the extra optimiser steps.", ""]
    if a.note:
        lines += [f"Note: {a.note}", ""]
    for t in a.tables:
        title, rows = TABLES[t]
        lines += [f"### {title}", "", "| row | model | parameters | seeds | test 1-SRCC | test AIWE(1) | test AIWE(2) | "
                  "val 1-SRCC (last epoch) | s / run |", "|---|---|---|---|---|---|---|---|---|"]
        for row in rows:
            rs = [r for r in runs if r["row"] == row]
            if not rs:
                continue
            val = np.array([r["val_last"].get("val_one_minus_srcc", np.nan) for r in rs], float) if ROWS[row][1] not in (
                "untrained", "prior") else np.array([])
            lines.append(f"| {ROWS[row][0]} | `{rs[0]['model']}` | {rs[0]['params']:,} | {len(rs)} | "
                         + " | ".join(_cell(_stats(runs, row, k)) for k, _ in METRICS)
                         + f" | {_cell(val)} | {np.mean([r['seconds'] for r in rs]):.0f} |")
        lines += ["", f"![{title}]({figure_name(a.tag, t)})", "", "The paper's orderings, as found here:", ""]
        found = [c for c in (claim_line(runs, b, w_) for tt, b, w_ in CLAIMS if tt == t) if c[0] != "not run"]
        lines += [f"- {line}" for _, line in found]
        held = sum(v.startswith("holds") for v, _ in found)
        sig = sum(v == "holds (|z| ≥ 2)" for v, _ in found)
        lines += ["", f"{held} of {len(found)} orderings hold on 1-SRCC ({sig} of them by at least two standard errors).", ""]
    lines += ["Per run (test 1-SRCC):", "", "| row | " + " | ".join(f"seed {s}" for s in seeds) + " |",
              "|---|" + "---|" * len(seeds)]
    for row in dict.fromkeys(r["row"] for r in runs):
        by_seed = {r["seed"]: r["test"]["one_minus_srcc"] for r in runs if r["row"] == row}
        lines.append(f"| {ROWS[row][0]} | " + " | ".join(f"{by_seed[s]:.4f}" if s in by_seed else "—" for s in seeds) + " |")
    lines += ["", mark_end]
    return "\n".join(lines) + "\n"


def figure(runs: list[dict], table: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    title, rows = TABLES[table]
    rows = [r for r in rows if any(x["row"] == r for x in runs)]
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 0.45 * len(rows) + 1.6), sharey=True)
    y = np.arange(len(rows))
    for ax, (key, name) in zip(axes, METRICS):
        vals = [_stats(runs, r, key) for r in rows]
        ax.barh(y, [v.mean() for v in vals], xerr=[v.std(ddof=1) if len(v) > 1 else 0 for v in vals],
                color=["tab:red" if r in ("difuse", "difuse_cmtl") else "tab:gray" for r in rows], alpha=0.7, capsize=3)
        for yi, v in zip(y, vals):
            ax.plot(v, np.full(len(v), yi), "k.", ms=4)
        ax.set_title(f"test {name} (lower is better)", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, [ROWS[r][0] for r in rows], fontsize=8)
    axes[0].invert_yaxis()
    fig.suptitle(title.split(":")[0] + " (simulated data, mean ± std over seeds, dots = seeds)", fontsize=10)
    fig.tight_layout()
    from dcdp_capture.fsutil import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def write_docs(docs: Path, generated: str, tag: str = "") -> Path:
    """Replace the generated part of DOCS/paper_tables.md (hand-written text around it is kept)."""
    from dcdp_capture.fsutil import atomic_write_text

    page = docs / "paper_tables.md"
    mark_start, mark_end = markers(tag)
    if page.is_file() and mark_start in page.read_text():
        text = page.read_text()
        head, rest = text.split(mark_start, 1)
        tail = rest.split(mark_end, 1)[1] if mark_end in rest else ""
        text = head + generated.rstrip("\n") + tail
    elif page.is_file():  # a new tag: its part goes at the end of the page
        text = page.read_text().rstrip("\n") + "\n\n" + generated
    else:
        text = "# DiFuse-Net's Tables 1 and 2 on simulated data\n\nGenerated by `tools/run_paper_tables.py`.\n\n" + generated
    atomic_write_text(page, text)
    return page


def parse_args(argv=None):
    size = lambda s: tuple(int(v) for v in s.lower().split("x"))  # noqa: E731
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="work folder: data, runs, runs.json")
    ap.add_argument("--docs", type=Path, default=REPO / "docs", help="where paper_tables.md and the PNGs go")
    ap.add_argument("--train-scenes", type=int, default=48)
    ap.add_argument("--rgb-scenes", type=int, default=96, help="RGB-D scenes for the CmTL rgb stage (0: the training shard)")
    ap.add_argument("--test-scenes", type=int, default=16)
    ap.add_argument("--render-size", type=size, default=(256, 192), help="RGB render WxH; the DP grid is half of it")
    ap.add_argument("--crop", type=size, default=(64, 48), help="training crop WxH on the DP grid")
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--lam", type=float, default=30.0, help="λ of the gradient-matching term (the paper's 30)")
    ap.add_argument("--lam-delay", type=float, default=None,
                    help="fraction of each run's steps trained with λ = 0 first (TrainConfig.lam_delay; default: the trainer's)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--tables", type=int, nargs="+", default=[1, 2], choices=[1, 2])
    ap.add_argument("--rows", nargs="+", choices=list(ROWS), help="only these rows (default: every row of the tables)")
    ap.add_argument("--dp-axis", default="x", choices=("x", "y"))
    ap.add_argument("--f-number", type=float, default=0.25, help="virtual aperture of the simulator (docs/train.md)")
    ap.add_argument("--note", default="", help="a sentence written above the tables (e.g. the state of the code)")
    ap.add_argument("--tag", default="", help="name of this run's part of paper_tables.md and of its figures (several runs)")
    ap.add_argument("--tiny", action="store_true", help="smallest sizes, for an end-to-end check")
    a = ap.parse_args(argv)
    if a.tiny:
        a.train_scenes, a.rgb_scenes, a.test_scenes, a.render_size, a.crop, a.epochs = 6, 0, 3, (128, 96), (64, 48), 1
    if len(a.seeds) < 3:
        ap.error("the protocol needs at least 3 seeds")
    return a


def main(argv=None) -> None:
    import torch

    from dcdp_capture.fsutil import atomic_write_json, provenance

    a = parse_args(argv)
    torch.set_num_threads(1)
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    a.out.mkdir(parents=True, exist_ok=True)
    # runs.json and the run folders are only reused by a run with the same training settings
    settings = {k: list(v) if isinstance(v, tuple) else v for k, v in vars(a).items()
                if k in ("train_scenes", "rgb_scenes", "test_scenes", "render_size", "crop", "epochs", "batch_size", "lr",
                         "lam", "lam_delay", "dp_axis", "f_number")}
    settings_path = a.out / "settings.json"
    if settings_path.is_file() and json.loads(settings_path.read_text()) != settings:
        sys.exit(f"{a.out} holds runs made with other settings ({settings_path}); use another --out.")
    atomic_write_json(settings_path, settings)
    data = make_data(a.out, a, say)
    runs_path = a.out / "runs.json"
    runs = json.loads(runs_path.read_text()) if runs_path.is_file() else []
    done = {(r["row"], r["seed"]) for r in runs}
    wanted = list(dict.fromkeys(r for t in a.tables for r in TABLES[t][1] if not a.rows or r in a.rows))
    t_all = time.perf_counter()
    # seed-major order: a stopped run still has every row for the first seeds
    for seed in a.seeds:
        for row in wanted:
            if (row, seed) in done:
                continue
            say(f"== {row} seed {seed}")
            runs.append({**run_row(row, seed, data, a.out, a, say), "provenance": provenance()})
            atomic_write_json(runs_path, runs)
            say(f"   {row} seed {seed}: test 1-SRCC {runs[-1]['test']['one_minus_srcc']:.4f} ({runs[-1]['seconds']:.0f} s)")
    runs = [r for r in runs if r["row"] in wanted and r["seed"] in a.seeds]
    threads = os.environ.get("OMP_NUM_THREADS")  # the environment it really ran in, not the recommended one
    command = (f"OMP_NUM_THREADS={threads} " if threads else "") + ".venv/bin/python tools/run_paper_tables.py " + \
        shlex.join(argv if argv is not None else sys.argv[1:])
    a.docs.mkdir(parents=True, exist_ok=True)
    for t in a.tables:
        figure(runs, t, a.docs / figure_name(a.tag, t))
    page = write_docs(a.docs, markdown(runs, a, command, data, time.perf_counter() - t_all), a.tag)
    print(page)


if __name__ == "__main__":
    main()
