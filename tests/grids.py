"""Grid specs shared by tests of several layers (TOML text, as a user writes it)."""

#: The smallest SEA grid: 4 gear ratios × (k_s 300, rigid), both catalog motors.
SEA_TOML = """
topology = "sea"
[axes]
n = {logspace = [50, 800, 4]}
k_s = [300, "inf"]
"""

#: A 200,000-cell PEA grid cut into many chunks (``.format(chunk_cells=...)``): long enough to
#: interrupt, fill a disk or read while it is written.
PEA_CHUNKED_TOML = """
topology = "pea"
motors = ["RE40", "RE50"]
[gait]
samples = 200
[axes]
n = {{logspace = [50, 800, 40]}}
k_p = {{linspace = [0, 1500, 100]}}
theta_eq_deg = {{linspace = [-10, 10, 25]}}
[run]
chunk_cells = {chunk_cells}
"""
