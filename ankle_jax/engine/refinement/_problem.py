"""The refinement problem: the objective, the parameter box and the optimizer's coordinates."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax.physics import model
from ankle_jax import quantities
from ankle_jax.errors import InputError

#: The design parameters, in ``Design`` order (the optimizer's coordinates).
PARAMS = tuple(model.AXIS_OF)
#: Metrics that can be objectives.
OBJECTIVE_METRICS = quantities.OBJECTIVE_METRICS
#: A drive's masses, objectives too where the drive's gearing (its motor and gearbox mass) is given.
DRIVE_OBJECTIVES = ("spring_mass_kg", "actuator_mass_kg")
#: Metrics where larger is better: a single-metric objective on them is maximized.
MAXIMIZE = tuple(m for m in OBJECTIVE_METRICS if quantities.get(m).sense == "max")
DEFAULT_OBJECTIVE = "E_elec_J"


# --------------------------------------------------------------------------- objective


@dataclasses.dataclass(frozen=True)
class Objective:
    """Weighted sum Σ w_k·metric_k to minimize (hashable, static under jit)."""

    terms: tuple[tuple[str, float], ...]

    @classmethod
    def of(cls, spec: "Objective | str | dict | None") -> "Objective":
        """From a metric name, a ``{metric: weight}`` dict, a "a=1,b=0.01" string, or None (E_elec)."""
        if isinstance(spec, Objective):
            return spec
        if spec is None:
            spec = DEFAULT_OBJECTIVE
        if isinstance(spec, str):
            if "=" not in spec:
                name = spec.strip()
                return cls._checked({name: -1.0 if name in MAXIMIZE else 1.0})
            weights = {}
            for part in spec.split(","):
                name, sep, w = part.partition("=")
                name = name.strip()
                try:
                    weight = float(w)
                except ValueError:
                    raise InputError("weights", f"{name!r} needs a number after '=', got {w.strip()!r}") from None
                if not sep or not name:
                    raise InputError("weights", f"expected METRIC=WEIGHT, got {part.strip()!r}")
                if name in weights:
                    raise InputError("weights", f"metric {name!r} given twice")
                weights[name] = weight
            return cls._checked(weights)
        return cls._checked(dict(spec))

    @classmethod
    def _checked(cls, weights: dict) -> "Objective":
        if not weights:
            raise InputError("objective", "no metric given")
        for name, w in weights.items():
            if name not in (*OBJECTIVE_METRICS, *DRIVE_OBJECTIVES):
                raise InputError("objective", f"unknown metric {name!r} (choose from "
                                              f"{', '.join((*OBJECTIVE_METRICS, *DRIVE_OBJECTIVES))})")
            if not math.isfinite(w):
                raise InputError("weights", f"weight of {name!r} must be finite, got {w}")
        if all(w == 0 for w in weights.values()):
            raise InputError("weights", "all weights are zero")
        return cls(tuple((k, float(v)) for k, v in weights.items()))

    @property
    def masses(self) -> bool:
        """Whether a term is a drive's mass (``DRIVE_OBJECTIVES``)."""
        return any(k in DRIVE_OBJECTIVES for k, _ in self.terms)

    @property
    def label(self) -> str:
        if len(self.terms) == 1 and abs(self.terms[0][1]) == 1.0:
            name, w = self.terms[0]
            return name if w > 0 else f"-{name}"
        return ",".join(f"{k}={w:g}" for k, w in self.terms)

    def value(self, metrics) -> jax.Array:
        """Σ w_k·metric_k from anything indexable by name or with metric attributes."""
        get = metrics.__getitem__ if isinstance(metrics, dict) else lambda k: getattr(metrics, k)
        return sum(w * get(k) for k, w in self.terms)


# --------------------------------------------------------------------------- bounds


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Box of the design parameters in catalog units (k_s in N·m/rad, θ_eq in degrees).

    k_s may reach ``inf`` (rigid, compliance 0); n and k_s must be > 0; all others finite.
    The defaults are the paper's search ranges (``reproduce.RANGES``) with rigid allowed.
    """

    n: tuple[float, float] = (50.0, 800.0)
    k_s: tuple[float, float] = (100.0, math.inf)
    k_p: tuple[float, float] = (0.0, 1500.0)
    theta_eq_deg: tuple[float, float] = (-10.0, 10.0)

    def __post_init__(self):
        for name in ("n", "k_s", "k_p", "theta_eq_deg"):
            lo, hi = getattr(self, name)
            finite_hi = math.isfinite(hi) or name == "k_s"
            if not (math.isfinite(lo) and finite_hi and lo < hi) or (name in ("n", "k_s") and lo <= 0) \
                    or (name == "k_p" and lo < 0) or math.isnan(hi):
                raise InputError("bounds", f"{name} range {lo}..{hi} is not a valid interval")

    @classmethod
    def parse(cls, spec: str, base: "Bounds | None" = None) -> "Bounds":
        """"n=50:800,k_s=100:inf" on top of ``base``."""
        base = base or cls()
        over = {}
        for part in spec.split(","):
            name, sep, rng = part.partition("=")
            name = name.strip()
            lo, sep2, hi = rng.partition(":")
            if not sep or not sep2 or name not in ("n", "k_s", "k_p", "theta_eq_deg"):
                raise InputError("bounds", f"expected NAME=LO:HI with NAME in n, k_s, k_p, theta_eq_deg, got {part.strip()!r}")
            try:
                over[name] = (float(lo), float(hi))
            except ValueError:
                raise InputError("bounds", f"{name} needs numbers, got {rng.strip()!r}") from None
        return dataclasses.replace(base, **over)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper ends in the optimizer's coordinates z = (log n, 1/k_s, k_p, θ_eq[rad])."""
        lo = np.array([math.log(self.n[0]), 1.0 / self.k_s[1], self.k_p[0], math.radians(self.theta_eq_deg[0])])
        hi = np.array([math.log(self.n[1]), 1.0 / self.k_s[0], self.k_p[1], math.radians(self.theta_eq_deg[1])])
        return lo, hi


def natural(design: model.Design) -> jax.Array:
    """z coordinates (..., 4) without the log: (n, 1/k_s, k_p, θ_eq)."""
    return jnp.stack([design.n, design.compliance, design.k_p, design.theta_eq], axis=-1)


def to_unit(z_nat, lo, hi):
    """Unit-box coordinates of natural parameters (..., 4)."""
    z = jnp.concatenate([jnp.log(z_nat[..., :1]), z_nat[..., 1:]], axis=-1)
    lo, hi = jnp.broadcast_to(lo, z.shape), jnp.broadcast_to(hi, z.shape)  # explicit: batches of rows
    return (z - lo) / (hi - lo)


def from_unit(u, z_nat0, mask, lo, hi) -> model.Design:
    """Design of unit coordinates ``u``; parameters outside ``mask`` keep ``z_nat0`` exactly."""
    lo, hi = jnp.broadcast_to(lo, u.shape), jnp.broadcast_to(hi, u.shape)
    z = lo + u * (hi - lo)
    z = jnp.concatenate([jnp.exp(z[..., :1]), z[..., 1:]], axis=-1)
    z = jnp.where(mask, z, z_nat0)
    return model.Design(n=z[..., 0], compliance=z[..., 1], k_p=z[..., 2], theta_eq=z[..., 3])


def free_mask(topology: str) -> np.ndarray:
    """(4,) bool: which of PARAMS the topology frees (model.FREE)."""
    if topology not in model.FREE:
        raise InputError("topology", f"unknown {topology!r} (choose from {', '.join(model.TOPOLOGIES)})")
    return np.array([p in model.FREE[topology] for p in PARAMS])
