"""The docs' gait-set tables: the paper's PEA optimum in every condition, and the best design per
topology for the default day next to the best for natural-speed walking only.

Usage: PYTHONPATH=$PWD python scripts/gaitset_table.py [set]   (default: day; ~5 min on 2 cores)
Prints Markdown. Every design in the second table is rechecked exactly (float64, every condition).
"""

import sys

import numpy as np

import ankle_jax as aj
from ankle_jax.physics import gaitset as gs_mod
from ankle_jax.store.cube import axis_of
from ankle_jax.workflows import sweep_set

GRIDS = {
    "rigid": {"n": {"logspace": [50, 800, 400]}},
    "sea": {"n": {"logspace": [50, 800, 200]}, "k_s": {"logspace": [100, 2000, 200], "rigid": True}},
    "pea": {"n": {"logspace": [50, 800, 200]}, "k_p": {"linspace": [0, 1500, 301]},
            "theta_eq_deg": {"linspace": [-10, 10, 21]}},
    "sea_ups": {"n": {"logspace": [50, 800, 100]}, "k_s": {"logspace": [100, 2000, 24], "rigid": True},
                "k_p": {"linspace": [0, 1500, 61]}, "theta_eq_deg": {"linspace": [-10, 10, 11]}},
}
REDUCE = {"rigid": [], "sea": ["k_s"], "pea": ["theta_eq_deg"], "sea_ups": ["k_p", "theta_eq_deg"]}
PAPER_PEA = dict(motor="RE40", n=248.0, k_p=528.0, theta_eq_deg=-2.0)


def design_of(row):
    return aj.Design.make(row["n"], k_s=row.get("k_s", np.inf), k_p=row.get("k_p", 0.0),
                          theta_eq_deg=row.get("theta_eq_deg", 0.0))


def best_row(ds, energy, feasible):
    e = np.where(feasible, energy, np.inf)
    if not np.isfinite(e).any():
        return None
    idx = np.unravel_index(int(np.argmin(e)), e.shape)
    dims = ds["E_elec_weighted_J"].dims
    row = {}
    for a, i in zip(dims, idx):  # the one layout's dims (drive, ratio, ...) as a design's names (motor, n, ...)
        row[axis_of(a)] = str(ds[a].values[i]) if a == "drive" else float(ds[a].values[i])
    for a in ds.attrs["reduced_over"]:
        row[axis_of(a)] = float(ds[f"grid_{a}"].values[int(ds[f"argmin_{a}"].values[idx])])
    return row


def fmt_design(topology, row):
    parts = [row["motor"], f"n {row['n']:.0f}"]
    if "k_s" in row:
        parts.append("k_s rigid" if not np.isfinite(row["k_s"]) else f"k_s {row['k_s']:.0f}")
    if "k_p" in row:
        parts += [f"k_p {row['k_p']:.0f}", f"θ_eq {row['theta_eq_deg']:+.0f}°"]
    return ", ".join(parts)


def main(set_name):
    cat = aj.load_catalog()
    day = gs_mod.load(set_name)
    nat_name = day.names[int(np.argmax(day.weights))]
    nat = gs_mod.GaitSet((day[nat_name],), source=nat_name)
    # 1. the paper's PEA optimum in every condition (Bovi 2011, 1000 samples)
    every = gs_mod.load("all_conditions")
    every = gs_mod.GaitSet(tuple(gs_mod.Condition(aj.load_gait(c.gait.source, samples=1000), c.name, c.weight)
                                 for c in every.conditions), source="all_conditions")
    d = aj.Design.make(PAPER_PEA["n"], k_p=PAPER_PEA["k_p"], theta_eq_deg=PAPER_PEA["theta_eq_deg"])
    rigid = gs_mod.evaluate_set(aj.Design.make(PAPER_PEA["n"]), cat["RE40"], every)
    r = gs_mod.evaluate_set(d, cat["RE40"], every)
    print("### The paper's PEA optimum (RE40, n 248, k_p 528 N·m/rad, θ_eq −2°) in every condition\n")
    print("| condition | E_elec J/stride | rigid, same n | speed | RMS torque | peak current | voltage | feasible |")
    print("|---|---|---|---|---|---|---|---|")
    for row, rr in zip(r.table(), rigid.table()):
        print(f"| {row['condition']} | {row['E_elec_J']:.1f} | {rr['E_elec_J']:.1f} | {row['speed_ratio']:.2f} | "
              f"{row['rms_torque_ratio']:.2f} | {row['peak_current_ratio']:.2f} | {row['voltage_ratio']:.2f} | "
              f"{'yes' if row['feasible'] else '**no**'} |")
    rd = gs_mod.evaluate_set(d, cat["RE40"], day)
    print(f"\nOn the `{set_name}` set: {rd.E_elec_weighted_J / 3600:.1f} Wh/day, feasible in every condition: "
          f"{'yes' if rd.feasible else 'no'} (binding: {rd.binding_condition}, {rd.binding_constraint} "
          f"{rd.conditions[rd.binding_condition][rd.binding_constraint]:.2f}).\n")
    # 2. best per topology: for the day vs for natural walking only
    print(f"### Best design per topology: for the `{set_name}` day vs for {nat_name} only\n")
    print("| topology | designed for | design | E_elec J/stride at natural | day Wh | feasible all day | binding |")
    print("|---|---|---|---|---|---|---|")
    for topo, axes in GRIDS.items():
        spec = aj.GridSpec.from_dict({"topology": topo, "axes": axes, "reduce": REDUCE[topo],
                                      "gait": {"samples": 400}})
        ds_day = sweep_set(spec, day)
        ds_nat = sweep_set(spec, nat)
        day_row = best_row(ds_day, ds_day["E_elec_weighted_J"].values, ds_day["feasible_all"].values)
        day_label = "the day"
        if day_row is None:  # nothing feasible all day: the least overloaded stored design
            worst = np.max(np.stack([ds_day[k].values for k in aj.quantities.CONSTRAINTS]), axis=(0, 1))
            day_row = best_row(ds_day, np.nan_to_num(worst, nan=np.inf), np.isfinite(worst))
            day_label = "the day: none feasible, least overloaded"
        picks = [(day_label, day_row),
                 (f"{nat_name} only", best_row(ds_nat, ds_nat["E_elec_weighted_J"].values,
                                               ds_nat["feasible_all"].values))]
        for label, row in picks:
            if row is None:
                print(f"| {topo} | {label} | no feasible design in the grid | | | | |")
                continue
            res = gs_mod.evaluate_set(design_of(row), cat[row["motor"]], day)  # exact recheck, every condition
            b = res.binding_condition
            print(f"| {topo} | {label} | {fmt_design(topo, row)} | {res.conditions[nat_name]['E_elec_J']:.1f} | "
                  f"{res.E_elec_weighted_Wh:.1f} | {'yes' if res.feasible else '**no**'} | "
                  f"{b} ({res.binding_constraint.replace('_ratio', '')} {res.conditions[b][res.binding_constraint]:.2f}) |")
        sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "day")
