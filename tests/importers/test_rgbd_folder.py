"""`dcdp import rgbd-folder`: depth formats and scales, inverse depth, resampling, K, layout errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dcdp_capture.imageio import write_image, write_pfm
from dcdp_capture.importers import RgbdFolderOptions, import_rgbd_folder
from dcdp_capture.importers.common import ImporterError
from dcdp_capture.shards import ShardReader, verify_shard


def scene(rng, h=30, w=40):
    z = rng.uniform(0.5, 8.0, (h, w)).astype(np.float32)
    z[:3] = 0  # no reading
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8), z


def make_folder(root, fmt="npy", n=3, rng=None):
    rng = rng or np.random.default_rng(5)
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    truth = {}
    for i in range(n):
        rgb, z = scene(rng)
        stem = f"frame{i:02d}"
        write_image(root / "rgb" / f"{stem}.png", rgb)
        if fmt == "npy":
            np.save(root / "depth" / f"{stem}.npy", z)
        elif fmt == "pfm":
            write_pfm(root / "depth" / f"{stem}.pfm", z)
        elif fmt == "exr":
            assert cv2.imwrite(str(root / "depth" / f"{stem}.exr"), z)
        elif fmt == "png-mm":
            write_image(root / "depth" / f"{stem}.png", np.round(z * 1000).astype(np.uint16))
        elif fmt == "inv-npy":
            with np.errstate(divide="ignore"):
                np.save(root / "depth" / f"{stem}.npy", np.where(z > 0, 1 / np.where(z > 0, z, 1), 0).astype(np.float32))
        truth[stem] = (rgb, z)
    return root, truth


@pytest.mark.parametrize("fmt,opts", [("npy", {}), ("pfm", {}), ("exr", {}), ("png-mm", {"depth_scale": 0.001}),
                                      ("inv-npy", {"inverse": True})])
def test_formats_store_inverse_metres(tmp_path, fmt, opts):
    src, truth = make_folder(tmp_path / "src", fmt)
    summary = import_rgbd_folder(src, tmp_path / "out", RgbdFolderOptions(**opts))
    [shard] = summary["shards"]
    assert verify_shard(shard) == [] and summary["kind"] == "rgbd"
    with ShardReader(shard) as r:
        assert r.kind == "rgbd" and len(r) == 3 and r.size_hw == (30, 40) and "dp_left" not in r.arrays
        for i in range(3):
            s, (rgb, z) = r.read(i), truth[r.pair_id(i)]
            np.testing.assert_array_equal(s["rgb"], rgb)
            np.testing.assert_array_equal(s["mask"] > 0, z > 0)
            atol = 5.01e-4 if fmt == "png-mm" else 0.0  # rounded to whole millimetres
            np.testing.assert_allclose(1 / s["inv_depth"][z > 0], z[z > 0], rtol=1e-6, atol=atol)
            assert (s["inv_depth"][z == 0] == 0).all()


def test_resampling_range_intrinsics_and_confidence(tmp_path):
    src, truth = make_folder(tmp_path / "src", "npy", n=1)
    (src / "conf").mkdir()
    conf = np.full((30, 40), 200, np.uint8)
    conf[:, :10] = 0
    write_image(src / "conf" / "frame00.png", conf)
    opts = RgbdFolderOptions(confidence_dir="conf", max_depth_m=6.0, size=(20, 15), intrinsics=(50.0, 50.0, 19.5, 14.5))
    summary = import_rgbd_folder(src, tmp_path / "out", opts, name="small")
    with ShardReader(summary["shards"][0]) as r:
        s = r.read(0)
        assert r.size_hw == (15, 20) and r.attrs["K_known"]
        np.testing.assert_allclose(np.array(r.attrs["K"]), [[25, 0, 9.5], [0, 25, 7.0], [0, 0, 1]])
        z = cv2.resize(truth["frame00"][1], (20, 15), interpolation=cv2.INTER_NEAREST)
        expect = (z > 0) & (z <= 6.0) & (cv2.resize(conf, (20, 15), interpolation=cv2.INTER_NEAREST) > 0)
        np.testing.assert_array_equal(s["mask"] > 0, expect)
        np.testing.assert_allclose(s["confidence"][expect], 200 / 255, rtol=1e-3)


def test_rerun_skips_and_other_options_need_force(tmp_path):
    src, _ = make_folder(tmp_path / "src", "npy", n=2)
    out = tmp_path / "out"
    assert not import_rgbd_folder(src, out, RgbdFolderOptions())["skipped"]
    assert import_rgbd_folder(src, out, RgbdFolderOptions())["skipped"]
    with pytest.raises(ImporterError, match="exists from another import"):
        import_rgbd_folder(src, out, RgbdFolderOptions(depth_scale=2.0))
    assert not import_rgbd_folder(src, out, RgbdFolderOptions(depth_scale=2.0), force=True)["skipped"]


def test_wrong_layouts_fail_in_one_sentence(tmp_path):
    src, _ = make_folder(tmp_path / "src", "npy", n=2)
    with pytest.raises(ImporterError, match="no depth folder 'depths'"):
        import_rgbd_folder(src, tmp_path / "o", RgbdFolderOptions(depth_dir="depths"))
    (src / "depth" / "frame01.npy").rename(src / "depth" / "other.npy")
    with pytest.raises(ImporterError, match="no depth file depth/frame01"):
        import_rgbd_folder(src, tmp_path / "o", RgbdFolderOptions())
    np.save(src / "depth" / "frame01.npy", np.ones((30, 40), np.float32))
    with pytest.raises(ImporterError, match="'other' has no image"):
        import_rgbd_folder(src, tmp_path / "o", RgbdFolderOptions())
    (src / "depth" / "other.npy").unlink()
    np.save(src / "depth" / "frame01.npy", np.ones((40, 30), np.float32))  # portrait depth for a landscape image
    with pytest.raises(ImporterError, match="not the aspect ratio"):
        import_rgbd_folder(src, tmp_path / "o", RgbdFolderOptions())
    with pytest.raises(ImporterError, match="depth scale must be positive"):
        import_rgbd_folder(src, tmp_path / "o", RgbdFolderOptions(depth_scale=0))
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").glob("*.h5"))


def test_cli(tmp_path, run_cli):
    src, _ = make_folder(tmp_path / "src", "png-mm", n=2)
    result = run_cli("import", "rgbd-folder", src, "--out", tmp_path / "out", "--depth-scale", "0.001", "--intrinsics", "40,40,20,15")
    assert result.exit_code == 0, result.output
    assert "1 rgbd shard(s), 2 samples at 40x30" in result.stdout
    bad = run_cli("import", "rgbd-folder", tmp_path / "nope", "--out", tmp_path / "out")
    assert bad.exit_code == 2 and "no such folder" in bad.stderr
    bad = run_cli("import", "rgbd-folder", src, "--out", tmp_path / "o2", "--intrinsics", "1,2")
    assert bad.exit_code == 2 and "four numbers" in bad.stderr
