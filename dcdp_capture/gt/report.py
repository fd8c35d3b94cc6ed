"""out/report/build/: one figure per pair (RGB, DP, disparity, mask) and the sign-vs-exact cost."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

from ..fsutil import atomic_path, atomic_write_text
from ..session import Session

MAX_FIGURES = 24


def _pair_figure(data: Any, pair_id: str, out_png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mask = data["sample_mask"] > 0
    disp = np.where(mask, data["sample_disparity"], np.nan)
    panels = [
        ("RGB (original plane, cropped)", data["sample_rgb"], None),
        ("DP left", data["sample_dp_left"], "gray"),
        ("DP right - DP left", data["sample_dp_right"].astype(np.float32) - data["sample_dp_left"], "coolwarm"),
        ("disparity (px, masked)", disp, "turbo"),
        (f"mask ({100 * mask.mean():.1f}% valid)", mask, "gray"),
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 2.8))
    for ax, (title, img, cmap) in zip(axes, panels):
        im = ax.imshow(img, cmap=cmap)
        ax.set_title(title, fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
        if title.startswith("disparity"):
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(f"pair {pair_id}", fontsize=10)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)


def write_build_report(session: Session, ids: list[str], summary: dict[str, Any]) -> Path:
    out = session.report_dir / "build"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for n, pid in enumerate(ids):
        with np.load(session.pairs_dir / f"{pid}.npz") as data:
            valid = float((data["sample_mask"] > 0).mean())
            if n < MAX_FIGURES:
                _pair_figure(data, pid, out / f"pair_{pid}.png")
        fig = f'<img src="pair_{pid}.png" width="900">' if n < MAX_FIGURES else ""
        rows.append(f"<tr><td>{pid}</td><td>{100 * valid:.1f}%</td><td>{fig}</td></tr>")
    err = summary["sign_vs_exact_px"]
    failed = "".join(f"<li>{html.escape(p)}: {html.escape(r)}</li>" for p, r in summary["failed"].items()) or "<li>none</li>"
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>build-gt: {html.escape(session.name)}</title>
<style>body{{font-family:sans-serif;margin:2em}} td{{padding:4px 10px;vertical-align:top}}</style></head><body>
<h1>Ground truth of session {html.escape(session.name)}</h1>
<p>Stereo backend <b>{html.escape(summary['stereo_model'])}</b>, back-projection <b>{summary['backproject']}</b>,
{summary['built']} of {summary['pairs']} pairs built; shards: {', '.join(html.escape(s) for s in summary['shards'])}.</p>
<h2>Cost of the paper's sign approximation</h2>
<p>Distance between the rectified point the <i>sign</i> method finds for an original pixel and the exact one
(over the whole image): median {err['median_px']:.3f} px, 95th percentile {err['p95_px']:.3f} px, max {err['max_px']:.3f} px.
Disparity sampled that far from the right place is wrong wherever depth varies; <i>exact</i> is the default.</p>
<h2>Pairs skipped</h2><ul>{failed}</ul>
<h2>Pairs</h2><table><tr><th>pair</th><th>valid</th><th>RGB, DP, disparity, mask</th></tr>{''.join(rows)}</table>
</body></html>"""
    atomic_write_text(out / "index.html", page)
    return out / "index.html"
