"""Depth-like files in every supported format (EXR through OpenCV for real), and shard rollover."""

from __future__ import annotations

import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from dcdp_capture.imageio import write_image, write_pfm
from dcdp_capture.importers.common import ImporterError, read_confidence_file, read_depth_file, scale_K, write_shards
from dcdp_capture.shards import ShardReader


@pytest.fixture
def depth():
    return np.random.default_rng(3).uniform(0.4, 9.0, (12, 17)).astype(np.float32)


def test_npy_pfm_exr_png_read_the_same_values(tmp_path, depth):
    np.save(tmp_path / "d.npy", depth)
    write_pfm(tmp_path / "d.pfm", depth)
    assert os.environ["OPENCV_IO_ENABLE_OPENEXR"] == "1"  # set by the importer module before any EXR
    assert cv2.imwrite(str(tmp_path / "d.exr"), depth)  # a real OpenEXR file, written by OpenCV
    assert (tmp_path / "d.exr").read_bytes()[:4] == b"\x76\x2f\x31\x01"  # the OpenEXR magic number
    mm = np.round(depth * 1000).astype(np.uint16)
    write_image(tmp_path / "d.png", mm)
    for name in ("d.npy", "d.pfm", "d.exr"):
        np.testing.assert_array_equal(read_depth_file(tmp_path / name), depth)
    np.testing.assert_array_equal(read_depth_file(tmp_path / "d.png"), mm.astype(np.float32))


def test_three_channel_exr_gives_its_red_channel(tmp_path, depth):
    bgr = np.stack([depth * 0, depth * 2, depth], axis=2)  # OpenCV writes BGR: R is index 2
    cv2.imwrite(str(tmp_path / "c.exr"), bgr)
    np.testing.assert_array_equal(read_depth_file(tmp_path / "c.exr"), depth)


def test_exr_works_when_cv2_was_imported_first(tmp_path, depth):
    """The codec switch is read at the first EXR use, so importing cv2 earlier is fine."""
    cv2.imwrite(str(tmp_path / "d.exr"), depth)
    code = ("import os, cv2, sys; os.environ.pop('OPENCV_IO_ENABLE_OPENEXR', None); cv2.imread('/nonexistent.png');"
            "from dcdp_capture.importers.common import read_depth_file;"
            "print(float(read_depth_file(sys.argv[1]).sum()))")
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_IO_ENABLE_OPENEXR"}
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "d.exr")], capture_output=True, text=True, env=env, check=True)
    assert float(out.stdout.strip()) == pytest.approx(float(depth.sum()), rel=1e-6)


def test_bad_files_fail_in_one_sentence(tmp_path):
    (tmp_path / "x.npy").write_bytes(b"not numpy")
    (tmp_path / "x.exr").write_bytes(b"not exr at all")
    np.save(tmp_path / "rgb.npy", np.zeros((4, 5, 3)))
    (tmp_path / "x.bmp").write_bytes(b"BM")
    for name, words in (("x.npy", "not a readable .npy"), ("x.exr", "not a readable EXR"), ("rgb.npy", "one numeric channel"),
                        ("x.bmp", "unsupported depth file type"), ("missing.npy", "no such file")):
        with pytest.raises(ImporterError, match=words):
            read_depth_file(tmp_path / name)


def test_confidence_by_dtype_and_range(tmp_path):
    write_image(tmp_path / "c.png", np.array([[0, 65535]], dtype=np.uint16))
    np.testing.assert_allclose(read_confidence_file(tmp_path / "c.png"), [[0.0, 1.0]])
    np.save(tmp_path / "bad.npy", np.array([[0.0, 3.0]], dtype=np.float32))
    with pytest.raises(ImporterError, match=r"in \[0, 1\]"):
        read_confidence_file(tmp_path / "bad.npy")


def test_scale_K_keeps_pixel_centres():
    K = np.array([[100.0, 0, 49.5], [0, 100.0, 29.5], [0, 0, 1]])  # principal point at the centre of 100x60
    half = scale_K(K, (100, 60), (50, 30))
    np.testing.assert_allclose(half, [[50, 0, 24.5], [0, 50, 14.5], [0, 0, 1]])


def test_write_shards_rolls_over_and_removes_stale(tmp_path):
    attrs = {"source": "t", "session": "t", "K": np.zeros((3, 3)), "provenance": {}}

    def samples(n):
        for i in range(n):
            yield {"rgb": np.full((4, 6, 3), i, np.uint8), "inv_depth": np.ones((4, 6), np.float32),
                   "mask": np.ones((4, 6), np.uint8)}, f"{i:04d}", {}

    paths = write_shards(tmp_path, "n", "rgbd", (4, 6), attrs, samples(5), 2)
    assert [p.name for p in paths] == ["n-000.h5", "n-001.h5", "n-002.h5"]
    assert [len(ShardReader(p)) for p in paths] == [2, 2, 1]
    again = write_shards(tmp_path, "n", "rgbd", (4, 6), attrs, samples(3), 2)
    assert sorted(p.name for p in tmp_path.glob("n-*.h5")) == [p.name for p in again] == ["n-000.h5", "n-001.h5"]
    def failing():
        yield from samples(3)
        raise ImporterError("a bad file")

    with pytest.raises(ImporterError, match="a bad file"):
        write_shards(tmp_path, "f", "rgbd", (4, 6), attrs, failing(), 2)
    assert not list(tmp_path.glob("f-*"))  # the finished f-000.h5 went too
    with pytest.raises(ImporterError, match="no samples"):
        write_shards(tmp_path, "e", "rgbd", (4, 6), attrs, samples(0), 2)
    assert not list(tmp_path.glob("e-*"))
