"""``simulate_session``: a complete session in the contract layout, plus ``truth/``.

Calibration view i (1..M) becomes calib pair ``f"{i:04d}"``, scene i (1..N) scene pair
``f"{i:04d}"``. Every file is written atomically; a pair whose files and manifest entry are
all there is skipped, so an interrupted run resumes where it stopped (the output is
deterministic in the config, so a re-rendered pair is identical).
"""

from __future__ import annotations

import json
import os
import time
from typing import Any, Callable

import numpy as np

from ..errors import SessionError
from ..imageio import write_image
from ..locks import writes_session
from ..manifest import format_pair_id
from ..workers import worker_pool
from .rig import SimRig, SimRigConfig

_RIGS: dict[Any, SimRig] = {}  # per process: the rig (and its cached rays) is built once


def _rig(config: SimRigConfig) -> SimRig:
    if config not in _RIGS:
        _RIGS.clear()
        _RIGS[config] = SimRig(config)
    return _RIGS[config]


def _files(session: Any, kind: str, pair_id: str, ext: str) -> dict[str, str]:
    files = {side: session.rel(session.image_path(kind, side, pair_id, ext)) for side in ("left", "right")}
    if kind == "scenes":
        files.update({f"dp_{side}": session.rel(session.dp_path(pair_id, side)) for side in ("left", "right")})
    return files


def _truth_files(session: Any, kind: str, pair_id: str) -> list[str]:
    if kind == "calib":
        return [f"truth/calib/{pair_id}.json"]
    return [f"truth/scenes/{pair_id}.json", f"truth/depth/{pair_id}.npy"]


def _complete(session: Any, kind: str, pair_id: str, ext: str) -> bool:
    paths = list(_files(session, kind, pair_id, ext).values()) + _truth_files(session, kind, pair_id)
    return all((session.root / p).is_file() and (session.root / p).stat().st_size > 0 for p in paths)


def _job(root: str, config: SimRigConfig, kind: str, i: int, ext: str) -> dict[str, Any]:
    """Render and write one pair (runs in a worker process); returns its manifest details."""
    from ..session import Session

    session = Session(root)
    rig = _rig(config)
    pair_id = format_pair_id(i)
    t0 = time.perf_counter()
    if kind == "calib":
        left, right = rig.render_calib_pair(i)
        write_image(session.image_path("calib", "left", pair_id, ext), left)
        write_image(session.image_path("calib", "right", pair_id, ext), right)
        rig.write_calib_truth(session, pair_id, i)
        extra: dict[str, Any] = {}
    else:
        pair = rig.render_scene_pair(i)
        write_image(session.image_path("scenes", "left", pair_id, ext), pair.left)
        write_image(session.image_path("scenes", "right", pair_id, ext), pair.right)
        write_image(session.dp_path(pair_id, "left"), pair.dp_left)
        write_image(session.dp_path(pair_id, "right"), pair.dp_right)
        rig.write_scene_truth(session, pair_id, pair)
        extra = {"focus_m": pair.focus_m, "exposure": pair.description["exposure"]}
    return {"kind": kind, "pair_id": pair_id, "seconds": time.perf_counter() - t0, **extra}


@writes_session("simulate")
def simulate_session(session: Any, pairs: int = 20, calib_views: int = 20, rig_config: SimRigConfig | None = None,
                     image_format: str = "png", progress: Callable[[str], None] | None = None,
                     workers: int = 1, force: bool = False) -> dict[str, Any]:
    """Fill ``session`` with ``calib_views`` checkerboard pairs and ``pairs`` scene pairs.

    ``rig_config``'s board and DP settings are replaced by the session's [board] and [dp].
    Returns a JSON-able summary (counts rendered / skipped, seconds, the rig's baseline).
    """
    if image_format not in ("png", "jpg"):
        raise SessionError(f"image format '{image_format}' is not supported by the simulator (use png or jpg).")
    t0 = time.perf_counter()
    rig = SimRig.for_session(session, rig_config)
    config = rig.config
    truth_rig = session.truth_dir / "rig.json"
    same = False
    if truth_rig.is_file():
        old = json.loads(truth_rig.read_text()).get("config")
        same = old == json.loads(json.dumps(config.as_dict()))
        if not same and not force:
            raise SessionError(f"{session.root} was simulated with other settings (truth/rig.json); "
                               "use a new session, or the same options.")
    if not same or force:
        rig.write_rig_truth(session)
    manifest = session.manifest()
    jobs, skipped = [], 0
    for kind, count in (("calib", calib_views), ("scenes", pairs)):
        for i in range(1, count + 1):
            pid = format_pair_id(i)
            if not force and _complete(session, kind, pid, image_format) and pid in manifest.pairs(kind):
                skipped += 1
                continue
            jobs.append((kind, i))
    done: list[dict[str, Any]] = []

    def record(res: dict[str, Any]) -> None:
        kind, pid = res["kind"], res["pair_id"]
        with session.update_manifest() as m:
            if pid not in m.pairs(kind):
                extra = {k: res[k] for k in ("focus_m", "exposure") if k in res}
                m.add_pair(kind, pid, _files(session, kind, pid, image_format), source="sim", **extra)
        done.append(res)
        if progress:
            progress(f"simulate: {kind} {pid} ({len(done)}/{len(jobs)}, {res['seconds']:.2f} s)")

    workers = max(1, min(workers, len(jobs), os.cpu_count() or 1))
    if workers == 1:
        for kind, i in jobs:
            record(_job(str(session.root), config, kind, i, image_format))
    else:
        with worker_pool(workers) as pool:
            futures = [pool.submit(_job, str(session.root), config, kind, i, image_format) for kind, i in jobs]
            for fut in futures:
                record(fut.result())
    summary = {"session": session.name, "size": list(config.size), "seed": config.seed,
               "calib_views": calib_views, "scene_pairs": pairs, "rendered": len(done), "skipped": skipped,
               "seconds": round(time.perf_counter() - t0, 3), "workers": workers,
               "baseline_mm": float(np.linalg.norm(rig.T_m) * 1e3),
               "scene_misalign_px": config.scene_misalign_px, "truth": session.rel(session.truth_dir)}
    with session.update_manifest() as m:
        m.set_stage("simulate", "done", **{k: summary[k] for k in ("size", "seed", "calib_views", "scene_pairs")})
    return summary
