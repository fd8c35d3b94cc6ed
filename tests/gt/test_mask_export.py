"""dcdp masks export: overlays at the left image's full resolution, a contact sheet; round trip with import."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcdp_capture.errors import SessionError
from dcdp_capture.gt.mask_export import export_masks, full_res_lookup
from dcdp_capture.gt.masks import import_masks
from dcdp_capture.imageio import read_image, read_rgb8, write_image

W, H = 640, 480


def test_full_res_lookup_follows_the_pixel_centre_rule():
    rows, cols = full_res_lookup((200, 280), 20, (W, H))  # DP grid 320x240 (s = 0.5), crop 20
    assert cols[40] == 0 and cols[41] == 0 and cols[42] == 1  # x_out = (u + 0.5)·0.5 − 0.5 − 20
    assert cols[39] == -1 and cols[599] == 279 and cols[600] == -1
    assert rows[40] == 0 and rows[439] == 199 and rows[440] == -1


def test_export_writes_full_resolution_overlays_and_a_contact_sheet(built_session, tmp_path):
    write_image(built_session.mask_path("0002"), np.pad(np.full((100, 100), 255, np.uint8), ((200, 180), (300, 240))))
    out = tmp_path / "export"
    summary = export_masks(built_session, out)
    assert summary["pairs"] == ["0001", "0002"] and summary["written"] == 2
    left = read_rgb8(built_session.find_image("scenes", "left", "0001")).astype(int)
    ov = read_rgb8(out / "0001_overlay.png").astype(int)
    assert ov.shape == left.shape  # full, uncropped left resolution
    assert (ov[:40] <= 0.35 * left[:40] + 1).all()  # the crop border: darkened
    with np.load(built_session.pairs_dir / "0001.npz") as data:
        mask = data["sample_mask"] > 0
    rows, cols = full_res_lookup(mask.shape, 20, (W, H))
    inside = np.zeros((H, W), bool)
    inside[np.ix_(rows >= 0, cols >= 0)] = True
    gt = inside & mask[np.ix_(np.clip(rows, 0, None), np.clip(cols, 0, None))]
    assert (ov[gt] != left[gt]).any(axis=1).mean() > 0.9  # tinted where there is ground truth
    assert (ov[inside & ~gt] == left[inside & ~gt]).all()  # photo as it is elsewhere in the crop
    ov2 = read_rgb8(out / "0002_overlay.png").astype(int)
    left2 = read_rgb8(built_session.find_image("scenes", "left", "0002")).astype(int)
    patch = (ov2[200:300, 300:400] - 0.5 * left2[200:300, 300:400])
    assert np.allclose(patch[..., 0], 127.5, atol=1) and np.allclose(patch[..., 1], 0, atol=1)  # magenta: masked already
    sheet = read_image(out / "contact_sheet.png")
    assert sheet.ndim == 3 and sheet.shape[1] > 300
    record = json.loads((out / "export.json").read_text())
    assert set(record["pairs"]) == {"0001", "0002"} and record["pairs"]["0001"]["size"] == [W, H] and "provenance" in record
    assert export_masks(built_session, out)["written"] == 0  # nothing changed
    write_image(built_session.mask_path("0001"), np.zeros((H, W), np.uint8))
    assert export_masks(built_session, out)["written"] == 1  # a new mask: that overlay again


def test_masks_drawn_in_the_export_folder_import_and_overlays_are_ignored(run_cli, built_session):
    result = run_cli("masks", "export", str(built_session.root), "--json")
    assert result.exit_code == 0, result.output
    out = built_session.root / json.loads(result.stdout)["out"]
    assert out == built_session.masks_export_dir
    ov = read_rgb8(out / "0001_overlay.png")
    drawn = np.zeros((H, W, 4), np.uint8)  # strokes on a transparent layer above the overlay
    drawn[100:150, 200:260] = (255, 0, 0, 255)
    write_image(out / "0001_mask.png", drawn)
    summary = import_masks(built_session, out)
    assert summary["imported"] == ["0001"] and "0001_overlay.png" in summary["ignored"] and "contact_sheet.png" in summary["ignored"]
    mask = read_image(built_session.mask_path("0001"))
    assert mask.shape == ov.shape[:2] and (mask > 0).sum() == 50 * 60 and mask[100:150, 200:260].all()


def test_export_needs_a_build(run_cli, truth_session):
    with pytest.raises(SessionError, match="no built pairs"):
        export_masks(truth_session)
    result = run_cli("masks", "export", str(truth_session.root))
    assert result.exit_code == 2 and "run `dcdp build-gt` first" in result.stderr
