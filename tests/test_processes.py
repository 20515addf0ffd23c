"""The package imports where numba cannot write its cache (no writable HOME, read-only files)."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import nftsmc_pin as nf
from nftsmc_pin import processes

PACKAGE = Path(nf.__file__).resolve().parent
URDF = str(nf.paper_urdf())
#: Imports the package, runs a sign kernel, a law's kernel and the RK4 kernels.
PROGRAM = f"""
import nftsmc_pin as nf
from nftsmc_pin.paper import Q0
arm = nf.load_model({URDF!r})
run = nf.simulate(arm, nf.SMC(arm), None, Q0, [0.0, 0.0], 0.01, 1e-3)
print(nf.sign_j(0.5, 2), run.t.size)
"""


def uncacheable_copy(tmp_path: Path) -> dict:
    """A copy of the package numba cannot cache beside, and a HOME it cannot write in.

    Each ``__pycache__`` is a file and HOME is a file, so that no folder can be made there
    even by root (for whom permissions would not stop a write).
    """
    copy = tmp_path / "site" / "nftsmc_pin"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [copy, *[p for p in copy.rglob("*") if p.is_dir()]]:
        (folder / "__pycache__").write_text("")
    home = tmp_path / "home"
    home.write_text("not a folder")
    (tmp_path / "tmp").mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")}
    env.update(HOME=str(home), TMPDIR=str(tmp_path / "tmp"), PYTHONDONTWRITEBYTECODE="1",
               PYTHONPATH=str(copy.parent))
    return env


def run(env: dict, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", PROGRAM], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_the_package_imports_and_caches_in_a_private_temporary_folder(tmp_path):
    env = uncacheable_copy(tmp_path)
    done = run(env, tmp_path)
    assert done.returncode == 0, done.stderr  # was: RuntimeError "no locator available"
    assert done.stdout.split() == ["0.8", "10"]
    folder = tmp_path / "tmp" / f"nftsmc-pin-numba-{os.getuid()}"
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "CacheWarning: numba cannot write its cache" in lines[0]
    assert str(folder) in lines[0] and "set NUMBA_CACHE_DIR" in lines[0]
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert list(folder.rglob("*.nbi")), "no kernel was cached there"
    again = run(env, tmp_path)  # the next process loads them from there
    assert again.returncode == 0 and again.stdout == done.stdout


def test_a_users_numba_cache_dir_is_left_to_numba(tmp_path):
    env = uncacheable_copy(tmp_path)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    done = run(env, tmp_path)
    assert done.returncode == 0 and "CacheWarning" not in done.stderr, done.stderr
    assert list((tmp_path / "mine").rglob("*.nbi"))


def test_where_numba_can_cache_nothing_is_said_or_changed():
    assert processes.numba_cache() is None  # this checkout's __pycache__ is writable


def test_a_temporary_folder_someone_else_could_write_is_not_used(tmp_path, monkeypatch):
    monkeypatch.setattr(processes.tempfile, "tempdir", str(tmp_path))
    shared = tmp_path / f"nftsmc-pin-numba-{os.getuid()}"
    shared.mkdir(mode=0o777)
    shared.chmod(0o777)
    folder = Path(processes._private_folder())
    assert folder != shared and folder.parent == tmp_path
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    shared.chmod(0o700)
    assert Path(processes._private_folder()) == shared
