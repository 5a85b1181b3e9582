"""Grid specs shared by tests of several layers (TOML text, as a user writes it)."""

#: The smallest SEA grid: 4 gear ratios × (k_s 300, rigid), both catalog motors.
SEA_TOML = """
topology = "sea"
[axes]
n = {logspace = [50, 800, 4]}
k_s = [300, "inf"]
"""
