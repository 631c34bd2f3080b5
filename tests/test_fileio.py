"""Atomic writes: a failed save leaves the previous file intact and no temporary file behind."""

import pytest

from wam_ofc_gym.fileio import atomic_open, atomic_write_text


def test_atomic_write_replaces_and_failure_keeps_old(tmp_path):
    path = tmp_path / "results.json"
    atomic_write_text(path, "old")
    assert path.read_text() == "old"
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_open(path, "w") as f:
            f.write("half of the new")
            raise RuntimeError("disk full")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # the temporary file is gone
    with atomic_open(path, "wb") as f:
        f.write(b"new")
    assert path.read_bytes() == b"new"
    with pytest.raises(ValueError, match="mode"):
        with atomic_open(path, "a"):
            pass
