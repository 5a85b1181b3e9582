"""Small sweep cubes for the pareto/plot/report tests, made by the sweep API (seconds each)."""

from ankle_jax import sweep


def make(path, topology="pea", axes=None, motors=("RE40", "RE50")):
    axes = axes or {"n": {"logspace": [50, 800, 24]}, "k_p": {"linspace": [0, 1500, 16]},
                    "theta_eq_deg": [-5, -1, 0, 5]}
    spec = sweep.spec_from_dict({"topology": topology, "motors": list(motors), "axes": axes,
                                 "gait": {"samples": 200}})
    sweep.run(spec, path)
    return path


def infeasible(path):
    """Every design over-speeds the motor: no feasible cell."""
    return make(path, "pea", {"n": [780, 800], "k_p": [0, 100], "theta_eq_deg": [0]}, motors=("RE40",))
