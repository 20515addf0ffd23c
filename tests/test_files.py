"""Files written whole: what a replaced file keeps, and what is written in place."""

from __future__ import annotations

import os
import stat

from nftsmc_pin.files import write_text


def test_a_replaced_file_keeps_its_permissions(tmp_path):
    path = tmp_path / "design.json"
    path.write_text("old")
    path.chmod(0o600)  # a private result stays private
    write_text(path, "new")
    assert path.read_text() == "new"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert [p.name for p in tmp_path.iterdir()] == ["design.json"]  # no temporary left


def test_a_new_file_takes_the_usual_permissions(tmp_path):
    path = tmp_path / "summary.json"
    write_text(path, "{}")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_a_stream_path_is_written_in_place_not_replaced():
    """/dev/null (as /dev/stdout would be, redirected to a file or not) stays what it is."""
    write_text("/dev/null", "nothing")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
