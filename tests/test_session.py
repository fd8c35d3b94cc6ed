"""The session folder: naming, creation, inventory, locked manifest updates, drops."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest

from dcdp_capture.errors import ConfigError, SessionError
from dcdp_capture.imageio import write_image
from dcdp_capture.session import Session, resolve_session_path


def test_name_resolves_under_sessions_root_and_paths_stay_paths(sessions_root, tmp_path):
    assert resolve_session_path("s1") == sessions_root / "s1"
    assert resolve_session_path(str(tmp_path / "x")) == tmp_path / "x"
    assert resolve_session_path("./here") == Path("./here")


def test_create_makes_the_contract_layout(sessions_root):
    s = Session.create("s1")
    for sub in ("calib/left", "calib/right", "scenes/left", "scenes/right", "scenes/dp", "masks", "dropped", "out"):
        assert (s.root / sub).is_dir(), sub
    assert s.config.board.cols == 9  # from the root's board.toml
    assert s.manifest().data["session"] == "s1"
    assert Session.open("s1").root == s.root


def test_create_refuses_nonempty_folder_and_bad_names(sessions_root):
    Session.create("s1")
    with pytest.raises(SessionError, match="already exists and is not empty"):
        Session.create("s1")
    with pytest.raises(SessionError, match="not a usable session name"):
        Session.create(str(sessions_root / "-bad"))


def test_create_without_board_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("DCDP_SESSIONS", str(tmp_path))
    (tmp_path / "board.toml").write_text("# emptied by hand\n")  # the root's own board.toml replaces the packaged one
    with pytest.raises(ConfigError, match=r"board.toml: the \[board\] section is missing"):
        Session.create("s1")


def test_open_errors(sessions_root):
    with pytest.raises(SessionError, match="no session folder at"):
        Session.open("nope")
    (sessions_root / "plain").mkdir()
    with pytest.raises(SessionError, match="not a dcdp session"):
        Session.open("plain")


def _img() -> np.ndarray:
    return np.zeros((8, 8, 3), np.uint8)


def test_inventory_reports_missing_sides_and_dp(sessions_root):
    s = Session.create("s1")
    for i in ("0001", "0002"):
        write_image(s.image_path("calib", "left", i), _img())
    write_image(s.image_path("calib", "right", "0001"), _img())
    write_image(s.image_path("scenes", "left", "0001", "jpg"), _img())
    write_image(s.image_path("scenes", "right", "0001", "jpg"), _img())
    inv = s.inventory()
    assert inv.counts["calib/left"] == 2 and inv.counts["calib/right"] == 1
    assert inv.missing_sides == {"calib/right": ["0002"]}
    assert inv.missing_dp == ["0001"]
    assert s.complete_pairs("calib") == ["0001"]
    assert s.find_image("scenes", "left", "0001").suffix == ".jpg"


def test_drop_moves_files_never_deletes_and_never_overwrites(sessions_root):
    s = Session.create("s1")
    for take in range(2):  # the same id dropped twice (after a manual re-use) keeps both copies
        write_image(s.image_path("scenes", "left", "0001"), _img() + take)
        write_image(s.image_path("scenes", "right", "0001"), _img())
        with s.update_manifest() as m:
            if "0001" in m.used_ids("scenes"):
                m.data["dropped"] = [d for d in m.data["dropped"] if d["pair_id"] != "0001"]
            m.add_pair("scenes", "0001", {"left": "scenes/left/0001.png"})
        record = s.drop_pair("scenes", "0001", "blurred")
    assert not s.image_path("scenes", "left", "0001").exists()
    kept = sorted(p.name for p in (s.dropped_dir / "scenes").iterdir())
    assert kept == ["0001_left.1.png", "0001_left.png", "0001_right.1.png", "0001_right.png"]
    assert record["reason"] == "blurred" and record["files"]["left"].startswith("dropped/scenes/")
    with pytest.raises(SessionError, match="no scenes pair 0042"):
        s.drop_pair("scenes", "0042", "x")


def _add_pairs(root: str, worker: int, n: int) -> None:
    s = Session(Path(root))
    for k in range(n):
        with s.update_manifest() as m:
            m.add_pair("scenes", f"{worker}{k:03d}", {})


def test_concurrent_manifest_updates_lose_nothing(sessions_root):
    s = Session.create("s1")
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_add_pairs, args=(str(s.root), w, 25)) for w in (1, 2, 3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    assert len(s.manifest().pairs("scenes")) == 75


def test_a_new_session_starts_from_any_folder_with_the_packaged_defaults(tmp_path, monkeypatch, run_cli):
    """Outside the checkout, with no sessions root and no configs, `session new` and `simulate` start
    (the defaults are package data); `dcdp init` writes editable copies and never overwrites them."""
    monkeypatch.delenv("DCDP_SESSIONS", raising=False)
    monkeypatch.chdir(tmp_path)
    assert not (tmp_path / "calib_sessions").exists()
    result = run_cli("session", "new", "./s1")
    assert result.exit_code == 0, result.output
    assert Session.open(tmp_path / "s1").config.board.cols == 9
    assert run_cli("simulate", "./s1", "--pairs", "1", "--calib-views", "0", "--size", "160x120", "--workers", "1").exit_code == 0
    result = run_cli("init")
    assert result.exit_code == 0 and "written" in result.output
    board = tmp_path / "calib_sessions" / "board.toml"
    board.write_text(board.read_text().replace("cols = 9", "cols = 7"))
    assert "kept" in run_cli("init").output and "cols = 7" in board.read_text()  # an edited copy is never overwritten
    assert Session.create("s2").config.board.cols == 7  # new sessions under the root take the edited copy


def test_the_checkouts_configs_are_the_packaged_defaults():
    from dcdp_capture.session import CONFIG_FILES, DEFAULT_CONFIGS

    repo = Path(__file__).resolve().parents[1]
    for name in CONFIG_FILES:
        assert (repo / "calib_sessions" / name).read_text() == (DEFAULT_CONFIGS / name).read_text()


def test_with_config_changes_settings_in_memory_only(sessions_root):
    import dataclasses

    s = Session.create(sessions_root / "wc")
    before = s.config_path.read_bytes()
    other = s.with_config(dataclasses.replace(s.config, gt=dataclasses.replace(s.config.gt, crop_px=8)))
    assert other.config.gt.crop_px == 8 and other.root == s.root
    assert Session(s.root).config.gt.crop_px == s.config.gt.crop_px != 8
    assert s.config_path.read_bytes() == before  # session.toml untouched


def test_the_session_names_the_files_under_out(sessions_root):
    s = Session.create(sessions_root / "names")
    out = s.root / "out"
    assert (s.calibration_path, s.maps_path, s.corners_path) == (out / "calibration.json", out / "maps_full.npz", out / "corners.npz")
    assert [p.name for p in (s.rectified_dir, s.pairs_dir, s.shards_dir, s.report_dir, s.adapt_dir, s.masks_export_dir)] == [
        "rectified", "pairs", "shards", "report", "adapt", "masks_export"] and all(p.parent == out for p in (s.pairs_dir, s.adapt_dir))
