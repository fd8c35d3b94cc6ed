"""Clock offsets over (fake) adb and pairing by corrected capture time."""

from __future__ import annotations

import pytest

from dcdp_capture.capture.adb import Adb
from dcdp_capture.capture.sim.phone import FakePhone, PhoneSpec
from dcdp_capture.capture.sync import ClockOffset, measure_offset, pair_by_time, residual_ms, to_host_ns


@pytest.mark.parametrize("skew_ms", [-1834.2, 0.0, 612.9])
def test_measured_offset_is_within_half_the_round_trip(fake_adb_env, skew_ms):
    FakePhone.create(fake_adb_env, PhoneSpec("P", skew_ms=skew_ms, tz_offset_min=60))
    off = measure_offset(Adb(), "P", "left", samples=3)
    # the error bound of a round-trip estimate: the phone read its clock somewhere in [t0, t1]
    assert abs(off.offset_ms - skew_ms) <= off.rtt_ms / 2 + 0.01
    assert off.tz_offset_min == 60 and off.samples == 3


def test_correction_and_residual():
    off = ClockOffset("left", "P", offset_ms=250.0, rtt_ms=4.0, samples=3)
    assert to_host_ns(1_000_250_000_000, off) == 1_000_000_000_000
    assert residual_ms(1_000_012_000_000, 1_000_000_000_000) == pytest.approx(12.0)


def test_pair_by_time_matches_nearest_and_leaves_strays():
    left = [100, 1_000, 5_000]
    right = [1_010, 120, 9_000]
    ms = 1_000_000
    pairs, rest_l, rest_r = pair_by_time([t * ms for t in left], [t * ms for t in right], lambda t: t, window_ms=50)
    assert pairs == [(100 * ms, 120 * ms), (1_000 * ms, 1_010 * ms)]
    assert rest_l == [5_000 * ms] and rest_r == [9_000 * ms]


def test_pair_by_time_uses_each_photo_once():
    pairs, rest_l, rest_r = pair_by_time([0, 10], [5], lambda t: t, window_ms=1)
    assert len(pairs) == 1 and len(rest_l) == 1 and rest_r == []
