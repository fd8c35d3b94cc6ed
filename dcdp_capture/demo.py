"""``dcdp demo``: the whole pipeline on the simulated rig, with a summary checked against the truth.

capture (sim trigger) -> calibrate -> rectify -> build-gt -> train (tiny) -> eval. Every stage is the same Python
function the CLI verb calls, so the demo exercises the real code paths; each one skips work that
is already complete, so an interrupted demo resumes where it stopped. The simulator knows the exact
answer, so the summary says how close each stage came to it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .config import BoardConfig, GtConfig, SessionConfig
from .fsutil import atomic_write_json, outputs, provenance
from .progress import Say
from .session import Session
from .summary import session_summary


@dataclass(frozen=True)
class DemoConfig:
    size: tuple[int, int] = (640, 480)
    calib_views: int = 20
    scene_pairs: int = 6
    seed: int = 0
    workers: int = 2
    train_epochs: int = 2
    train_crop_wh: tuple[int, int] = (128, 96)
    stereo_model: str = GtConfig.stereo_model  # build-gt's default backend (fused: SGBM and the bundled network)


def demo_session_config(cfg: DemoConfig) -> SessionConfig:
    return SessionConfig(board=BoardConfig(cols=9, rows=6, square_mm=25.0), gt=GtConfig(stereo_model=cfg.stereo_model))


def rendered_session(root: Path, rig: Any, pairs: int, views: int, gt: GtConfig = GtConfig(), image_format: str = "png",
                     workers: int = 2, progress: Say | None = None) -> Session:
    """A simulated session rendered straight into ``root`` (no capture step: ``dcdp simulate``),
    reused as it is when ``root`` already holds ``pairs`` scene pairs and ``views`` calibration views
    (the benchmarks' cache; a half-made one is redone). ``rig`` is a ``sim.SimRigConfig``."""
    import shutil

    from .sim import simulate_session

    say = progress or (lambda _m: None)
    done = (root / "session.toml").exists() and len(Session(root).complete_pairs("scenes")) == pairs \
        and len(Session(root).complete_pairs("calib")) == views
    if not done:
        if root.exists():
            shutil.rmtree(root)
        session = Session.create(root, SessionConfig(board=BoardConfig(cols=9, rows=6, square_mm=25.0), gt=gt))
        t0 = time.perf_counter()
        simulate_session(session, pairs=pairs, calib_views=views, rig_config=rig, image_format=image_format, workers=workers)
        say(f"rendered {root.name} in {time.perf_counter() - t0:.0f} s")
    return Session(root)


def simulated_session(root: Path, rig: Any, pairs: int, views: int, gt: GtConfig = GtConfig(), workers: int = 2,
                      progress: Say | None = None) -> Session:
    """:func:`rendered_session`, calibrated with the real calibrate stage (skipped when done)."""
    from .calib.session_stage import calibrate_session

    session = rendered_session(root, rig, pairs, views, gt, workers=workers, progress=progress)
    calibrate_session(session, report=False)
    return session


def _capture(session: Session, cfg: DemoConfig, say: Say) -> dict[str, Any]:
    """Through the real capture path: the relay driver on a simulated board fires simulated phones."""
    from .capture.rig import capture_pairs

    out: dict[str, Any] = {}
    for kind, count in (("calib", cfg.calib_views), ("scenes", cfg.scene_pairs)):
        result = capture_pairs(session, kind=kind, count=count, trigger="sim", sim_size=cfg.size, sim_seed=cfg.seed, progress=say)
        out[f"{kind}_pairs"] = result.total
        out[f"{kind}_captured_now"] = len(result.captured)
    out["max_abs_sync_ms"] = session_summary(session)["max_abs_sync_offset_ms"]  # all pairs, this run or earlier
    return out


def _calibrate(session: Session, cfg: DemoConfig, say: Say) -> dict[str, Any]:
    from .calib.session_stage import calibrate_session
    from .sim import load_truth

    doc = calibrate_session(session, progress=say).document
    truth_mm = float(np.linalg.norm(load_truth(session).T_mm))
    return {
        "rms_px": round(doc["rms_px"], 4),
        "views_used": len(doc["views_used"]),
        "views_rejected": len(doc["views_rejected"]),
        "baseline_mm": round(doc["baseline_mm"], 4),
        "baseline_error_pct": round(100 * abs(doc["baseline_mm"] - truth_mm) / truth_mm, 4),
    }


def _rectify(session: Session, cfg: DemoConfig, say: Say) -> dict[str, Any]:
    from .calib.session_stage import rectify_session

    result = rectify_session(session, progress=say)
    dy = [abs(p["median_dy_px"]) for p in result.pairs]
    return {"pairs": len(result.pairs), "max_abs_median_dy_px": round(max(dy), 3) if dy else None,
            "misaligned": len(result.assessment["misaligned"]), "drift": result.assessment["drift"]}


def _build_gt(session: Session, cfg: DemoConfig, say: Say) -> dict[str, Any]:
    from .gt.build import build_session
    from .gt.truth_eval import evaluate_shards_against_truth

    summary = build_session(session, workers=cfg.workers, progress=say)
    scores = evaluate_shards_against_truth(session, [session.root / s for s in summary.shards])
    return {"built": summary.built, "shards": summary.shards, "stereo_model": summary.stereo_model, "vs_truth": scores}


def _train(session: Session, cfg: DemoConfig, say: Say) -> dict[str, Any]:
    from .difuse.trainer import TrainConfig, train

    shards = outputs(session.shards_dir, "*.h5")
    tcfg = TrainConfig(model="difuse", crop_wh=cfg.train_crop_wh, epochs=cfg.train_epochs, batch_size=2, seed=cfg.seed)
    result = train(shards, session.out_dir / "train", tcfg, progress=say)
    return {"model": "difuse", "epochs": result.epochs_done, "train_samples": result.train_samples,
            "val_samples": result.val_samples, "checkpoint": session.rel(Path(result.best_checkpoint))}


def _eval(session: Session, cfg: DemoConfig, say: Say) -> dict[str, Any]:
    from .difuse.evaluation import evaluate

    shards = outputs(session.shards_dir, "*.h5")
    result = evaluate(session.out_dir / "train" / "best.pt", shards, session.out_dir / "eval", progress=say)
    return {"samples": result.samples, "metrics": result.metrics, "metrics_json": session.rel(session.out_dir / "eval" / "metrics.json")}


STAGES: list[tuple[str, Callable[[Session, DemoConfig, Say], dict[str, Any]]]] = [
    ("capture", _capture),
    ("calibrate", _calibrate),
    ("rectify", _rectify),
    ("build-gt", _build_gt),
    ("train", _train),
    ("eval", _eval),
]


def run_demo(out_dir: Path, cfg: DemoConfig = DemoConfig(), progress: Say | None = None) -> dict[str, Any]:
    """Run every stage on a simulated session under ``out_dir``; writes out_dir/demo_summary.json."""
    say = progress or (lambda _m: None)
    out_dir = Path(out_dir)
    root = out_dir / "session"
    session = Session.open(root) if (root / "session.toml").is_file() else Session.create(root, demo_session_config(cfg))
    summary: dict[str, Any] = {"session": str(root), "size": list(cfg.size), "stages": {}}
    for name, stage in STAGES:
        say(f"== {name}")
        start = time.perf_counter()
        result = stage(session, cfg, say)
        summary["stages"][name] = {"seconds": round(time.perf_counter() - start, 1), **result}
    summary["provenance"] = provenance()
    atomic_write_json(out_dir / "demo_summary.json", summary)
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a short table (stdout)."""
    lines = [f"demo session: {summary['session']} ({summary['size'][0]}x{summary['size'][1]})"]
    for name, info in summary["stages"].items():
        details = ", ".join(f"{k}={v}" for k, v in info.items() if k != "seconds" and not isinstance(v, (dict, list)))
        lines.append(f"  {name:<10} {info['seconds']:7.1f} s  {details}")
        for key, value in info.items():
            if isinstance(value, dict):
                inner = ", ".join(f"{k}={v if not isinstance(v, float) else round(v, 3)}" for k, v in value.items())
                lines.append(f"  {'':<10} {'':>9}  {key}: {inner}")
    return "\n".join(lines)
