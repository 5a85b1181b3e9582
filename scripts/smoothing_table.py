"""How Table II moves with the gait smoothing (Fourier harmonics): the README's table.

Usage: python scripts/smoothing_table.py [K ...]   (default 6 8 10 12 16; one K, e.g. 8, for a check)
Prints a Markdown table of the EEC/MEC energies, gear ratios, stiffnesses and peak powers.
"""

import sys

import ankle_jax as aj

CELLS = [("sea", "eec", "E_elec_J"), ("sea", "eec", "k_s"), ("sea", "eec", "P_elec_peak_W"),
         ("sea", "mec", "k_s"), ("sea", "mec", "E_mech_abs_J"), ("pea", "eec", "E_elec_J"), ("pea", "eec", "k_p"),
         ("pea", "eec", "n"), ("sea_ups", "eec", "E_elec_J"), ("sea_ups", "eec", "P_elec_peak_W"),
         ("sea_ups", "mec", "n"), ("rigid", "rigid", "P_mech_peak_W")]


def main(ks):
    cat = aj.load_catalog()
    results = {}
    for k in ks:
        _, rows = aj.reproduce_table2(cat, aj.load_gait(harmonics=k))
        results[k] = {(r["topology"], r["criterion"], r["quantity"]): r for r in rows}
    print("| cell | paper | " + " | ".join(f"K={k}" for k in ks) + " |")
    print("|---|---|" + "---|" * len(ks))
    for c in CELLS:
        paper = results[ks[0]][c]["paper"]
        vals = []
        for k in ks:
            r = results[k][c]
            vals.append("no feasible design" if r["motor"] is None else f"{r['value']:.4g}")
        print(f"| {' '.join(c)} | {paper:g} | " + " | ".join(vals) + " |")
    print("\nEEC motor per K: " + "; ".join(
        f"K={k}: " + ", ".join(f"{t}={results[k][(t, 'eec', 'n')]['motor']}" for t in ("sea", "pea", "sea_ups"))
        for k in ks))


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [6, 8, 10, 12, 16])
