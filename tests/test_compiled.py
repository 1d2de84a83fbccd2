"""The compiled kernels: cached on disk where numba finds a writable folder, compiled in memory where none is."""

import os
import shutil
import subprocess
import sys

import pytest

import ftmas_env

STEP_THREE_TIMES = """
import ftmas_env
env = ftmas_env.parallel_env("paper-rl-v0")
env.reset(seed=0)
for _ in range(3):
    obs, rewards, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
print(ftmas_env.__file__, len(rewards))
"""


def _read_only_install(tmp_path):
    """A copy of the package and a home where nothing can be written, by a user or by root: every folder is
    read-only, and each path numba would create (``__pycache__`` beside each module, ``~/.cache``) is a file."""
    site, home = tmp_path / "site", tmp_path / "home"
    shutil.copytree(os.path.dirname(ftmas_env.__file__), site / "ftmas_env",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [site / "ftmas_env", *(p for p in (site / "ftmas_env").rglob("*") if p.is_dir())]:
        (folder / "__pycache__").write_text("")
    home.mkdir()
    (home / ".cache").write_text("")
    subprocess.run(["chmod", "-R", "a-w", str(site), str(home)], check=True)
    return site, home


def _run_read_only(tmp_path, **variables):
    """STEP_THREE_TIMES in a fresh process on the read-only copy, NUMBA_CACHE_DIR and XDG_CACHE_HOME unset
    unless given."""
    site, home = _read_only_install(tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(PYTHONPATH=str(site), HOME=str(home), PYTHONDONTWRITEBYTECODE="1", **variables)
    try:
        proc = subprocess.run([sys.executable, "-c", STEP_THREE_TIMES], env=env, cwd=tmp_path, capture_output=True,
                              text=True, timeout=300)
    finally:
        subprocess.run(["chmod", "-R", "u+w", str(site), str(home)], check=True)  # lets tmp_path be cleaned
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [str(site / "ftmas_env" / "__init__.py"), "4"]
    return proc


@pytest.mark.slow
def test_a_read_only_install_without_a_cache_folder_imports_and_steps(tmp_path):
    proc = _run_read_only(tmp_path)
    assert proc.stderr.count("UncachedWarning") == 1 and "set NUMBA_CACHE_DIR" in proc.stderr


@pytest.mark.slow
def test_a_read_only_install_caches_the_kernels_in_numba_cache_dir(tmp_path):
    proc = _run_read_only(tmp_path, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    assert "UncachedWarning" not in proc.stderr
    assert list((tmp_path / "numba").rglob("*.nbi")) and list((tmp_path / "numba").rglob("*.nbc"))
