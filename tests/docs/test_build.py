"""The documentation builds without warnings, and the getting-started code runs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"


def python_blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


def test_docs_build_with_warnings_as_errors(tmp_path):
    pytest.importorskip("sphinx", reason="the docs extra is part of the test extra")
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
         str(tmp_path / "html")], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "html" / "api.html").read_text().count("nftsmc_pin.sim.loop") > 5


def test_getting_started_code_blocks_run(tmp_path, monkeypatch):
    blocks = python_blocks(DOCS / "getting_started.md")
    assert len(blocks) >= 3
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:  # one session, in order, as a reader would paste them
        exec(compile(block, "getting_started.md", "exec"), namespace)
    assert namespace["tau"].shape == (2,)
    assert namespace["result"].q.shape[1] == 6  # the UR5 run


@pytest.mark.parametrize("page", ["any_urdf.md"])
def test_other_pages_code_blocks_run(tmp_path, monkeypatch, page):
    import nftsmc_pin as nf

    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_robot.urdf").write_text(nf.paper_urdf().read_text())
    namespace = {"model": nf.load_model(nf.paper_urdf())}
    for block in python_blocks(DOCS / page):
        exec(compile(block, page, "exec"), namespace)
