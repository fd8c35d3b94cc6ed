"""``dcdp shards verify|show``: check and inspect dataset shards."""

from __future__ import annotations

from pathlib import Path

import click

from .options import emit_json, expand_shards, json_option

# shard files or folders of them (SESSION/out/shards)
shard_paths = click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path),
                             callback=lambda ctx, param, value: tuple(expand_shards(value, "PATH")))


@click.group()
def shards() -> None:
    """Check and inspect HDF5 dataset shards."""


@shards.command("verify")
@shard_paths
@json_option
def verify(paths: tuple[Path, ...], as_json: bool) -> None:
    """Schema, shapes, NaNs and empty masks; exit 1 if any shard has a problem.

    \b
    Example:
      dcdp shards verify s1/out/shards
    """
    from ..shards import verify_shard

    report = {str(p): verify_shard(p) for p in paths}
    if as_json:
        emit_json(report)
    else:
        for path, problems in report.items():
            click.echo(f"{path}: {'ok' if not problems else f'{len(problems)} problem(s)'}")
            for problem in problems:
                click.echo(f"  {problem}")
    if any(report.values()):
        raise SystemExit(1)


@shards.command("show")
@shard_paths
@click.option("--preview", "preview_png", type=click.Path(dir_okay=False, path_type=Path), help="Write a preview PNG of the first shard.")
@json_option
def show(paths: tuple[Path, ...], preview_png: Path | None, as_json: bool) -> None:
    """Counts, sizes, attributes; optionally a preview PNG."""
    from ..shards import ShardReader
    from ..shards.preview import write_preview

    info = []
    for path in paths:
        with ShardReader(path) as reader:
            attrs = reader.attrs
            h, w = reader.size_hw
            info.append(
                {
                    "path": str(path),
                    "kind": reader.kind,
                    "samples": len(reader),
                    "size": [w, h],
                    "arrays": list(reader.arrays),
                    "file_mb": round(path.stat().st_size / 1e6, 2),
                    "attrs": {k: v for k, v in attrs.items() if k != "provenance"},
                }
            )
            if preview_png and path == paths[0]:
                write_preview(reader, preview_png)
                click.echo(f"wrote {preview_png}", err=True)
    if as_json:
        emit_json(info)
        return
    for item in info:
        click.echo(
            f"{item['path']}: {item['kind']}, {item['samples']} samples of {item['size'][0]}x{item['size'][1]}, "
            f"{item['file_mb']} MB; arrays {', '.join(item['arrays'])}"
        )
    click.echo(f"total: {sum(i['samples'] for i in info)} samples in {len(info)} shard(s)")
