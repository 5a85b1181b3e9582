"""Test settings: strict dtype and rank promotion so silent broadcasting bugs fail loudly."""

import jax
import pytest

import ankle_jax  # noqa: F401  (enables float64)

jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture(scope="session")
def gait():
    from ankle_jax import gait as g

    return g.load()


@pytest.fixture(scope="session")
def catalog():
    from ankle_jax import motor

    return motor.load_catalog()
