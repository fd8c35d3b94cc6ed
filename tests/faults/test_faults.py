"""Fault injection, as a careful user would do it: damaged files, two writers, full disks, kills.

Every case must end with shards equal to a clean build of the settings they claim (or a clear
refusal), no traceback, no temporary file left and no process left running.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dcdp_capture.session import Session
from dcdp_capture.shards import ShardReader, verify_shard

SHARD = "out/shards/sim-000.h5"
DCDP = [sys.executable, "-c", "from dcdp_capture.cli import main; main()"]  # the console script, in this interpreter


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with ShardReader(path) as r:
        return {f"{i}:{k}": v for i in range(len(r)) for k, v in r.read(i).items()}


def _same_shard(a: Path, b: Path) -> bool:
    x, y = _arrays(a), _arrays(b)
    return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)


def _temporaries(root: Path) -> list[Path]:
    return [p for p in root.rglob(".*.tmp*")]


def _damage(path: Path, offset_kb: int = 300, kb: int = 100) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset_kb * 1024)
        fh.write(np.random.default_rng(0).integers(0, 256, kb * 1024, dtype=np.uint8).tobytes())


def test_a_damaged_shard_is_reported_and_rewritten(built_session, run_cli, tmp_path):
    shard = built_session.root / SHARD
    clean = tmp_path / "clean.h5"
    clean.write_bytes(shard.read_bytes())
    _damage(shard)
    res = run_cli("shards", "verify", shard)
    assert res.exit_code == 1 and "damaged" in res.output and "Traceback" not in res.output
    res = run_cli("train", "--data", shard, "--out", tmp_path / "run", "--epochs", 1, "--size", "128x96")
    assert res.exit_code == 2 and "damaged shard" in res.output and "Traceback" not in res.output
    res = run_cli("build-gt", built_session.root)
    assert res.exit_code == 0 and "is damaged" in res.stderr and "rewriting it" in res.stderr
    assert verify_shard(shard) == [] and _same_shard(shard, clean)


def test_force_rewrites_the_shards(built_session, run_cli):
    shard = built_session.root / SHARD
    before = shard.stat().st_mtime_ns
    res = run_cli("build-gt", built_session.root, "--force")
    assert res.exit_code == 0 and shard.stat().st_mtime_ns != before and "wrote out/shards/sim-000.h5" in res.stderr


def test_damaged_pair_files_are_rebuilt(built_session, run_cli, tmp_path):
    shard = built_session.root / SHARD
    clean = tmp_path / "clean.h5"
    clean.write_bytes(shard.read_bytes())
    pairs = built_session.pairs_dir
    (pairs / "0001.npz").write_bytes(b"")  # emptied
    data = (pairs / "0002.npz").read_bytes()
    (pairs / "0002.npz").write_bytes(data[: len(data) // 3])  # truncated
    res = run_cli("build-gt", built_session.root, "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["rebuilt_now"] == 2
    assert _same_shard(shard, clean)


def test_a_second_writer_is_refused_with_the_holders_name_and_a_killed_holder_is_not_stale(built_session, run_cli):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from dcdp_capture.locks import session_writer\n"
         "from dcdp_capture.session import Session\n"
         f"with session_writer(Session({str(built_session.root)!r}), 'build-gt'):\n    print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        res = run_cli("build-gt", built_session.root, "--force")
        assert res.exit_code == 2 and f"PID {holder.pid}" in res.output and "build-gt" in res.output
        assert "Traceback" not in res.output
    finally:
        holder.kill()
        holder.wait()
    res = run_cli("build-gt", built_session.root)  # the kernel released the dead holder's lock
    assert res.exit_code == 0, res.output


def test_a_stage_left_running_by_a_killed_run_is_repaired(built_session, run_cli):
    with built_session.update_manifest() as m:
        m.set_stage("build-gt", "running", pairs=2)
        m.set_stage("calibrate", "running")
    res = run_cli("build-gt", built_session.root)
    assert res.exit_code == 0
    stages = Session(built_session.root).manifest().data["stages"]
    assert stages["build-gt"]["status"] == "done" and stages["calibrate"]["status"] == "interrupted"


def test_temporaries_of_a_killed_run_are_removed_and_never_taken_for_outputs(built_session, run_cli):
    (built_session.pairs_dir / ".0001.k3j4h5.tmp.npz").write_bytes(b"half")
    (built_session.shards_dir / ".sim-000.x9y8z7.tmp.h5").write_bytes(b"half")
    from dcdp_capture.fsutil import outputs

    assert [p.name for p in outputs(built_session.shards_dir, "*.h5")] == ["sim-000.h5"]
    res = run_cli("build-gt", built_session.root)
    assert res.exit_code == 0 and _temporaries(built_session.root) == []


def test_a_full_disk_is_one_sentence_and_leaves_nothing_half_written(built_session, run_cli, monkeypatch):
    import dcdp_capture.gt.build as build

    real_savez = np.savez

    def full(*args, **kwargs):
        real_savez(*args, **kwargs)  # part of the file is written, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(build.np, "savez", full)
    res = run_cli("build-gt", built_session.root, "--force")
    assert res.exit_code == 2 and "No space left on device" in res.output and "Traceback" not in res.output
    assert "out/pairs/0001.npz" in res.output and _temporaries(built_session.root) == []
    monkeypatch.setattr(build.np, "savez", real_savez)
    # the shard: HDF5 would crash on a full disk, so the writer checks the room first
    import dcdp_capture.shards.writer as writer

    monkeypatch.setattr(writer.shutil, "disk_usage", lambda p: type("U", (), {"free": 10 << 20})())
    res = run_cli("build-gt", built_session.root, "--force")
    assert res.exit_code == 2 and "MB free" in res.output and "Traceback" not in res.output
    assert _temporaries(built_session.root) == [] and verify_shard(built_session.root / SHARD) == []  # the old shard is intact


def test_a_read_only_session_is_one_sentence(built_session, run_cli, monkeypatch):
    import dcdp_capture.locks as locks

    real_open = os.open

    def read_only(path, flags, *a):
        if str(path).endswith(locks.LOCK_NAME):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real_open(path, flags, *a)

    monkeypatch.setattr(locks.os, "open", read_only)
    res = run_cli("build-gt", built_session.root)
    assert res.exit_code == 2 and "is not writable" in res.output and "Traceback" not in res.output


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().split()[2] if Path(f"/proc/{pid}/stat").exists() else "X"
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc to find the workers")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_their_parent(tmp_path, sessions_root, sig):
    """`dcdp simulate --workers 2` killed while its workers render: none of them is left running."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run(DCDP + ["session", "new", str(tmp_path / "s")], check=True, capture_output=True, env=env)
    proc = subprocess.Popen(DCDP + ["simulate", str(tmp_path / "s"), "--pairs", "12", "--calib-views", "0",
                                    "--size", "640x480", "--workers", "2"], stderr=subprocess.PIPE, text=True, env=env)
    workers: list[int] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(workers) < 2:
        workers = _children(proc.pid)
        time.sleep(0.2)
    assert len(workers) >= 2, "the workers did not start"
    proc.send_signal(sig)
    proc.wait(30)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers)
    if sig == signal.SIGTERM:
        assert proc.returncode == 130 and "interrupted" in proc.stderr.read()
