"""``dcdp disparity``: disparity of one rectified pair (network or SGBM + WLS)."""

from __future__ import annotations

import time
from pathlib import Path

import click

from .options import emit_json, force_option, json_option, parse_iters, progress


@click.command()
@click.argument("left", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("right", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Disparity .npy: float32 (H, W), px, x_right = x_left - d.")
@click.option("--model", default="shipped", show_default=True,
              help="'shipped' (bundled weights), 'sgbm' (OpenCV SGBM + WLS), 'sgbm-raw', or a checkpoint PATH.")
@click.option("--max-disp", default=256, show_default=True, type=click.IntRange(8), help="Largest disparity searched (px).")
@click.option("--device", default="cpu", show_default=True, help="torch device for the network (cpu, cuda, ...).")
@click.option("--iters", default=None, metavar="N8,N4[,N2]",
              help="Network only: refinement steps at 1/8, 1/4 and 1/2 (default: the checkpoint's, 8,4,3 shipped; N2 = 0 skips the 1/2 level).")
@click.option("--flip-check", is_flag=True,
              help="Network only: one more pass on the pair upside down; mean disparity, and their disagreement counts in the confidence.")
@click.option("--png", "png", type=click.Path(dir_okay=False, path_type=Path), help="Also write a colour PNG of the disparity.")
@click.option("--confidence", "conf_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the left-right confidence (.npy, float32 in [0, 1]).")
@force_option
@json_option
def disparity(left, right, out, model, max_disp, device, iters, flip_check, png, conf_path, force, as_json):
    """Dense disparity of the rectified pair LEFT RIGHT (left is the reference)."""
    import numpy as np

    from ..fsutil import atomic_path, atomic_write_json, provenance
    from ..imageio import read_image, write_image
    from ..stereo.backends import get_backend
    from ..stereo.plots import disparity_colour

    wanted = [p for p in (out, png, conf_path) if p is not None]
    if not force and all(p.exists() for p in wanted) and _valid_npy(out):
        progress(f"{out} exists; skipped (use --force to redo)")
        return
    left_img, right_img = read_image(left), read_image(right)
    if flip_check and model in ("sgbm", "sgbm-raw"):
        raise click.UsageError("--flip-check applies to the network, not to SGBM.")
    backend = get_backend(model, device=device, iters=parse_iters(iters) if iters else None, flip_check=flip_check)
    t0 = time.time()
    disp, conf = backend.disparity(left_img, right_img, max_disp)
    seconds = time.time() - t0
    with atomic_path(out) as tmp:
        np.save(tmp, disp.astype(np.float32))
    if conf_path is not None:
        with atomic_path(conf_path) as tmp:
            np.save(tmp, conf.astype(np.float32))
    if png is not None:
        write_image(png, disparity_colour(disp, max_disp=None))
    h, w = disp.shape
    steps = getattr(backend, "iters", None)  # None: the checkpoint's own counts (and for SGBM)
    info = {"out": str(out), "model": backend.name, "size": [w, h], "max_disp": max_disp,
            "iters": list(steps) if steps else None, "flip_check": flip_check, "seconds": round(seconds, 3),
            "disp_min_px": float(disp.min()), "disp_max_px": float(disp.max()),
            "mean_confidence": float(conf.mean()) if conf is not None else None}
    atomic_write_json(out.with_name(out.name + ".json"),
                      {**info, "provenance": provenance({"left": left, "right": right})})
    progress(f"{backend.name}: {w}x{h} in {seconds:.1f} s, disparity {info['disp_min_px']:.1f}..{info['disp_max_px']:.1f} px")
    if as_json:
        emit_json(info)
    else:
        click.echo(str(out))


def _valid_npy(path: Path) -> bool:
    import numpy as np

    try:
        d = np.load(path, mmap_mode="r")
        return d.ndim == 2 and d.dtype == np.float32
    except (OSError, ValueError):
        return False
