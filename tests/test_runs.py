"""The continuation rule both trainers share (runs.py)."""

from __future__ import annotations

import pytest

from dcdp_capture.errors import DcdpError
from dcdp_capture.runs import changed_settings, check_continuation


def test_only_the_defining_settings_are_compared_and_sizes_match_lists():
    stored = {"crop_wh": [64, 48], "lr": 1e-3, "steps": 10}  # JSON gives lists back
    now = {"crop_wh": (64, 48), "lr": 1e-3, "steps": 20, "alignment": "median"}
    assert changed_settings(stored, now, ("crop_wh", "lr")) == []
    assert changed_settings(stored, {**now, "lr": 2e-3}, ("crop_wh", "lr")) == ["lr"]
    # a setting a run was saved without: compared with what such runs were trained with, else skipped
    assert changed_settings(stored, now, ("alignment",)) == []
    assert changed_settings(stored, now, ("alignment",), before={"alignment": "lstsq"}) == ["alignment"]


def test_a_refusal_names_the_flag_the_stored_value_and_the_way_out(tmp_path):
    with pytest.raises(DcdpError) as info:
        check_continuation(tmp_path, {"crop_wh": [64, 48], "lr": 1e-3}, {"crop_wh": (72, 48), "lr": 1e-3}, ("crop_wh", "lr"),
                           flags={"crop_wh": "--size"})
    msg = str(info.value)
    assert str(tmp_path) in msg and "--size 64x48 (now 72x48)" in msg and "another --out" in msg
    assert "0.001" not in msg  # the unchanged setting is not named
    check_continuation(tmp_path, {"lr": 1e-3}, {"lr": 1e-3}, ("lr",))  # the same settings: no error
