"""The calibration report: PNG figures (matplotlib, Agg) and an index.html that shows them.

Figures: corner coverage per camera, per-view RMS, a rectified calibration pair with
epipolar lines, baseline against the nominal, a table of parameters with standard
deviations, and (after ``dcdp rectify``) residual vectors and the misalignment through the
session.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..fsutil import atomic_path, atomic_write_text


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    _plt().close(fig)


def fig_coverage(path: Path, corners: dict[str, tuple[np.ndarray, np.ndarray]], image_size: tuple[int, int], calib_scale: float) -> None:
    """Corner positions of every used view, one panel per camera, in full-resolution px like the rest
    of the report (detected at ``calib_scale``: x_full = (x + 0.5) / s - 0.5, the pixel-centre rule)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    w, h = image_size
    for ax, side, idx in zip(axes, ("left", "right"), (0, 1)):
        for vid, pair in corners.items():
            c = (np.asarray(pair[idx], np.float64) + 0.5) / calib_scale - 0.5
            (line,) = ax.plot(c[:, 0], c[:, 1], ".", ms=2.5)
            hull = cv2.convexHull(c.astype(np.float32)).reshape(-1, 2)
            ax.fill(hull[:, 0], hull[:, 1], color=line.get_color(), alpha=0.06)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_aspect("equal")
        ax.set_title(f"{side} camera: corners of {len(corners)} views")
        ax.set_xlabel("x (full-resolution px)")
    _save(fig, path)


def fig_rejected(path: Path, views: list[tuple[str, str, np.ndarray | None]], max_views: int = 12) -> None:
    """Thumbnails of rejected views (left camera) with the stage and reason on each: (view id, reason, image)."""
    import textwrap

    plt = _plt()
    views = views[:max_views]
    cols = min(4, len(views))
    rows = (len(views) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.5 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (vid, reason, img) in zip(axes.ravel(), views):
        if img is not None:
            ax.imshow(img, cmap="gray")
        ax.set_title(f"view {vid}", fontsize=10, color="#b00")
        ax.text(0.5, -0.02, "\n".join(textwrap.wrap(reason, 42)[:4]), transform=ax.transAxes, ha="center", va="top", fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def fig_per_view(path: Path, per_view: dict[str, list[float]], rejected: list[dict[str, Any]]) -> None:
    plt = _plt()
    ids = list(per_view)
    vals = np.array([per_view[i] for i in ids])
    fig, ax = plt.subplots(figsize=(max(6, 0.35 * len(ids) + 2), 3.6))
    x = np.arange(len(ids))
    ax.bar(x - 0.2, vals[:, 0], 0.4, label="left")
    ax.bar(x + 0.2, vals[:, 1], 0.4, label="right")
    ax.set_xticks(x, ids, rotation=90, fontsize=7)
    ax.set_ylabel("RMS reprojection error (calibration px)")
    ax.set_title(f"per-view stereo RMS ({len(ids)} used, {len(rejected)} rejected)")
    ax.legend()
    _save(fig, path)


def fig_rectified(path: Path, left: np.ndarray, right: np.ndarray, n_lines: int = 16) -> None:
    """A rectified pair side by side with horizontal (epipolar) lines."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(12, 4.8))
    both = np.concatenate([left, right], axis=1)
    ax.imshow(both, cmap="gray" if both.ndim == 2 else None)
    h = left.shape[0]
    for y in np.linspace(0, h - 1, n_lines + 2)[1:-1]:
        ax.axhline(y, color="lime", lw=0.6)
    ax.set_title("rectified calibration pair: a board corner lies on the same line in both images")
    ax.axis("off")
    _save(fig, path)


def fig_baseline(path: Path, doc: dict[str, Any]) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 3.6))
    b, s = doc["baseline_mm"], doc.get("baseline_std_mm", 0.0)
    ax.errorbar([0], [b], yerr=[2 * s], fmt="o", capsize=6, label="calibrated (±2σ)")
    if doc.get("nominal_baseline_mm"):
        ax.axhline(doc["nominal_baseline_mm"], color="k", ls="--", label=f"nominal {doc['nominal_baseline_mm']:g} mm")
    ax.set_xticks([])
    ax.set_ylabel("baseline (mm)")
    ax.set_title(f"baseline {b:.3f} mm")
    ax.legend(fontsize=8)
    _save(fig, path)


def fig_residual_vectors(path: Path, pts: np.ndarray, dy: np.ndarray, size: tuple[int, int], title: str) -> None:
    """Vertical offsets of matched features (arrows magnified), full-res px."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 7 * size[1] / size[0] + 0.6))
    if dy.size:
        gain = 0.05 * size[1] / max(float(np.percentile(np.abs(dy), 95)), 0.05)
        q = ax.quiver(pts[:, 0], pts[:, 1], np.zeros_like(dy), -dy * gain, dy, cmap="coolwarm", angles="xy",
                      scale_units="xy", scale=1, width=0.002)
        fig.colorbar(q, ax=ax, label="dy = y_left − y_right (px)")
        ax.text(0.01, 0.01, f"arrows ×{gain:.0f}", transform=ax.transAxes, fontsize=8)
    ax.set_xlim(0, size[0])
    ax.set_ylim(size[1], 0)
    ax.set_aspect("equal")
    ax.set_title(title)
    _save(fig, path)


def fig_session_residuals(path: Path, pairs: list[dict[str, Any]], threshold: float) -> None:
    plt = _plt()
    ids = [p["pair_id"] for p in pairs]
    fig, ax = plt.subplots(figsize=(max(6, 0.3 * len(ids) + 2), 3.6))
    x = np.arange(len(ids))
    ax.errorbar(x, [p["median_dy_px"] for p in pairs], yerr=[p["mad_dy_px"] for p in pairs], fmt="o", label="median dy ± MAD")
    ax.plot(x, [p["rms_dy_px"] for p in pairs], "s", mfc="none", label="RMS dy (with match noise)")
    ax.plot(x, [p["systematic_dy_px"] for p in pairs], "^", label="systematic (affine fit)")
    ax.axhline(threshold, color="r", ls="--", lw=0.8, label=f"flag above {threshold:g} px")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xticks(x, ids, rotation=90, fontsize=7)
    ax.set_ylabel("vertical offset (full-res px)")
    ax.set_title("residual misalignment through the session")
    ax.legend(fontsize=8)
    _save(fig, path)


def _param_rows(doc: dict[str, Any]) -> list[tuple[str, str, str]]:
    rows = []
    for side in ("left", "right"):
        K, D, std = np.array(doc[f"K_{side}"]), np.array(doc[f"D_{side}"]), doc.get(f"std_{side}", {})
        vals = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
        vals.update(dict(zip(("k1", "k2", "p1", "p2", "k3"), D.ravel())))
        for name, v in vals.items():
            unit = " px" if name in ("fx", "fy", "cx", "cy") else ""
            rows.append((f"{side} {name}", f"{v:.6g}{unit}", f"{std[name]:.3g}" if name in std else "–"))
    T, Ts = doc["T"], doc.get("T_std_mm", [float("nan")] * 3)
    for i, axis in enumerate("xyz"):
        rows.append((f"T{axis}", f"{T[i]:.4f} mm", f"{Ts[i]:.3g}"))
    rows.append(("baseline", f"{doc['baseline_mm']:.4f} mm", f"{doc.get('baseline_std_mm', float('nan')):.3g}"))
    om = np.degrees(cv2.Rodrigues(np.asarray(doc["R"], np.float64))[0].ravel())
    for i, axis in enumerate("xyz"):
        rows.append((f"R (Rodrigues) {axis}", f"{om[i]:.4f}°", f"{doc.get('R_std_deg', [float('nan')] * 3)[i]:.3g}"))
    return rows


def write_index(report_dir: Path, doc: dict[str, Any], figures: list[tuple[str, str]], residuals: dict[str, Any] | None) -> Path:
    esc = html.escape
    summary = [
        ("stereo RMS", f"{doc['rms_calib_px']:.4f} px at scale {doc['calib_scale']:g} ({doc['rms_px']:.4f} full-res px)"),
        ("epipolar error", f"{doc['epipolar_error_px']:.4f} px (full resolution, mean point-to-line)"),
        ("views", f"{len(doc['views_used'])} used, {len(doc['views_rejected'])} rejected"),
        ("image size", "x".join(map(str, doc["image_size"]))),
        ("f_rect", f"{doc['f_rect_px']:.2f} px"),
    ]
    if doc.get("nominal_baseline_mm"):
        summary.append(("baseline vs nominal", f"{doc['baseline_mm']:.3f} mm vs {doc['nominal_baseline_mm']:g} mm ({doc['baseline_error_pct']:+.2f} %)"))
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>dcdp calibration report</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}td,th{padding:2px 10px;text-align:left}"
             ".warn{color:#b00;font-weight:bold}img{max-width:100%}</style></head><body>",
             "<h1>Calibration report</h1>"]
    if doc.get("swapped"):
        parts.append("<p class='warn'>Left and right look swapped: the right camera is to the LEFT of the left one (sign of T). "
                     "Check which phone's files went into calib/left.</p>")
    parts.append("<table>" + "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in summary) + "</table>")
    if doc["views_rejected"]:
        parts.append("<h2>Rejected views</h2><table><tr><th>view</th><th>stage</th><th>reason</th></tr>")
        parts += [f"<tr><td>{esc(r['view'])}</td><td>{esc(r['stage'])}</td><td>{esc(r['reason'])}</td></tr>" for r in doc["views_rejected"]]
        parts.append("</table>")
        if (report_dir / "rejected.png").exists():
            parts.append("<img src='rejected.png' alt='rejected views with their reasons'>")
    for title, name in figures:
        parts.append(f"<h2>{esc(title)}</h2><img src='{esc(name)}' alt='{esc(title)}'>")
    parts.append("<h2>Parameters (full resolution) with standard deviations</h2><table><tr><th>parameter</th><th>value</th><th>σ</th></tr>")
    parts += [f"<tr><td>{esc(a)}</td><td>{esc(b)}</td><td>{esc(c)}</td></tr>" for a, b, c in _param_rows(doc)]
    parts.append("</table><p>σ: from the Jacobian of the joint stereo solve (σ² (JᵀJ)⁻¹, independent corner noise assumed; "
                 "with refine_intrinsics = false, σ of K and D are OpenCV's per-camera ones).</p>")
    if residuals:
        a = residuals["assessment"]
        parts.append("<h2>Scene pairs: residual misalignment</h2>")
        if a["misaligned"]:
            parts.append(f"<p class='warn'>Misaligned (systematic dy > {a['max_misalignment_px']:g} px): "
                         + esc(", ".join(f"{k} ({v:.2f} px)" for k, v in a["misaligned"].items())) + "</p>")
        if a["drift"]:
            parts.append(f"<p class='warn'>Drift: the median vertical offset moves by {a['drift_px']:+.2f} px through the session; "
                         f"pairs off by more than {a['drift_threshold_px']:g} px: " + esc(", ".join(a["drift_pairs"])) + "</p>")
        parts.append("<table><tr><th>pair</th><th>matches</th><th>median dy</th><th>RMS dy</th><th>systematic dy</th><th>MAD</th></tr>")
        parts += [f"<tr><td>{p['pair_id']}</td><td>{p['n_matches']}</td><td>{p['median_dy_px']:.3f}</td>"
                  f"<td>{p['rms_dy_px']:.3f}</td><td>{p['systematic_dy_px']:.3f}</td><td>{p['mad_dy_px']:.3f}</td></tr>" for p in residuals["pairs"]]
        parts.append("</table>")
    parts.append(f"<p><small>made by {esc(str(doc.get('provenance', {}).get('command', '')))}</small></p></body></html>")
    index = report_dir / "index.html"
    atomic_write_text(index, "\n".join(parts))
    return index
