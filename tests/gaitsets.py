"""The tests' gait sets, written once: ``set_toml`` builds a set file's text from its conditions, and
the sets several test files share are named here."""

from __future__ import annotations

import json


def set_toml(*conditions, samples: int | None = None, mass: float | None = None) -> str:
    """A gait-set TOML: the top-level ``mass`` and ``samples`` where given, then one ``[[condition]]``
    per (name, gait, weight[, {key: value} of its own]) tuple."""
    out = "".join(f"{k} = {v}\n" for k, v in (("mass", mass), ("samples", samples)) if v is not None)
    for name, gait, weight, *own in conditions:
        keys = {"name": name, "gait": gait, **(own[0] if own else {}), "weight": weight}
        out += "[[condition]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in keys.items())
    return out


NATURAL = ("nat", "bovi2011/level_natural", 1000)
FAST = ("fast", "bovi2011/level_fast", 100)
#: a CSV gait of one's own ("{csv}": the test's copy of Winter's data) beside natural walking, 100 samples
MINE_AND_NATURAL = set_toml(("mine", "{csv}", 500, {"stride_time": 1.1396}), NATURAL, samples=100)
