"""Files replaced atomically, and the run's secrets private from the first byte."""
from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from scc import atomic
from tests.conftest import CONFIGS
from tests.test_sil_endpoints import write_secrets


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_a_private_file_is_0600_whatever_the_umask_and_others_follow_it(tmp_path):
    old = os.umask(0o022)
    try:
        atomic.write_text(tmp_path / "key", "secret", private=True)
        atomic.write_text(tmp_path / "metrics.json", "{}")
    finally:
        os.umask(old)
    assert mode(tmp_path / "key") == 0o600 and (tmp_path / "key").read_text() == "secret"
    assert mode(tmp_path / "metrics.json") == 0o644


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "checkpoint.npz"
    atomic.write_text(target, "old")

    def half(f):
        f.write(b"new, then")
        raise RuntimeError("disk gone")

    with pytest.raises(RuntimeError, match="disk gone"):
        atomic.replace_file(target, half)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.npz"]
    atomic.write_text(target, "new")                       # and a later write replaces it
    assert target.read_text() == "new"


def test_the_runs_secrets_are_private(tmp_path):
    out = tmp_path / "secrets"
    write_secrets(CONFIGS / "paper.yaml", "tcp/127.0.0.1:7447", out)
    files = sorted(out.iterdir())
    assert mode(out) == 0o700
    assert {p.name for p in files} >= {"mavlink-keys.json", "zenoh-users.txt", "zenoh-router.json5",
                                       "zenoh-cc.json5", "mavlink-uav-3.json"}
    assert {p.name: mode(p) for p in files} == {p.name: 0o600 for p in files}


def _fsync_spy(monkeypatch, target):
    """os.fsync recording, per call, what it syncs (a file's inode, "dir" for a folder) and
    which file ``target`` names at that moment (its inode, None if none)."""
    calls, real = [], os.fsync

    def spy(fd):
        st = os.fstat(fd)
        named = os.stat(target).st_ino if target.exists() else None
        calls.append(("dir" if stat.S_ISDIR(st.st_mode) else st.st_ino, named))
        real(fd)
    monkeypatch.setattr(os, "fsync", spy)
    return calls


def test_the_new_content_is_on_disk_before_it_replaces_the_old(tmp_path, monkeypatch):
    """A crash of the machine must find the old file or the whole new one: the new file is
    fsynced before the rename puts it in place (else the rename can reach the disk before the
    data, leaving an empty or torn file under the name). A durable checkpoint also fsyncs the
    folder after the rename (the rename itself on disk)."""
    from cc import checkpoint
    target = tmp_path / "metrics.json"
    atomic.write_text(target, "old")
    old = os.stat(target).st_ino
    calls = _fsync_spy(monkeypatch, target)
    atomic.write_text(target, "new")
    assert calls == [(os.stat(target).st_ino, old)] and target.read_text() == "new"
    ckpt = tmp_path / checkpoint.CHECKPOINT
    calls = _fsync_spy(monkeypatch, ckpt)
    checkpoint.write(ckpt, {"x": np.zeros(3)}, {"slot": 1}, durable=True)
    new = os.stat(ckpt).st_ino
    assert calls == [(new, None), ("dir", new)]
