"""``dcdp disparity``: disparity and trust mask of one rectified pair, by build-gt's own rules."""

from __future__ import annotations

import time
from pathlib import Path

import click

from .options import SessionType, device_option, emit_json, force_option, json_option, parse_iters, progress


@click.command()
@click.argument("left", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("right", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Disparity .npy: float32 (H, W), px, x_right = x_left - d.")
@click.option("--stereo-model", "--model", "model", default=None,
              help="'shipped' (bundled weights), 'fused' (SGBM and the network), 'sgbm' (SGBM + WLS), 'sgbm-raw', "
                   "a checkpoint PATH or 'fused:PATH' (default: [gt] stereo_model, fused).")
@click.option("--max-disp", default=256, show_default=True, type=click.IntRange(8), help="Largest disparity searched (px of LEFT).")
@click.option("--mask", "mask_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the trust mask build-gt's [gt] rules give this pair (.npy, uint8 (H, W), 1 = trusted).")
@click.option("--adapt", is_flag=True,
              help="Network only: fine-tune a copy of the weights on this pair first (SGBM's consistent matches as labels; [adapt] settings).")
@click.option("--session", "session", type=SessionType(), default=None,
              help="Take the [gt] and [adapt] settings from this session's session.toml (default: this version's defaults).")
@click.option("--scale", type=click.FloatRange(0.05, 4.0), default=None,
              help="Run the stereo at this resolution factor (default: build-gt's rule, [gt] stereo_scale / stereo_max_mpx).")
@click.option("--match-detail/--no-match-detail", default=None,
              help="Raise the stereo scale (up to 2x) while LEFT is sharper per pixel than the network's training data "
              "(default: [gt] match_detail, on).")
@click.option("--row-align/--no-row-align", default=None,
              help="Measure the pair's residual vertical offset and take it out of RIGHT first (default: [gt] row_align, on).")
@click.option("--flip-check/--no-flip-check", default=None,
              help="Network: one more pass on the pair upside down (default: [gt] flip_check, on).")
@device_option("torch device for the network (cpu, cuda, ...).")
@click.option("--iters", default=None, metavar="N8,N4[,N2]",
              help="Network only: refinement steps at 1/8, 1/4 and 1/2 (default: the checkpoint's, 8,4,3 shipped; N2 = 0 skips the 1/2 level).")
@click.option("--png", "png", type=click.Path(dir_okay=False, path_type=Path), help="Also write a colour PNG of the disparity.")
@click.option("--confidence", "conf_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the confidence (.npy, float32 in [0, 1]).")
@force_option
@json_option
def disparity(left, right, out, model, max_disp, mask_path, adapt, session, scale, match_detail, row_align, flip_check, device, iters,
              png, conf_path, force, as_json):
    """Dense disparity of the rectified pair LEFT RIGHT (left is the reference), as build-gt computes it.

    \b
    Example:
      dcdp disparity L.png R.png --out d.npy --mask m.npy --session s1
    """
    import dataclasses

    import numpy as np

    from ..config import AdaptConfig, GtConfig
    from ..fsutil import atomic_path, atomic_write_json, provenance
    from ..gt.adapt import adapt_to_pair, network_of
    from ..gt.rectified import gt_backend, is_learned, stereo_inputs, stereo_on
    from ..imageio import read_image, write_image
    from ..stereo.plots import disparity_colour

    wanted = [p for p in (out, png, conf_path, mask_path) if p is not None]
    if not force and all(p.exists() for p in wanted) and _valid_npy(out):
        progress(f"{out} exists; skipped (use --force to redo)")
        return
    gt = session.config.gt if session is not None else GtConfig()
    adapt_cfg = session.config.adapt if session is not None else AdaptConfig()
    if scale is not None and match_detail:  # only when asked for by name: it is on by default
        raise click.UsageError("--scale and --match-detail both set the stereo scale; give one.")
    overrides = {"row_align": row_align, "flip_check": flip_check, "match_detail": match_detail}
    if scale is not None:  # the scale asked for, as given
        overrides.update(stereo_scale=scale, stereo_max_mpx=0.0, match_detail=False)
    gt = dataclasses.replace(gt, **{k: v for k, v in overrides.items() if v is not None})
    model = model or gt.stereo_model
    is_sgbm = model in ("sgbm", "sgbm-raw")
    if is_sgbm and (flip_check or adapt or iters or match_detail):
        named = "flip-check" if flip_check else "adapt" if adapt else "iters" if iters else "match-detail"
        raise click.UsageError(f"--{named} applies to the network, not to SGBM.")
    left_img, right_img = read_image(left), read_image(right)
    backend = gt_backend(gt, model, device, iters=parse_iters(iters) if iters else None)
    t0 = time.time()
    inputs = stereo_inputs(left_img, right_img, gt, max_disp_px=max_disp, learned=is_learned(backend))
    if adapt:
        backend = adapt_to_pair(backend, inputs, adapt_cfg, progress=progress)
    result = stereo_on(inputs, backend, gt)
    seconds = time.time() - t0
    disp = result.disparity
    with atomic_path(out) as tmp:
        np.save(tmp, disp.astype(np.float32))
    if conf_path is not None:
        with atomic_path(conf_path) as tmp:
            np.save(tmp, result.confidence.astype(np.float32))
    if mask_path is not None:
        with atomic_path(mask_path) as tmp:
            np.save(tmp, result.trusted.astype(np.uint8))
    if png is not None:
        write_image(png, disparity_colour(disp, max_disp=None))
    h, w = disp.shape
    steps = getattr(network_of(backend), "iters", None)  # None: the checkpoint's own counts (and for SGBM)
    ro = result.row_offset
    info = {"out": str(out), "model": backend.name, "identity": backend.identity, "size": [w, h], "max_disp": max_disp,
            "stereo_scale": result.scale, "detail_raised": result.detail_raised, "iters": list(steps) if steps else None,
            "flip_check": gt.flip_check and not is_sgbm,
            "adapted": adapt, "row_offset": ro.as_dict() if ro else None, "seconds": round(seconds, 3),
            "disp_min_px": float(disp.min()), "disp_max_px": float(disp.max()),
            "mean_confidence": float(result.confidence.mean()), "trusted_fraction": round(result.trusted_fraction, 4),
            "gt": dataclasses.asdict(gt)}
    atomic_write_json(out.with_name(out.name + ".json"),
                      {**info, "provenance": provenance({"left": left, "right": right})})
    aligned = f", rows aligned ({ro.coef[0]:+.2f} px)" if ro and ro.applied else ""
    why = " (detail)" if result.detail_raised else ""
    progress(f"{backend.name}: {w}x{h} at stereo scale {result.scale:g}{why}{aligned} in {seconds:.1f} s, disparity "
             f"{info['disp_min_px']:.1f}..{info['disp_max_px']:.1f} px, {100 * result.trusted_fraction:.1f}% trusted")
    if as_json:
        emit_json(info)
    else:
        click.echo(str(Path(out).resolve()))


def _valid_npy(path: Path) -> bool:
    import numpy as np

    try:
        d = np.load(path, mmap_mode="r")
        return d.ndim == 2 and d.dtype == np.float32
    except (OSError, ValueError):
        return False
