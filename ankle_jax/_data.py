"""Files shipped in the project's ``data/`` (packaged as ``ankle_jax.data``)."""

from __future__ import annotations

from pathlib import Path


def data_path(fname: str) -> Path:
    """Path of a shipped data file, from a source checkout or an installed wheel."""
    local = Path(__file__).resolve().parents[1] / "data" / fname  # a source checkout
    if local.exists():
        return local
    from importlib.resources import files

    return Path(str(files("ankle_jax.data").joinpath(fname)))
