"""Files known by their content: digests kept by the file's status, never stale."""

from __future__ import annotations

import hashlib
import os
import time

from nftsmc_pin.model import cache


def _settled(path, seconds_ago: float = 10.0) -> None:
    """Set the file's modification time ``seconds_ago`` in the past (a settled file)."""
    moment = time.time() - seconds_ago
    os.utime(path, (moment, moment))


def test_a_settled_files_digest_is_read_once(tmp_path, monkeypatch):
    path = tmp_path / "robot.urdf"
    path.write_bytes(b"<robot name='a'/>")
    _settled(path)
    reads = []
    digest = cache._digest
    monkeypatch.setattr(cache, "_digest", lambda stream: reads.append(1) or digest(stream))
    first = [cache.file_sha256(path) for _ in range(5)]
    assert first == [hashlib.sha256(b"<robot name='a'/>").hexdigest()] * 5
    assert len(reads) == 1
    path.write_bytes(b"<robot name='b'/>")  # same size, a new modification time
    _settled(path, 5.0)
    assert cache.file_sha256(path) == hashlib.sha256(b"<robot name='b'/>").hexdigest()
    assert len(reads) == 2


def test_a_file_rewritten_within_the_clocks_tick_is_hashed_again(tmp_path):
    """Same size and the same modification time: only the content tells them apart."""
    path = tmp_path / "recording.csv"
    moment = time.time()
    for content in (b"t,q.a\n0,1\n", b"t,q.a\n0,2\n"):
        path.write_bytes(content)
        os.utime(path, (moment, moment))  # as a rewrite within one tick of the clock leaves it
        assert cache.file_sha256(path) == hashlib.sha256(content).hexdigest()


def test_what_cannot_be_read_has_no_digest(tmp_path):
    big = tmp_path / "big.csv"
    big.write_bytes(b"0" * 100)
    assert cache.file_sha256(big, limit=64) is None
    assert cache.file_sha256(tmp_path / "missing.urdf") is None
    assert cache.file_sha256(tmp_path) is None
