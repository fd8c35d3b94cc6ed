"""A session's own adaptation of the network (gt/adapt.py): cached, keyed, used by build-gt."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from dcdp_capture.config import AdaptConfig, dump_toml
from dcdp_capture.gt.adapt import network_of, spread, with_network
from dcdp_capture.gt.build import build_session
from dcdp_capture.gt.rectified import gt_backend
from dcdp_capture.session import Session
from dcdp_capture.shards import ShardReader

torch.set_num_threads(1)


def _configure(session: Session, **adapt) -> Session:
    cfg = session.config
    gt = dataclasses.replace(cfg.gt, adapt=True, stereo_model="shipped", flip_check=False)
    ad = dataclasses.replace(AdaptConfig(), **{"steps": 2, "max_pairs": 1, "batch": 1, "crop_w": 96, "crop_h": 64, **adapt})
    session.config_path.write_text(dump_toml(dataclasses.replace(cfg, gt=gt, adapt=ad)))
    return Session(session.root)


def test_spread_keeps_the_ends_and_spaces_the_rest():
    ids = [f"{i:04d}" for i in range(10)]
    assert spread(ids, 4) == ["0000", "0003", "0006", "0009"]
    assert spread(ids, 20) == ids and spread(ids, 1) == ["0000"]


def test_the_adapted_network_goes_into_a_fused_backend_with_its_rule():
    from dcdp_capture.config import GtConfig

    fused = gt_backend(GtConfig(min_texture=5.0), "fused")  # the default backend, a [gt] texture of its own
    adapted = dataclasses.replace(network_of(fused), path=None, model=network_of(fused).model)
    out = with_network(fused, adapted)
    assert type(out) is type(fused) and out.min_texture == 5.0 and network_of(out) is adapted
    assert out.name.startswith("fused(")


def test_build_gt_adapts_once_and_records_the_weights(truth_session, run_cli):
    session = _configure(truth_session)
    said = []
    first = build_session(session, progress=said.append)
    adapted = session.root / first.stereo_adapted
    assert adapted.is_file() and adapted.parent.parent == session.adapt_dir
    assert any("adapt: step 2/2" in line for line in said) and any("adapted (" in line for line in said)
    info = json.loads((adapted.parent / "adapt.json").read_text())
    assert info["pairs"] == ["0001"] and info["adapt"]["steps"] == 2 and 0 < info["proxy_share"][0] <= 1
    identity = gt_backend(session.config.gt, str(adapted)).identity  # with the session's [gt] checks
    assert first.stereo_identity == identity != gt_backend(session.config.gt, "shipped").identity
    with ShardReader(session.root / first.shards[0]) as r:
        assert r.attrs["stereo_identity"] == identity and r.attrs["stereo_adapted"] == first.stereo_adapted
        assert r.meta(0)["stereo_identity"] == identity
    # a second build reuses the adapted weights and every pair
    said.clear()
    again = build_session(session, progress=said.append)
    assert again.rebuilt_now == 0 and any("reusing" in line for line in said)
    res = run_cli("stereo", "adapt", session.root, "--json")
    assert res.exit_code == 0 and json.loads(res.stdout)["reused"] is True
    # other [adapt] settings: other weights, every pair rebuilt
    third = build_session(_configure(session, steps=3))
    assert third.stereo_adapted != first.stereo_adapted and third.rebuilt_now == 2


def test_adapt_refuses_sgbm(truth_session, run_cli):
    res = run_cli("stereo", "adapt", truth_session.root, "--model", "sgbm")
    assert res.exit_code == 2 and "needs a network" in res.output
    cfg = truth_session.config
    truth_session.config_path.write_text(dump_toml(dataclasses.replace(cfg, gt=dataclasses.replace(cfg.gt, adapt=True))))
    res = run_cli("build-gt", truth_session.root)  # the fixture's session builds with sgbm
    assert res.exit_code == 2 and "[gt] adapt needs a network backend" in res.output


@pytest.mark.parametrize("workers", [2])
def test_workers_use_the_adapted_weights(truth_session, workers):
    session = _configure(truth_session)
    one = build_session(session)
    two = build_session(session, workers=workers, force=True)
    assert two.stereo_identity == one.stereo_identity and two.rebuilt_now == 2
