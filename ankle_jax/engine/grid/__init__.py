"""Grid sweeps as pure computation: specifications, kernels and chunk planning.

Writing a sweep to a cube (resume, progress, interruption) is the function ``ankle_jax.sweep``
(in ``ankle_jax.workflows``); this package computes and never touches a file. The jitted chunk
function of a plan is compiled in float64 mode (as ``compute_chunk`` calls it); call it through
``compute_chunk`` or inside ``ankle_jax.float64()``, or it compiles a second time.
"""

from ankle_jax.engine.grid._estimate import Estimate as Estimate
from ankle_jax.engine.grid._estimate import check_estimate as check_estimate
from ankle_jax.engine.grid._estimate import estimate as estimate
from ankle_jax.engine.grid._kernels import KERNELS as KERNELS
from ankle_jax.engine.grid._kernels import electrical_peaks as electrical_peaks
from ankle_jax.engine.grid._kernels import fast_tile as fast_tile
from ankle_jax.engine.grid._kernels import internal_axes as internal_axes
from ankle_jax.engine.grid._kernels import reference_tile as reference_tile
from ankle_jax.engine.grid._plan import AGGREGATES as AGGREGATES
from ankle_jax.engine.grid._plan import Plan as Plan
from ankle_jax.engine.grid._plan import chunk_origin as chunk_origin
from ankle_jax.engine.grid._plan import compute_chunk as compute_chunk
from ankle_jax.engine.grid._plan import finish_chunk as finish_chunk
from ankle_jax.engine.grid._plan import make_plan as make_plan
from ankle_jax.engine.grid._tiles import tile_grid as tile_grid
from ankle_jax.engine.grid._tiles import storage_slices as storage_slices
from ankle_jax.engine.grid._tiles import tile_slices as tile_slices
