"""The persistent compilation cache: the CLI's process uses it, ``import ankle_jax`` does not, and
``ANKLE_JAX_NO_CACHE=1`` turns it off."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import ankle_jax

ROOT = Path(ankle_jax.__file__).resolve().parent.parent


def _env(tmp_path, **extra):
    env = {k: v for k, v in os.environ.items() if k not in ("ANKLE_JAX_NO_CACHE", "ANKLE_JAX_CACHE_DIR")}
    return {**env, "PYTHONPATH": str(ROOT), "ANKLE_JAX_CACHE_DIR": str(tmp_path / "cache"), **extra}


def _evaluate(tmp_path, **extra):
    cmd = [sys.executable, "-m", "ankle_jax", "evaluate", "--motor", "RE40", "--n", "150", "--samples", "100"]
    return subprocess.run(cmd, capture_output=True, text=True, env=_env(tmp_path, **extra), cwd=tmp_path)


def test_cli_fills_the_cache_and_the_switch_turns_it_off(tmp_path):
    r = _evaluate(tmp_path)
    assert r.returncode == 0, r.stderr
    cache = tmp_path / "cache"
    assert cache.is_dir() and any(cache.iterdir())
    again = _evaluate(tmp_path)
    assert again.returncode == 0 and again.stdout == r.stdout
    off = tmp_path / "off"
    r = subprocess.run([sys.executable, "-m", "ankle_jax", "evaluate", "--motor", "RE40", "--n", "150",
                        "--samples", "100"], capture_output=True, text=True, cwd=tmp_path,
                       env=_env(tmp_path, ANKLE_JAX_NO_CACHE="1", ANKLE_JAX_CACHE_DIR=str(off)))
    assert r.returncode == 0, r.stderr
    assert not off.exists()


def test_import_leaves_jax_alone(tmp_path):
    code = "import jax, ankle_jax; print(repr(jax.config.jax_compilation_cache_dir))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() in ("None", "''")
    assert not (tmp_path / "cache").exists()


def test_enable_is_public_and_honours_the_switch(monkeypatch, tmp_path):
    assert "enable_compilation_cache" in ankle_jax.__all__
    monkeypatch.setenv("ANKLE_JAX_NO_CACHE", "1")
    assert ankle_jax.enable_compilation_cache(tmp_path / "c") is None
    assert not (tmp_path / "c").exists()
