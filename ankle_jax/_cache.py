"""JAX's persistent compilation cache for ankle-jax, so a rerun does not compile its kernels again.

The CLI turns it on for its own process; ``import ankle_jax`` never does (a library must not
change a user's JAX configuration). Notebook users may call ``enable_compilation_cache()``.
``ANKLE_JAX_NO_CACHE=1`` turns it off; ``ANKLE_JAX_CACHE_DIR`` moves it (default: the user
cache directory, ``platformdirs.user_cache_dir("ankle-jax")`` or ``$XDG_CACHE_HOME/ankle-jax``
or ``~/.cache/ankle-jax``, subfolder ``jax``).
"""

from __future__ import annotations

import os
from pathlib import Path

NO_CACHE_ENV = "ANKLE_JAX_NO_CACHE"
DIR_ENV = "ANKLE_JAX_CACHE_DIR"


def cache_dir() -> Path:
    """Where the compiled kernels are kept (``ANKLE_JAX_CACHE_DIR`` or the user cache dir)."""
    if os.environ.get(DIR_ENV):
        return Path(os.environ[DIR_ENV]).expanduser()
    try:
        import platformdirs

        base = Path(platformdirs.user_cache_dir("ankle-jax", appauthor=False))
    except ImportError:  # pragma: no cover - platformdirs is usually present, but not required
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ankle-jax"
    return base / "jax"


def _disabled() -> bool:
    return os.environ.get(NO_CACHE_ENV, "").strip().lower() not in ("", "0", "false", "no")


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Keep JAX's compiled programs on disk, so a second run of the same sweep, best, refine or
    evaluate skips compilation. Returns the directory, or None where ``ANKLE_JAX_NO_CACHE`` is set
    or the directory cannot be created (then nothing changes). Changes JAX's global configuration
    (``jax_compilation_cache_dir`` and its thresholds) for this process."""
    if _disabled():
        return None
    target = Path(path).expanduser() if path is not None else cache_dir()
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    if not os.access(target, os.W_OK):
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", str(target))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # the kernels compile in ~0.1-2 s
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    try:  # also cache the autotuning / "enable_xla_caches" where this JAX has them
        jax.config.update("jax_persistent_cache_enable_xla_caches", "all")
    except (AttributeError, ValueError):  # pragma: no cover - older JAX
        pass
    return target
