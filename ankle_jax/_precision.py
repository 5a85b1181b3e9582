"""Float64 where a path needs it, without touching the user's global JAX configuration.

The oracle-grade paths (``evaluate``, re-scoring, refinement's exact check, Table II) run in
float64 and the sweep kernels cast to float32 explicitly; both run inside
``jax.enable_x64(True)``, a thread-local context, so ``import ankle_jax`` leaves
``jax_enable_x64`` as the user set it.
"""

from __future__ import annotations

import contextlib
import functools

import jax


def _traced(args, kwargs) -> bool:
    leaves = jax.tree_util.tree_leaves((args, kwargs))
    return any(isinstance(x, jax.core.Tracer) for x in leaves)


@contextlib.contextmanager
def float64():
    """Context in which JAX creates and computes float64 arrays (thread-local)."""
    with jax.enable_x64(True):
        yield


def in_float64(fn):
    """Run ``fn`` inside ``float64()``; under a caller's jit/vmap trace it runs as traced."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if _traced(args, kwargs):
            return fn(*args, **kwargs)
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper


def in_float64_gen(fn):
    """``in_float64`` for generator functions: every step of the generator runs in float64."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        gen = fn(*args, **kwargs)
        while True:
            with jax.enable_x64(True):
                try:
                    item = next(gen)
                except StopIteration as stop:
                    return stop.value
            yield item

    return wrapper
