"""Capture times from EXIF (written by Pillow, read by exifread), and the file-time fallback."""

from __future__ import annotations

import datetime as dt
import os

import numpy as np
from PIL import Image

from dcdp_capture.capture.phototime import parse_utc_offset, photo_time
from dcdp_capture.capture.sim.phone import EXIF_IFD, TAG_DATETIME_ORIGINAL, TAG_OFFSET_TIME_ORIGINAL, TAG_SUBSEC_TIME_ORIGINAL


def _jpeg(path, stamp: str | None, subsec: str | None = None, offset: str | None = None, orientation: int = 1):
    exif = Image.Exif()
    exif[0x0112] = orientation
    sub = exif.get_ifd(EXIF_IFD)
    if stamp:
        sub[TAG_DATETIME_ORIGINAL] = stamp
    if subsec:
        sub[TAG_SUBSEC_TIME_ORIGINAL] = subsec
    if offset:
        sub[TAG_OFFSET_TIME_ORIGINAL] = offset
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(path, "JPEG", exif=exif)
    return path


def _ns(y, mo, d, h, mi, s, ms, offset_min):
    tz = dt.timezone(dt.timedelta(minutes=offset_min))
    return int(dt.datetime(y, mo, d, h, mi, s, tzinfo=tz).timestamp()) * 10**9 + ms * 10**6


def test_exif_time_with_subseconds_and_offset(tmp_path):
    t = photo_time(_jpeg(tmp_path / "a.jpg", "2026:03:04 10:20:30", "047", "+02:00"))
    assert t.source == "exif" and t.phone_ns == _ns(2026, 3, 4, 10, 20, 30, 47, 120) and t.orientation == 1


def test_subsec_digits_are_a_decimal_fraction(tmp_path):
    t = photo_time(_jpeg(tmp_path / "a.jpg", "2026:03:04 10:20:30", "5", "+00:00"))
    assert t.phone_ns == _ns(2026, 3, 4, 10, 20, 30, 500, 0)


def test_without_offset_tag_the_phone_zone_is_used(tmp_path):
    t = photo_time(_jpeg(tmp_path / "a.jpg", "2026:03:04 10:20:30", "100"), phone_tz_min=-300)
    assert t.phone_ns == _ns(2026, 3, 4, 10, 20, 30, 100, -300)


def test_no_exif_falls_back_to_file_time(tmp_path):
    path = _jpeg(tmp_path / "a.jpg", None)
    os.utime(path, ns=(1_700_000_000_123_000_000, 1_700_000_000_123_000_000))
    t = photo_time(path)
    assert t.source == "file" and t.phone_ns == 1_700_000_000_123_000_000


def test_orientation_is_reported(tmp_path):
    assert photo_time(_jpeg(tmp_path / "a.jpg", "2026:03:04 10:20:30", orientation=6)).orientation == 6


def test_parse_utc_offset():
    assert parse_utc_offset("+05:30") == 330 and parse_utc_offset("-0800") == -480
    assert parse_utc_offset("") is None and parse_utc_offset("junk") is None
