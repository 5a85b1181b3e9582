"""Catalog drives as a sweep covers them: MGDB motor–gearbox pairs, final-stage ratios and springs.

``DriveSpec`` is the catalog-drive part of a ``SweepSpec``: which catalog, which pairs (by
``motor_filter`` / ``gearbox_filter`` in the MGDB filter language, or an explicit ``pairs`` list),
the stage ratios (n = gearbox ratio × stage ratio), the spring configurations, the objective and
an energy cap per stride, gait and model options.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ankle_jax.physics import model
from ankle_jax.errors import InputError, quote
from ankle_jax.physics.mgdb import MgdbCatalog

DRIVE_OBJECTIVES = ("E_elec_J", "actuator_mass_kg")


def select_pairs(catalog: MgdbCatalog, motor_filter: str | None = None, gearbox_filter: str | None = None
                 ) -> list[tuple[str, str]]:
    """Compatible (motor, gearbox) pairs whose motor and gearbox pass the filters (``mgdb`` filter language)."""
    def keys(kind, expr, field):
        try:
            return {r["key"] for r in catalog.select(kind, expr)}
        except InputError as e:
            raise InputError(field, e.message) from None

    keep_m = keys("motors", motor_filter, "drives.motor_filter")
    keep_g = keys("gearboxes", gearbox_filter, "drives.gearbox_filter")
    pairs = [p for p in catalog.pairs if p[0] in keep_m and p[1] in keep_g]
    if not pairs:  # each filter keeps rows (``catalog.select`` refuses one that keeps none), no pair of them
        shown = lambda e: quote(e) if e else "(none)"  # noqa: E731
        raise InputError("drives.motor_filter" if motor_filter else "drives.gearbox_filter",
                         f"motor_filter {shown(motor_filter)} keeps {len(keep_m)} motors and gearbox_filter "
                         f"{shown(gearbox_filter)} {len(keep_g)} gearboxes, but {catalog.source} pairs none of "
                         "them; widen a filter")
    return pairs


def spring_configs(k_s, k_p, theta_eq_deg) -> dict[str, np.ndarray]:
    """The product of the spring axes (k_s in N·m/rad, inf = rigid; k_p; θ_eq in degrees), flattened, (C,) each."""
    ks, kp, th = np.meshgrid(np.asarray(k_s, float), np.asarray(k_p, float), np.asarray(theta_eq_deg, float),
                             indexing="ij")
    return {"k_s": ks.ravel(), "k_p": kp.ravel(), "theta_eq_deg": th.ravel()}


_SPEC_KEYS = {"catalog", "motor_filter", "gearbox_filter", "pairs", "stage_efficiency", "objective", "max_energy_J",
              "gait", "model", "axes", "chunk_drives"}
#: Most spring configurations of one sweep (checked before they are listed; the engine's memory
#: estimate bounds what a chunk of them needs).
MAX_CONFIGS = 1_000_000
_SPEC_AXES = ("stage_ratio", "k_s", "k_p", "theta_eq_deg")


@dataclasses.dataclass(frozen=True)
class DriveSpec:
    """A drive sweep as a file gives it (TOML or a dict; docs: the catalog): which catalog and
    filters or pairs, the axes (stage_ratio and the spring axes), the objective, an energy cap per
    stride (J), gait and model."""

    catalog: str
    motor_filter: str | None
    gearbox_filter: str | None
    stage_efficiency: float
    objective: str  # DRIVE_OBJECTIVES, or over a set E_elec_J_worst / E_elec_J@<condition> ([objective] over)
    max_energy_J: float
    stage_ratio: np.ndarray
    configs: dict
    gait: dict
    options: model.ModelOptions
    pairs: tuple[tuple[str, str], ...] = ()  # explicit (motor key, gearbox key) pairs; () = by the filters
    chunk_drives: int = 64  # drives per chunk (each chunk is written to a drive file when done)
    #: the spring axes [axes] gives, name -> values (``configs`` is their product, the others at
    #: ``model.ABSENT``): the dims of a file that stores every design
    spring_axes: dict = dataclasses.field(default_factory=dict)
    #: spring axes not reduced over ([reduce] axes names the others): one optimum (or front) per value
    kept: tuple[str, ...] = ()

    def select(self, catalog: MgdbCatalog) -> list[tuple[str, str]]:
        """The (motor, gearbox) pairs swept: the explicit ``pairs`` (each checked against the catalog's
        compatible pairs) or those passing the filters."""
        if not self.pairs:
            return select_pairs(catalog, self.motor_filter, self.gearbox_filter)
        motors = {r["key"] for r in catalog.rows("motors")}
        gearboxes = {r["key"] for r in catalog.rows("gearboxes")}
        compatible = set(catalog.pairs)
        for i, (m, g) in enumerate(self.pairs):
            if m not in motors:
                raise InputError(f"drives.pairs[{i}]", f"unknown motor key {quote(m)} in {catalog.source}")
            if g not in gearboxes:
                raise InputError(f"drives.pairs[{i}]", f"unknown gearbox key {quote(g)} in {catalog.source}")
            if (m, g) not in compatible:
                raise InputError(f"drives.pairs[{i}]", f"{m} and {g} are not a compatible pair in {catalog.source}")
        return list(self.pairs)

    @classmethod
    def from_dict(cls, doc: dict, base: Path | None = None) -> "DriveSpec":
        from ankle_jax.physics.gait import DEFAULT_SAMPLES
        from ankle_jax.space._spec import parse_axis, parse_spec_gait, parse_spec_model

        unknown = set(doc) - _SPEC_KEYS
        if unknown:
            raise InputError(sorted(unknown)[0], f"unknown key (known: {', '.join(sorted(_SPEC_KEYS))})")
        axes = doc.get("axes", {})
        if not isinstance(axes, dict) or set(axes) - set(_SPEC_AXES) or "stage_ratio" not in axes:
            raise InputError("axes", f"a table of stage_ratio (required), k_s, k_p, theta_eq_deg; got {sorted(axes)}")
        try:
            stage = parse_axis("n", axes["stage_ratio"])
        except InputError as e:
            raise InputError("axes.stage_ratio", e.message) from None
        springs_ = {a: parse_axis(a, axes[a]) if a in axes else np.asarray([model.ABSENT[a]])
                    for a in ("k_s", "k_p", "theta_eq_deg")}
        n_cfg = math.prod(len(v) for v in springs_.values())
        if n_cfg > MAX_CONFIGS:  # before the configurations are even listed
            raise InputError("axes", f"{n_cfg:.3g} spring configurations, more than {MAX_CONFIGS:.0e} (bounded memory: "
                                     "each keeps its stride's samples); use fewer values")
        objective = doc.get("objective", "E_elec_J")
        if objective not in DRIVE_OBJECTIVES:
            raise InputError("objective", f"one of {', '.join(DRIVE_OBJECTIVES)}, got {objective!r}")
        cap = doc.get("max_energy_J", math.inf)
        if isinstance(cap, bool) or not isinstance(cap, (int, float)) or not cap > 0:
            raise InputError("max_energy_J", f"must be a number > 0, got {cap!r}")
        eff = doc.get("stage_efficiency", 1.0)
        if isinstance(eff, bool) or not isinstance(eff, (int, float)) or not 0 < eff <= 1:
            raise InputError("stage_efficiency", f"must be in (0, 1], got {eff!r}")
        src = str(doc.get("catalog", "mgdb"))
        if src != "mgdb" and base is not None and not Path(src).is_absolute():
            src = str(base / src)
        filters = []
        for key in ("motor_filter", "gearbox_filter"):
            f = doc.get(key)
            if f is not None and not isinstance(f, str):
                raise InputError(key, "must be a filter expression string")
            if f is not None and not f.strip():
                raise InputError(key, "empty filter (leave the key out for no filter)")
            filters.append(f or None)
        pairs = doc.get("pairs", [])
        if not isinstance(pairs, list) or not all(
                isinstance(p, list) and len(p) == 2 and all(isinstance(k, str) and k for k in p) for p in pairs):
            raise InputError("pairs", 'must be a list of [motor key, gearbox key] pairs, e.g. '
                                      '[["MM_148867", "MM_223097"]]')
        if "pairs" in doc and not pairs:
            raise InputError("pairs", "empty list (leave the key out to select pairs by the filters)")
        if pairs and any(filters):
            raise InputError("pairs", "give either pairs or motor_filter / gearbox_filter, not both")
        if len({tuple(p) for p in pairs}) != len(pairs):
            raise InputError("pairs", "repeated pair")
        chunk = doc.get("chunk_drives", 64)
        if isinstance(chunk, bool) or not isinstance(chunk, int) or not chunk >= 1:
            raise InputError("chunk_drives", f"must be an integer >= 1, got {chunk!r}")
        options = parse_spec_model(doc.get("model", {}))
        gait = parse_spec_gait(doc.get("gait", {}), base, default_samples=DEFAULT_SAMPLES)
        return cls(src, filters[0], filters[1], float(eff), objective, float(cap), stage,
                   spring_configs(springs_["k_s"], springs_["k_p"], springs_["theta_eq_deg"]), gait, options,
                   tuple(tuple(p) for p in pairs), chunk, {a: springs_[a] for a in ("k_s", "k_p", "theta_eq_deg")
                                                           if a in axes})


