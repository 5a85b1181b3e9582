"""Motor-Gearbox Database (MGDB) catalogs: real motors, gearboxes and which fit together.

A catalog folder holds any number of ``*_motors.csv``, ``*_gearboxes.csv`` and
``*_compatibility.csv`` files (at any depth, one per maker or a user's own), in the format of
E. Krimsky's MGDB (``data/mgdb/README.md`` defines every column; SI units). ``load("mgdb")``
reads the shipped snapshot (``data/mgdb``, 2019–2020 catalog figures), ``load(DIR)`` a user's
folder. Rows with missing required fields or non-physical values are skipped in the shipped
catalog (``MgdbCatalog.summary`` says how many, why, and the first keys) and are an error naming
``file:line`` and the field in a user's folder.

A drive is a motor, optionally a gearbox (compatible with it by the compatibility lists) and a
final stage (``drive``; the physics is ``motor.Gearing`` and ``model.evaluate_drive``). The
filter language of ``select`` is a safe expression over the listing's fields
(``type == "BLDC" and mass_kg <= 0.6``): comparisons, ``and``/``or``/``not``, names and
constants, parsed with ``ast``, bounded in length, nesting and terms, and evaluated by NumPy over
all rows at once (``Filter``), never by Python's ``eval``.
"""

from __future__ import annotations

import ast
import bisect
import csv
import dataclasses
import math
import operator
import time
import warnings
from collections.abc import Mapping
from pathlib import Path

import jax
import numpy as np

from ankle_jax._data import data_path
from ankle_jax.errors import InputError, InputWarning, quote, token
from ankle_jax.physics import catalog
from ankle_jax.physics.motor import Gearing, Motor
from ankle_jax.quantities import RPM_TO_RAD_S

SHIPPED = "mgdb"

#: Motor column -> (check, default when empty or absent; None = required). Checks: pos (> 0,
#: finite), pos_inf (> 0, inf allowed), nonneg (≥ 0, finite), opt_pos / opt_nonneg (nan allowed).
MOTOR_COLUMNS = {
    "V": ("pos", None), "k_t": ("pos", None), "R": ("pos", None), "L": ("nonneg", None),
    "mass": ("pos", None), "inertia": ("pos", None), "I_nom": ("pos", None),
    "omega_nl": ("opt_pos", math.nan), "I_nl": ("opt_nonneg", math.nan),
    "max_int_torque": ("pos_inf", math.inf), "max_int_speed": ("pos_inf", math.inf),
    "viscous_friction": ("opt_nonneg", math.nan), "Rth1": ("opt_pos", math.nan), "Rth2": ("opt_pos", math.nan),
}
GEARBOX_COLUMNS = {
    "ratio": ("pos", None), "efficiency": ("eff", None), "mass": ("nonneg", None), "inertia": ("nonneg", None),
    "max_cont_torque": ("pos_inf", None), "max_int_torque": ("pos_inf", None), "stages": ("opt_pos", 1.0),
}
_CHECKS = {
    "pos": (lambda v: math.isfinite(v) and v > 0, "must be a finite number > 0"),
    "pos_inf": (lambda v: v > 0, "must be > 0 (inf = no limit)"),
    "nonneg": (lambda v: math.isfinite(v) and v >= 0, "must be a finite number >= 0"),
    "opt_pos": (lambda v: math.isnan(v) or (math.isfinite(v) and v > 0), "must be > 0 (or empty)"),
    "opt_nonneg": (lambda v: math.isnan(v) or (math.isfinite(v) and v >= 0), "must be >= 0 (or empty)"),
    "eff": (lambda v: 0 < v <= 1, "must be in (0, 1]"),
}
_TEXT = ("key", "manufacturer", "ID", "type")
#: A user folder's values checked against the TOML catalog's plausible ranges (``catalog.PLAUSIBLE``):
#: TOML field -> (label in the warning, the value in the TOML field's units from a validated row).
_PLAUSIBLE_MOTOR = {
    "torque_constant_Nm_per_A": ("k_t", lambda r: r["k_t"]),
    "resistance_ohm": ("R", lambda r: r["R"]),
    "inductance_H": ("L", lambda r: r["L"]),
    "rotor_inertia_kgm2": ("inertia", lambda r: r["inertia"]),
    "viscous_friction_Nms_per_rad": ("viscous_friction", lambda r: r["viscous_friction"]),
    "max_speed_rpm": ("speed limit in rpm", lambda r: r["speed_max"] / RPM_TO_RAD_S),
    "max_continuous_torque_Nm": ("k_t·I_nom", lambda r: r["k_t"] * r["I_nom"]),
    "rated_power_W": ("V·I_nom", lambda r: r["V"] * r["I_nom"]),
}
_PLAUSIBLE_GEARBOX = {
    "gearbox_inertia_kgm2": ("inertia", lambda r: r["inertia"]),
    "gearbox_efficiency": ("efficiency", lambda r: r["efficiency"]),
}

#: The listing's fields (``rows``, ``select``): name -> unit, for motors and gearboxes.
MOTOR_FIELDS = {
    "key": "", "manufacturer": "", "id": "", "type": "", "description": "", "voltage_V": "V",
    "k_t_Nm_per_A": "N·m/A", "R_ohm": "Ω", "L_H": "H", "mass_kg": "kg", "inertia_kgm2": "kg·m²",
    "no_load_speed_rad_s": "rad/s", "no_load_current_A": "A", "nominal_current_A": "A",
    "continuous_torque_Nm": "N·m", "max_int_torque_Nm": "N·m", "max_speed_rad_s": "rad/s",
    "viscous_friction_Nms_per_rad": "N·m·s/rad", "thermal_resistance_K_per_W": "K/W", "gearboxes": "",
}
GEARBOX_FIELDS = {
    "key": "", "manufacturer": "", "id": "", "type": "", "description": "", "stages": "", "ratio": "",
    "efficiency": "", "mass_kg": "kg", "inertia_kgm2": "kg·m²", "max_cont_torque_Nm": "N·m",
    "max_int_torque_Nm": "N·m", "motors": "",
}


class _Bad(Exception):
    def __init__(self, field: str, message: str):
        self.field, self.message = field, message


def _number(row: Mapping[str, str], col: str, check: str, default: float | None) -> float:
    text = (row.get(col) or "").strip()
    if not text:
        if default is None:
            raise _Bad(col, "missing")
        return default
    try:
        v = float(text)
    except ValueError:
        raise _Bad(col, f"not a number: {quote(text)}") from None
    ok, what = _CHECKS[check]
    if not ok(v):
        raise _Bad(col, f"{what}, got {token(text)}")
    return v


@dataclasses.dataclass(frozen=True)
class Skipped:
    """A row left out of a shipped catalog: where, its key, the field and why."""

    file: str
    line: int
    key: str
    field: str
    reason: str


@dataclasses.dataclass(frozen=True)
class MgdbCatalog:
    """Validated motors and gearboxes (key -> row of SI values) and their compatible pairs.

    ``pairs``: (motor key, gearbox key), sorted; ``entries``: compatibility entries as written
    (a partial key ``FH_26A_R*``, all gearboxes whose key starts with ``FH_26A_R``, is one entry).
    """

    source: str
    motors: dict[str, dict]
    gearboxes: dict[str, dict]
    pairs: tuple[tuple[str, str], ...]
    entries: int
    skipped: tuple[Skipped, ...]
    load_seconds: float

    @property
    def shipped(self) -> bool:
        return self.source == SHIPPED

    def summary(self) -> str:
        """One line: what was loaded, and what was skipped and why (count, reasons, first keys)."""
        head = (f"{self.source}: {len(self.motors)} motors, {len(self.gearboxes)} gearboxes, "
                f"{len(self.pairs)} compatible pairs")
        if not self.skipped:
            return head
        reasons: dict[str, int] = {}
        for s in self.skipped:
            why = f"{s.field} {s.reason.split(',')[0].split(':')[0]}"
            reasons[why] = reasons.get(why, 0) + 1
        why = "; ".join(f"{k} ({v})" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
        first = ", ".join(s.key for s in self.skipped[:5])
        return f"{head}; skipped {len(self.skipped)} rows: {why}; first: {first}"

    # -- lookups ---------------------------------------------------------------------------------
    def motor(self, key: str) -> dict:
        if key not in self.motors:
            raise InputError("motor", f"unknown motor {quote(key)} in catalog {self.source} "
                                      f"({len(self.motors)} motors; 'ankle-jax catalog list' shows them)")
        return self.motors[key]

    def gearbox(self, key: str) -> dict:
        if key not in self.gearboxes:
            raise InputError("gearbox", f"unknown gearbox {quote(key)} in catalog {self.source}")
        return self.gearboxes[key]

    def compatible(self, motor_key: str) -> tuple[str, ...]:
        """Gearbox keys compatible with a motor, sorted."""
        lo = bisect.bisect_left(self.pairs, (motor_key, ""))
        out = []
        for m, g in self.pairs[lo:]:
            if m != motor_key:
                break
            out.append(g)
        return tuple(out)

    def check_pair(self, motor_key: str, gearbox_key: str | None) -> None:
        self.motor(motor_key)
        if gearbox_key is None:
            return
        self.gearbox(gearbox_key)
        if gearbox_key not in self.compatible(motor_key):
            raise InputError("gearbox", f"gearbox {gearbox_key} does not fit motor {motor_key} "
                                        f"(not in the catalog's compatibility lists)")

    def drive_name(self, motor_key: str, gearbox_key: str | None = None) -> str:
        """``drive_name`` of a pair of this catalog (``gearbox_key`` None: the motor alone)."""
        return drive_name(self.motor(motor_key), self.gearbox(gearbox_key) if gearbox_key else None)

    # -- drives ----------------------------------------------------------------------------------
    def drive(self, motor_key: str, gearbox_key: str | None = None, *, stage_efficiency: float = 1.0
              ) -> tuple[Motor, Gearing]:
        """The ``Motor`` (η_tr = η_g·η_s, J_tr = gearbox inertia) and ``Gearing`` of one drive, float64.

        ``gearbox_key=None``: no gearbox (r_g = 1, η_g = 1, no inertia, mass or torque limit).
        """
        self.check_pair(motor_key, gearbox_key)
        motors, gearing = self.drives([(motor_key, gearbox_key)], stage_efficiency=stage_efficiency)
        return jax.tree_util.tree_map(lambda x: x[0], motors), jax.tree_util.tree_map(lambda x: x[0], gearing)

    def drives(self, pairs, *, stage_efficiency: float = 1.0) -> tuple[Motor, Gearing]:
        """Stacked ``Motor`` and ``Gearing`` of many (motor key, gearbox key or None) pairs, NumPy float64."""
        if not (isinstance(stage_efficiency, (int, float)) and 0 < stage_efficiency <= 1):
            raise InputError("stage_efficiency", f"must be in (0, 1], got {stage_efficiency!r}")
        m = [self.motor(a) for a, _ in pairs]
        g = [None if b is None else self.gearbox(b) for _, b in pairs]
        col = lambda rows, k: np.asarray([r[k] for r in rows], dtype=np.float64)  # noqa: E731
        gcol = lambda k, none: np.asarray([none if r is None else r[k] for r in g], dtype=np.float64)  # noqa: E731
        k_t, V, R, I_nom = col(m, "k_t"), col(m, "V"), col(m, "R"), col(m, "I_nom")
        i_nl = col(m, "I_nl")
        motor = Motor(
            k_t=k_t, nu=col(m, "nu"), R=R, L=col(m, "L"), J_m=col(m, "inertia"), J_tr=gcol("inertia", 0.0),
            speed_max=col(m, "speed_max"), torque_cont=k_t * I_nom,
            current_max=col(m, "max_int_torque") / k_t,
            eta_m=np.square(1.0 - np.sqrt(i_nl * R / V)),  # catalog-style maximum efficiency (nan without I_nl)
            eta_tr=gcol("efficiency", 1.0) * stage_efficiency,
            rated_power=V * I_nom,  # nominal input power, orders motors by size
        )
        gearing = Gearing(
            gearbox_ratio=gcol("ratio", 1.0), stage_efficiency=np.full(len(pairs), float(stage_efficiency)),
            gearbox_torque_cont=gcol("max_cont_torque", math.inf), gearbox_torque_int=gcol("max_int_torque", math.inf),
            thermal_resistance=col(m, "Rth"), mass=col(m, "mass") + gcol("mass", 0.0),
        )
        return motor, gearing

    # -- listing ---------------------------------------------------------------------------------
    def rows(self, kind: str = "motors") -> list[dict]:
        """The listing of motors or gearboxes, one dict per row with ``MOTOR_FIELDS`` / ``GEARBOX_FIELDS``."""
        counts: dict[str, int] = {}
        for a, b in self.pairs:
            counts[a if kind == "motors" else b] = counts.get(a if kind == "motors" else b, 0) + 1
        if kind == "motors":
            return [{
                "key": k, "manufacturer": r["manufacturer"], "id": r["ID"], "type": r["type"],
                "description": r["description"], "voltage_V": r["V"], "k_t_Nm_per_A": r["k_t"], "R_ohm": r["R"],
                "L_H": r["L"], "mass_kg": r["mass"], "inertia_kgm2": r["inertia"], "no_load_speed_rad_s": r["omega_nl"],
                "no_load_current_A": r["I_nl"], "nominal_current_A": r["I_nom"],
                "continuous_torque_Nm": r["k_t"] * r["I_nom"], "max_int_torque_Nm": r["max_int_torque"],
                "max_speed_rad_s": r["speed_max"], "viscous_friction_Nms_per_rad": r["nu"],
                "thermal_resistance_K_per_W": r["Rth"], "gearboxes": counts.get(k, 0),
            } for k, r in self.motors.items()]
        if kind == "gearboxes":
            return [{
                "key": k, "manufacturer": r["manufacturer"], "id": r["ID"], "type": r["type"],
                "description": r["description"], "stages": r["stages"], "ratio": r["ratio"],
                "efficiency": r["efficiency"], "mass_kg": r["mass"], "inertia_kgm2": r["inertia"],
                "max_cont_torque_Nm": r["max_cont_torque"], "max_int_torque_Nm": r["max_int_torque"],
                "motors": counts.get(k, 0),
            } for k, r in self.gearboxes.items()]
        raise InputError("kind", f"one of motors, gearboxes, got {kind!r}")

    def select(self, kind: str, expr: str | None) -> list[dict]:
        """The rows of ``kind`` that a filter expression keeps (all for None); none kept is an error."""
        rows = self.rows(kind)
        if expr is None:
            return rows
        fields = MOTOR_FIELDS if kind == "motors" else GEARBOX_FIELDS
        pred = compile_filter(expr, tuple(fields))
        keep = pred.mask({f: [r[f] for r in rows] for f in pred.fields}, len(rows))
        kept = [r for r, k in zip(rows, keep) if k]
        if not kept:
            raise InputError("filter", f"{quote(expr.strip(), EXCERPT_CHARS)} matches none of the {len(rows)} {kind} "
                                       f"of catalog {self.source}")
        return kept


# -------------------------------------------------------------------------------------------------
# the safe filter language

#: Bounds of a filter expression: characters, nesting of and/or/not/comparisons, and terms (each
#: comparison operator or bare value). Evaluation is a vectorised pass per term over all rows.
MAX_FILTER_CHARS = 4000
MAX_FILTER_DEPTH = 32
MAX_FILTER_TERMS = 100
#: Characters of the expression an error message quotes around the position it names.
EXCERPT_CHARS = 60

_CMP = {ast.Eq: operator.eq, ast.NotEq: operator.ne, ast.Lt: operator.lt, ast.LtE: operator.le,
        ast.Gt: operator.gt, ast.GtE: operator.ge}
_NESTING = (ast.BoolOp, ast.UnaryOp, ast.Compare)


def _at(expr: str, pos: int) -> str:
    """'at character N (excerpt)': 1-based position and at most ``EXCERPT_CHARS`` printable characters
    around it; ``pos == len(expr)``: 'at the end'."""
    half = EXCERPT_CHARS // 2
    if pos >= len(expr):
        return f"at the end ({'…' if len(expr) > EXCERPT_CHARS else ''}'{token(expr[-EXCERPT_CHARS:], EXCERPT_CHARS)}')"
    lo = max(0, min(pos - half, len(expr) - EXCERPT_CHARS))
    piece = token(expr[lo:lo + EXCERPT_CHARS], EXCERPT_CHARS)
    return f"at character {pos + 1} ({'…' if lo else ''}'{piece}'{'…' if lo + EXCERPT_CHARS < len(expr) else ''})"


def _char_pos(text: str, node) -> int:
    """0-based character index of an ``ast`` node in ``text`` (``col_offset`` counts UTF-8 bytes)."""
    lines = text.split("\n")
    before = sum(len(ln) + 1 for ln in lines[: node.lineno - 1])
    return before + len(lines[node.lineno - 1].encode()[: node.col_offset].decode("utf-8", "ignore"))


class Filter:
    """A compiled filter expression (``compile_filter``): ``mask(columns, n)`` evaluates it over
    all rows at once (one NumPy operation per term); calling it on one row dict gives a bool.

    Comparing a string with a number is False; NaN compares as IEEE (only ``!=`` holds).
    """

    def __init__(self, expr: str, tree: ast.Expression, fields: tuple[str, ...]):
        self.expr = expr
        self._tree = tree
        self.fields = fields  # the field names it uses, sorted

    def __call__(self, row: Mapping) -> bool:
        return bool(self.mask({f: [row[f]] for f in self.fields}, 1)[0])

    def mask(self, columns: Mapping, n: int) -> np.ndarray:
        """(n,) bool: which rows it keeps; ``columns``: field -> n values (at least ``fields``)."""
        cols = {f: _column(columns[f]) for f in self.fields}
        return np.broadcast_to(_truth(self._tree.body, cols, n), (n,)).copy()


def _column(values) -> tuple[str, np.ndarray]:
    """A field's values as (kind, array): 'str' (text), 'num' (float64) or 'obj' (mixed: compared one by one)."""
    values = list(values)
    if all(isinstance(v, str) for v in values):
        return "str", np.asarray(values, dtype=str)
    if all(isinstance(v, (float, np.floating)) or (isinstance(v, (int, np.integer)) and abs(v) <= 2**53)
           for v in values):  # exactly float64 (a larger integer compares exactly, one by one)
        return "num", np.asarray(values, dtype=np.float64)
    return "obj", np.asarray(values + [None], dtype=object)[:-1]


def _py_compare(op, a, b) -> bool:
    if isinstance(a, str) != isinstance(b, str):
        return False
    try:
        return bool(op(a, b))
    except TypeError:
        return False


def _value(node, cols, n):
    if isinstance(node, ast.Name):
        return cols[node.id]
    if isinstance(node, ast.Constant):
        return _constant(node.value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return _constant(-node.operand.value)
    return "num", _truth(node, cols, n)


def _constant(v) -> tuple[str, np.ndarray]:
    if isinstance(v, str):
        return "str", np.asarray(v)
    try:
        if float(v) == v:
            return "num", np.asarray(float(v))
    except OverflowError:
        pass
    return "obj", np.asarray(v, dtype=object)  # an integer float64 cannot hold: Python's exact comparison


def _compare(op, a, b, n) -> np.ndarray:
    (ka, va), (kb, vb) = a, b
    if "obj" in (ka, kb):
        va, vb = np.broadcast_arrays(np.asarray(va, dtype=object), np.asarray(vb, dtype=object))
        return np.fromiter((_py_compare(op, x, y) for x, y in zip(va.ravel(), vb.ravel())), bool, va.size
                           ).reshape(va.shape)
    if (ka == "str") != (kb == "str"):
        return np.zeros((), bool)
    return np.asarray(op(va, vb), bool)


def _truth(node, cols, n) -> np.ndarray:
    if isinstance(node, ast.BoolOp):
        out = _truth(node.values[0], cols, n)
        for v in node.values[1:]:
            out = (np.logical_and if isinstance(node.op, ast.And) else np.logical_or)(out, _truth(v, cols, n))
        return out
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        return np.logical_not(_truth(node.operand, cols, n))
    if isinstance(node, ast.Compare):
        out = np.ones((), bool)
        left = _value(node.left, cols, n)
        for op, right_node in zip(node.ops, node.comparators):
            right = _value(right_node, cols, n)
            out = out & _compare(_CMP[type(op)], left, right, n)
            left = right
        return out
    kind, v = _value(node, cols, n)  # a bare value: its truth (a non-empty string, a non-zero number)
    if kind == "obj":
        return np.asarray([bool(x) for x in np.asarray(v, dtype=object).ravel()], bool).reshape(np.shape(v))
    return np.asarray(v != ("" if kind == "str" else 0), bool)


def drive_name(motor_row: dict, gearbox_row: dict | None = None) -> str:
    """A drive in a buyer's words, from its catalog rows: each part's manufacturer and part number, the
    first clause of its description where the catalog has one, and the gearbox ratio, e.g. 'Maxon
    579165 (EC-i 52 Ø52 mm) + Maxon 223080 (Planetary Gearhead GP 52 C Ø52 mm) 3.5:1'."""

    def part(row: dict) -> str:
        said = str(row.get("description") or "").split(",")[0].strip()
        name = f"{str(row['manufacturer']).replace('_', ' ')} {row['ID']}"
        return f"{name} ({said})" if said else name

    if gearbox_row is None:
        return part(motor_row)
    return f"{part(motor_row)} + {part(gearbox_row)} {float(gearbox_row['ratio']):.4g}:1"


def compile_filter(expr: str, fields: tuple[str, ...], field: str = "filter") -> Filter:
    """A ``Filter`` for ``expr``: comparisons (chained too), and/or/not, field names,
    number/string/bool constants; anything else (calls, attributes, arithmetic) is refused, as are
    an empty expression and one beyond ``MAX_FILTER_CHARS`` characters, ``MAX_FILTER_DEPTH`` levels
    of nesting or ``MAX_FILTER_TERMS`` terms. Errors are one line with a position and a short excerpt."""
    if not isinstance(expr, str):
        raise InputError(field, f"must be a filter expression string, got {type(expr).__name__}")
    if len(expr) > MAX_FILTER_CHARS:
        raise InputError(field, f"{len(expr)} characters long; at most {MAX_FILTER_CHARS}")
    if not expr.strip():
        raise InputError(field, "empty filter expression")
    lead = len(expr) - len(expr.lstrip())
    text = expr.strip()
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as e:
        lines = text.split("\n")
        line = min(max(e.lineno or 1, 1), len(lines))
        col = len(lines[line - 1]) if not e.offset else e.offset - 1  # offset 0: the input ended early
        pos = lead + sum(len(ln) + 1 for ln in lines[: line - 1]) + col
        raise InputError(field, f"cannot parse {_at(expr, min(pos, len(expr)))}: {e.msg}") from None
    except (RecursionError, MemoryError):
        raise InputError(field, f"nested too deeply to parse (at most {MAX_FILTER_DEPTH} levels)") from None

    where = lambda node: _at(expr, lead + _char_pos(text, node))  # noqa: E731
    # Depth and terms first, without recursion (the checks below recurse only over bounded trees).
    stack, terms = [(tree.body, 1)], 0
    while stack:
        node, depth = stack.pop()
        nests = isinstance(node, _NESTING)
        if nests and depth > MAX_FILTER_DEPTH:
            raise InputError(field, f"nested more than {MAX_FILTER_DEPTH} levels deep {where(node)}")
        if isinstance(node, ast.Compare):
            terms += len(node.ops)
        elif isinstance(node, ast.BoolOp):
            terms += sum(not isinstance(v, _NESTING) for v in node.values)
        if terms > MAX_FILTER_TERMS:
            raise InputError(field, f"more than {MAX_FILTER_TERMS} terms (comparisons and bare values) {where(node)}")
        stack.extend((c, depth + nests) for c in ast.iter_child_nodes(node) if isinstance(c, ast.expr))

    used: set[str] = set()

    def check(node):
        if isinstance(node, ast.BoolOp) and isinstance(node.op, (ast.And, ast.Or)):
            return all(check(v) for v in node.values)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return check(node.operand)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant) \
                and isinstance(node.operand.value, (int, float)) and not isinstance(node.operand.value, bool):
            return True
        if isinstance(node, ast.Compare):
            bad = next((op for op in node.ops if type(op) not in _CMP), None)
            if bad is not None:
                raise InputError(field, f"only ==, !=, <, <=, >, >= compare; {type(bad).__name__} {where(node)}")
            return all(check(v) for v in (node.left, *node.comparators))
        if isinstance(node, ast.Name):
            if node.id not in fields:
                raise InputError(field, f"unknown field {quote(node.id)} {where(node)} (fields: {', '.join(fields)})")
            used.add(node.id)
            return True
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool)):
            return True
        raise InputError(field, f"{type(node).__name__} is not allowed {where(node)} "
                                f"(comparisons, and/or/not, field names and constants only)")

    check(tree.body)
    return Filter(expr, tree, tuple(sorted(used)))


# -------------------------------------------------------------------------------------------------
# reading

def _files(root: Path, suffix: str) -> list[Path]:
    return sorted(root.rglob(f"*{suffix}"))


def _read_rows(path: Path):
    """(line number, row dict) of a CSV with a header; the file and its header checked."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            if not reader.fieldnames or "key" not in [c.strip() for c in reader.fieldnames]:
                raise InputError("catalog", f"{path}:1: no 'key' column in the header")
            reader.fieldnames = [c.strip() for c in reader.fieldnames]
            return [(reader.line_num, row) for row in reader]
    except OSError as e:
        raise InputError("catalog", f"cannot read {path}: {e.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError("catalog", f"{path}: not a readable CSV file ({e})") from None


def _descriptions(root: Path, name: str) -> dict[str, str]:
    """key -> description from a merged ``motors_catalog.csv`` / ``gearboxes_catalog.csv`` beside the folders."""
    path = root / name
    if not path.is_file():
        return {}
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            return {(r.get("key") or "").strip(): (r.get("description") or "") for r in csv.DictReader(f)}
    except OSError as e:
        raise InputError("catalog", f"cannot read {path}: {e.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError("catalog", f"{path}: not a readable CSV file ({e})") from None


def _parse(kind: str, columns: dict, root: Path, strict: bool, skipped: list) -> dict[str, dict]:
    out: dict[str, dict] = {}
    where: dict[str, str] = {}
    for path in _files(root, f"_{kind}.csv"):
        rel = path.relative_to(root) if not strict else path
        for line, row in _read_rows(path):
            key = (row.get("key") or "").strip()
            try:
                if not key:
                    raise _Bad("key", "missing")
                if any(c in key for c in "\\/*"):
                    raise _Bad("key", "must not contain \\, / or *")
                if key in out:
                    raise _Bad("key", f"duplicate (first at {where[key]})")
                rec = {c: (row.get(c) or "").strip() for c in _TEXT}
                for col, (check, default) in columns.items():
                    rec[col] = _number(row, col, check, default)
            except _Bad as e:
                if strict:
                    what = kind[:-1] if kind != "gearboxes" else "gearbox"
                    raise InputError("catalog", f"{rel}:{line}: {what} {token(key) or '?'}: field {e.field!r} {e.message}") \
                        from None
                skipped.append(Skipped(str(rel), line, key or "?", e.field, e.message))
                continue
            rec["where"] = where[key] = f"{rel}:{line}"
            out[key] = rec
    return out


def _derive_motor(key: str, r: dict) -> None:
    """Speed limit, viscous friction and thermal resistance as the drive model uses them."""
    r["speed_max"] = r["max_int_speed"] if math.isfinite(r["max_int_speed"]) else r["omega_nl"]
    if math.isnan(r["speed_max"]):
        raise _Bad("omega_nl", "missing, and no max_int_speed: no speed limit")
    if math.isfinite(r["viscous_friction"]):
        r["nu"] = r["viscous_friction"]
    elif math.isfinite(r["I_nl"]) and math.isfinite(r["omega_nl"]):
        r["nu"] = r["k_t"] * r["I_nl"] / r["omega_nl"]  # the no-load loss as viscous friction at no-load speed
    else:
        r["nu"] = 0.0
    # Rth1 alone is a lumped winding-to-ambient resistance (MGDB's README)
    r["Rth"] = r["Rth1"] + (0.0 if math.isnan(r["Rth2"]) else r["Rth2"])


def _pairs(root: Path, motors: dict, gearboxes: dict, strict: bool) -> tuple[list[tuple[str, str]], int]:
    keys = sorted(gearboxes)
    pairs: set[tuple[str, str]] = set()
    entries = 0
    for path in _files(root, "_compatibility.csv"):
        try:
            with open(path, newline="", encoding="utf-8-sig") as f:
                lines = list(csv.reader(f))
        except OSError as e:
            raise InputError("catalog", f"cannot read {path}: {e.strerror}") from None
        except (UnicodeDecodeError, csv.Error) as e:
            raise InputError("catalog", f"{path}: not a readable CSV file ({e})") from None
        for line, row in enumerate(lines, 1):
            row = [x.strip() for x in row if x.strip()]
            if not row:
                continue
            m = row[0]
            entries += len(row) - 1
            if m not in motors:
                if strict:
                    raise InputError("catalog", f"{path}:{line}: unknown motor {quote(m)}")
                continue
            for g in row[1:]:
                if g.endswith("*"):
                    prefix = g[:-1]
                    i = bisect.bisect_left(keys, prefix)
                    hit = False
                    while i < len(keys) and keys[i].startswith(prefix):
                        pairs.add((m, keys[i]))
                        i += 1
                        hit = True
                    if strict and not hit:
                        raise InputError("catalog", f"{path}:{line}: partial key {quote(g)} matches no gearbox")
                elif g in gearboxes:
                    pairs.add((m, g))
                elif strict:
                    raise InputError("catalog", f"{path}:{line}: unknown gearbox {quote(g)}")
    return sorted(pairs), entries


def load(source: str | Path = SHIPPED) -> MgdbCatalog:
    """An MGDB-format catalog: ``"mgdb"`` (shipped, lenient) or a folder (strict). See the module note."""
    t0 = time.perf_counter()
    strict = str(source) != SHIPPED
    root = Path(source) if strict else data_path("mgdb")
    if not root.is_dir():
        raise InputError("catalog", f"{source}: not a folder of *_motors.csv, *_gearboxes.csv, *_compatibility.csv "
                                    f"(or 'mgdb' for the shipped catalog)")
    if not _files(root, "_motors.csv"):
        raise InputError("catalog", f"{source}: no *_motors.csv file in the folder")
    skipped: list[Skipped] = []
    motors = _parse("motors", MOTOR_COLUMNS, root, strict, skipped)
    for key in list(motors):
        try:
            _derive_motor(key, motors[key])
        except _Bad as e:
            file, line = motors[key]["where"].rsplit(":", 1)
            if strict:
                raise InputError("catalog", f"{file}:{line}: motor {token(key)}: field {e.field!r} {e.message}") from None
            skipped.append(Skipped(file, int(line), key, e.field, e.message))
            del motors[key]
    gearboxes = _parse("gearboxes", GEARBOX_COLUMNS, root, strict, skipped)
    for table, name in ((motors, "motors_catalog.csv"), (gearboxes, "gearboxes_catalog.csv")):
        desc = _descriptions(root, name)
        for k, r in table.items():
            r["description"] = desc.get(k, "")
    pairs, entries = _pairs(root, motors, gearboxes, strict)
    if strict:  # a user's values in other units (mN·m/A, g·cm²) load, with a warning, as from a TOML file
        for table, what, checks in ((motors, "motor", _PLAUSIBLE_MOTOR), (gearboxes, "gearbox", _PLAUSIBLE_GEARBOX)):
            labels = {f: label for f, (label, _) in checks.items()}
            for key, r in table.items():
                for bad in catalog.implausible({f: get(r) for f, (_, get) in checks.items()}, labels):
                    warnings.warn(f"{r['where']}: {what} {token(key)}: {bad}; check its units", InputWarning,
                                  stacklevel=2)
    return MgdbCatalog(str(source) if strict else SHIPPED, motors, gearboxes, tuple(pairs), entries,
                       tuple(skipped), time.perf_counter() - t0)


def is_mgdb(source: str | Path) -> bool:
    """Whether a ``--catalog`` value names an MGDB catalog (``mgdb`` or a folder) rather than a TOML file."""
    return str(source) == SHIPPED or Path(source).is_dir()
