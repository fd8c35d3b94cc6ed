"""The stereo network adapted to real pairs: a whole session (`dcdp stereo adapt`, build-gt's
``[gt] adapt``) or one rectified pair (`dcdp disparity --adapt`, test-time adaptation).

Both prepare each pair exactly as build-gt runs stereo on it (gt/rectified.py: rows aligned, the
stereo scale), label it with SGBM's left-right-consistent disparities and fine-tune a copy of the
weights (stereo/adapt.py). A session's adapted weights are cached under
``out/adapt/<key>/model.pt``, where the key is a hash of the base weights, the chosen pairs' files,
the calibration, the ``[adapt]`` settings and the ``[gt]`` settings that shape the stereo inputs;
the folder also holds ``state.pt`` (resume) and ``adapt.json`` (what was done, provenance).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

from ..config import AdaptConfig, GtConfig, gt_keyed
from ..errors import SessionError
from ..fsutil import atomic_write_json, provenance, sha256_file
from ..imageio import read_rgb8
from ..locks import writes_session
from ..progress import Say
from ..session import Session
from ..stereo.adapt import AdaptPair, adapt, proxy_labels
from ..stereo.backends import DisparityBackend, NetworkBackend
from .pair import load_geometry
from .rectified import StereoInputs, stereo_inputs

# the [gt] keys that change what the network is adapted on
GT_KEYS = ("stereo_scale", "stereo_max_mpx", "stereo_max_scale", "match_detail", "row_align", "row_align_min_px", "min_depth_m")


@dataclass(frozen=True)
class AdaptResult:
    path: Path  # the adapted weights (a dcdp stereo checkpoint)
    key: str
    pairs: list[str]
    reused: bool  # found in the cache, nothing trained now
    seconds: float


def network_of(backend: DisparityBackend) -> NetworkBackend | None:
    """The network inside a backend (itself, or a fused backend's), None for SGBM."""
    if isinstance(backend, NetworkBackend):
        return backend
    return getattr(backend, "network", None)


def with_network(backend: DisparityBackend, network: NetworkBackend) -> DisparityBackend:
    """The same kind of backend around another network."""
    if isinstance(backend, NetworkBackend):
        return network
    return dataclasses.replace(backend, network=network)


def spread(ids: list[str], n: int) -> list[str]:
    """At most ``n`` of ``ids``, evenly spread over the list (the first and the last included)."""
    if len(ids) <= n:
        return list(ids)
    step = (len(ids) - 1) / (n - 1) if n > 1 else 0
    return [ids[round(i * step)] for i in range(n)]


def adapt_pair(inputs: StereoInputs) -> AdaptPair:
    """Proxy labels for one prepared pair."""
    proxy, valid = proxy_labels(inputs.left, inputs.right, inputs.max_disp)
    return AdaptPair(inputs.left, inputs.right, proxy, valid)


def adapt_to_pair(backend: DisparityBackend, inputs: StereoInputs, cfg: AdaptConfig, progress: Say | None = None) -> DisparityBackend:
    """Test-time adaptation: ``backend`` with its network fine-tuned on this one prepared pair (no truth used)."""
    net = network_of(backend)
    if net is None:
        raise SessionError("adaptation needs a network backend (shipped, fused or a checkpoint), not SGBM.")
    model = adapt(copy.deepcopy(net.model), [adapt_pair(inputs)], cfg, max_disp=inputs.max_disp, device=net.device,
                  progress=progress)
    return with_network(backend, dataclasses.replace(net, path=None, model=model))


def _adapt_key(session: Session, base: NetworkBackend, ids: list[str], cfg: AdaptConfig, gt: GtConfig) -> str:
    files = {pid: [sha256_file(session.find_image("scenes", side, pid)) for side in ("left", "right")] for pid in ids}
    record = {
        "base": f"{base.model.cfg.name}:{base.weights_sha256}",
        "pairs": files,
        "calibration": sha256_file(session.calibration_path),
        "adapt": dataclasses.asdict(cfg),
        "gt": gt_keyed(gt, GT_KEYS),
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


@writes_session("stereo adapt")
def adapt_session(
    session: Session,
    base: NetworkBackend,
    ids: list[str],
    *,
    force: bool = False,
    progress: Say | None = None,
) -> AdaptResult:
    """Adapt ``base``'s network to the scene pairs ``ids`` of ``session`` (at most [adapt] max_pairs of
    them, evenly spread); cached and resumable (module docstring)."""
    from ..stereo.checkpoint import save_checkpoint

    say = progress or (lambda _m: None)
    cfg, gt = session.config.adapt, session.config.gt
    chosen = spread(ids, cfg.max_pairs)
    if not chosen:
        raise SessionError(f"{session.root} has no complete scene pairs to adapt the network on.")
    key = _adapt_key(session, base, chosen, cfg, gt)
    folder = session.adapt_dir / key[:16]
    path = folder / "model.pt"
    if path.is_file() and not force:
        say(f"adapt: reusing {session.rel(path)} (same weights, pairs and settings)")
        return AdaptResult(path, key, chosen, True, 0.0)
    t0 = time.time()
    if force and (folder / "state.pt").exists():
        (folder / "state.pt").unlink()
    geometry = load_geometry(session)
    max_disp_px = geometry.max_disparity_px(gt.min_depth_m)
    pairs = []
    for n, pid in enumerate(chosen, 1):
        left, right = (read_rgb8(session.find_image("scenes", side, pid)) for side in ("left", "right"))
        rect_l, rect_r = geometry.rectify(left, right)
        inputs = stereo_inputs(rect_l, rect_r, gt, max_disp_px=max_disp_px, row_align_scale=session.config.calibration.residual_scale)
        pairs.append(adapt_pair(inputs))
        say(f"adapt: [{n}/{len(chosen)}] pair {pid}: {100 * pairs[-1].valid.mean():.0f}% of pixels labelled by SGBM")
    folder.mkdir(parents=True, exist_ok=True)
    model = adapt(copy.deepcopy(base.model), pairs, cfg, max_disp=inputs.max_disp, device=base.device,
                  state_path=folder / "state.pt", progress=say)
    info = {"key": key, "base": base.identity, "pairs": chosen, "adapt": dataclasses.asdict(cfg),
            "gt": gt_keyed(gt, GT_KEYS), "stereo_scale": inputs.scale, "max_disp_small_px": inputs.max_disp,
            "proxy_share": [round(float(p.valid.mean()), 4) for p in pairs], "seconds": round(time.time() - t0, 1)}
    save_checkpoint(path, model, adapted=info, provenance=provenance({"calibration": session.calibration_path}))
    atomic_write_json(folder / "adapt.json", {**info, "provenance": provenance()})
    say(f"adapt: wrote {session.rel(path)} in {info['seconds']:.0f} s")
    return AdaptResult(path, key, chosen, False, time.time() - t0)


def adapt_backend(session: Session, backend: DisparityBackend, ids: list[str], *, force: bool = False,
                  progress: Say | None = None) -> tuple[DisparityBackend, AdaptResult]:
    """``backend`` with its network adapted to the session's pairs ``ids`` (cached: adapt_session)."""
    net = network_of(backend)
    if net is None:
        raise SessionError("[gt] adapt needs a network backend (shipped, fused or a checkpoint), not SGBM.")
    result = adapt_session(session, net, ids, force=force, progress=progress)
    return with_network(backend, dataclasses.replace(net, path=result.path, model=None)), result


def backend_spec(backend: DisparityBackend, weights: Path) -> str:
    """The get_backend spec of ``backend`` with its network's weights at ``weights`` (for worker processes)."""
    return str(weights) if isinstance(backend, NetworkBackend) else f"fused:{weights}"
