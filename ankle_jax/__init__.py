"""ankle-jax: JAX design-space explorer for the actuators of active ankle prostheses.

Physics: T. Verstraten et al., "On the electrical energy consumption of active ankle
prostheses with series and parallel elastic elements" (see ../shared/seed and the README).
Float64 is enabled for the oracle-grade paths; sweeps cast to float32 explicitly.
"""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
