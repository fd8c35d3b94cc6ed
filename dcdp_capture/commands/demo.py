"""``dcdp demo``: the pipeline end to end on the simulated rig (no hardware, no downloads)."""

from __future__ import annotations

from pathlib import Path

import click

from ..config import GtConfig
from .options import emit_json, json_option, progress, size_option


@click.command()
@click.option("--out", "out_dir", default="demo_out", show_default=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the demo session and its summary.")
@size_option("640x480", "Image size of the simulated phones.")
@click.option("--calib-views", default=20, show_default=True, type=click.IntRange(6, 200), help="Checkerboard pairs to capture.")
@click.option("--pairs", default=6, show_default=True, type=click.IntRange(1, 500), help="Scene pairs to capture.")
@click.option("--seed", default=0, show_default=True, help="Seed of the simulated rig and scenes.")
@click.option("--train-epochs", default=2, show_default=True, type=click.IntRange(1, 1000), help="Epochs of the tiny DiFuse-Net run.")
@click.option("--workers", default=2, show_default=True, type=click.IntRange(1, 64), help="Processes for the parallel stages.")
@click.option("--stereo-model", default=GtConfig.stereo_model, show_default=True,
              help="build-gt's disparity backend: fused (SGBM and the bundled network), shipped (the network alone), sgbm, "
                   "or a checkpoint PATH.")
@json_option
def demo(out_dir: Path, size: tuple[int, int], calib_views: int, pairs: int, seed: int, train_epochs: int, workers: int,
         stereo_model: str, as_json: bool) -> None:
    """Simulate a rig session and run every stage on it; re-running resumes.

    \b
    Example:
      dcdp demo --out demo_out
    """
    from ..demo import DemoConfig, format_summary, run_demo

    cfg = DemoConfig(size=size, calib_views=calib_views, scene_pairs=pairs, seed=seed, workers=workers, train_epochs=train_epochs,
                     stereo_model=stereo_model)
    summary = run_demo(out_dir, cfg, progress=progress)
    if as_json:
        emit_json(summary)
    else:
        click.echo(format_summary(summary))
        click.echo(f"summary: {(out_dir / 'demo_summary.json').resolve()}")
