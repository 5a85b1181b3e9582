"""MGDB catalogs: the shipped snapshot's known rows and counts, lenient and strict loading, the filter."""

import math

import pytest

from ankle_jax.physics import mgdb
from ankle_jax.errors import InputError

from catalogs import GOOD_G, GOOD_M
from catalogs import folder as _folder


@pytest.fixture(scope="module")
def cat():
    return mgdb.load()


def test_shipped_catalog_loads_with_the_papers_re40(cat):
    # how fast it loads is benchmarks/catalog_bench.py's
    re40 = cat.motor("MM_148867")  # Table I's RE40
    assert (re40["R"], re40["k_t"], re40["L"], re40["inertia"]) == (0.299, 0.0302, 0.082e-3, 142e-7)
    assert re40["description"].startswith("RE 40")
    assert math.isclose(re40["nu"], 0.0302 * 0.137 / re40["omega_nl"])  # k_t·I_nl/ω_nl, the TOML's 5.21e-6
    gb = cat.gearbox("MM_223097")
    assert (gb["ratio"], gb["efficiency"], gb["inertia"], gb["max_cont_torque"]) == (150.0, 0.68, 1.73e-6, 30.0)


def test_compatibility_counts(cat):
    # 61,718 entries as written (a Faulhaber partial key is one entry); expanded over every row
    # of the files they are 84,791 pairs, of which 84,392 join rows that pass the checks.
    assert cat.entries == 61718
    assert len(cat.pairs) == 84392
    assert "MM_223097" in cat.compatible("MM_148867")
    assert len(cat.motors) == 1026 and len(cat.gearboxes) == 2512


def test_shipped_skips_are_summarized_in_one_line(cat):
    line = cat.summary()
    assert "\n" not in line and "skipped 42 rows" in line
    assert "efficiency missing (31)" in line and "AM_HT01002-A00" in line
    assert {s.key for s in cat.skipped} >= {"AM_HT01002-A00", "TM_G30_KV290"}


def test_user_folder_reads_and_expands_partial_keys(tmp_path):
    c = mgdb.load(_folder(tmp_path, GOOD_M, GOOD_G, "CU_M1,CU_G1,CU_G2_R*\n"))
    assert c.pairs == (("CU_M1", "CU_G1"), ("CU_M1", "CU_G2_R5")) and not c.skipped
    motor, gearing = c.drive("CU_M1", "CU_G1", stage_efficiency=0.9)
    assert float(motor.current_max) == 1.0 / 0.05 and math.isclose(float(motor.eta_tr), 0.72)
    assert float(gearing.thermal_resistance) == 7.0 and math.isclose(float(gearing.mass), 0.5)


@pytest.mark.parametrize("motors, words", [
    (GOOD_M.replace(",0.2,1e-4", ",-0.2,1e-4"), ["my_motors.csv:2", "'R'", "CU_M1"]),
    (GOOD_M.replace(",0.3,3e-5", ",,3e-5"), ["my_motors.csv:2", "'mass'", "missing"]),
    (GOOD_M + GOOD_M, ["my_motors.csv:3", "duplicate"]),
    (GOOD_M.replace("1e-4", "0.85-3"), ["my_motors.csv:2", "'L'", "not a number"]),
])
def test_user_folder_bad_row_names_file_line_and_field(tmp_path, motors, words):
    with pytest.raises(InputError) as e:
        mgdb.load(_folder(tmp_path, motors, GOOD_G, "CU_M1,CU_G1\n"))
    assert all(w in str(e.value) for w in words) and "\n" not in str(e.value)


def test_unknown_and_incompatible_keys(tmp_path, cat):
    with pytest.raises(InputError, match="unknown motor 'NOPE'"):
        cat.drive("NOPE")
    with pytest.raises(InputError, match="does not fit motor MM_148867"):
        cat.drive("MM_148867", "FH_42GPT_R3.6:1")
    with pytest.raises(InputError, match="unknown gearbox"):
        mgdb.load(_folder(tmp_path, GOOD_M, GOOD_G, "CU_M1,CU_NONE\n"))


@pytest.mark.parametrize("expr, ok", [
    ('type == "BLDC" and mass_kg <= 0.6', True), ("not (mass_kg > 1) or k_t_Nm_per_A >= 0.1", True),
    ("0.1 < mass_kg <= 0.5", True), ("mass_kg <= -1 or type != 'DC'", True),
    ("__import__('os').system('x')", False), ("mass_kg + 1 > 2", False), ("mass_kg.real > 0", False),
    ("mass_kg in [1]", False), ("lambda: 1", False), ("bogus > 1", False), ("", False), ("mass_kg >", False),
])
def test_filter_is_safe(expr, ok):
    fields = tuple(mgdb.MOTOR_FIELDS)
    if ok:
        pred = mgdb.compile_filter(expr, fields)
        assert pred({**{f: 0.3 for f in fields}, "type": "BLDC"}) in (True, False)
    else:
        with pytest.raises(InputError):
            mgdb.compile_filter(expr, fields)


def test_select_filters_and_refuses_empty(cat):
    rows = cat.select("motors", 'type == "BLDC" and mass_kg <= 0.6')
    assert rows and all(r["type"] == "BLDC" and r["mass_kg"] <= 0.6 for r in rows)
    with pytest.raises(InputError, match="matches none"):
        cat.select("gearboxes", "ratio > 1e9")


def _one_line(e: pytest.ExceptionInfo, limit: int = 400) -> str:
    msg = str(e.value)
    assert "\n" not in msg and len(msg) <= limit, msg
    return msg


@pytest.mark.parametrize("size", [127_000, 850_000], ids=["127KB", "850KB"])
def test_a_huge_filter_is_refused_at_once_without_echoing_it(size):
    chain = " and ".join(["mass_kg > 0"] * (size // 16))
    with pytest.raises(InputError, match="characters long; at most 4000") as e:  # by its length, before parsing
        mgdb.compile_filter(chain, tuple(mgdb.MOTOR_FIELDS))
    assert "mass_kg" not in _one_line(e)


@pytest.mark.parametrize("nots", [1000, 10_000])
def test_deep_nesting_is_one_line_not_a_recursion_error(nots):
    with pytest.raises(InputError) as e:
        mgdb.compile_filter("not " * nots + "mass_kg > 0", tuple(mgdb.MOTOR_FIELDS))
    assert "nested" in _one_line(e) or "characters long" in str(e.value)


def test_depth_and_term_limits_are_exact(cat):
    fields = tuple(mgdb.MOTOR_FIELDS)
    ok_deep = "(" * 31 + "mass_kg > 0" + ")" * 31  # parentheses add no level
    assert mgdb.compile_filter(ok_deep, fields)
    assert mgdb.compile_filter("not " * 31 + "mass_kg > 0", fields)  # 31 nots + the comparison: 32 levels
    with pytest.raises(InputError, match="nested more than 32 levels deep at character 129"):
        mgdb.compile_filter("not " * 32 + "mass_kg > 0", fields)
    hundred = " or ".join(f"mass_kg > {i}" for i in range(100))
    assert len(cat.select("motors", hundred)) == len(cat.rows("motors")) - sum(
        not r["mass_kg"] > 0 for r in cat.rows("motors"))
    with pytest.raises(InputError, match="more than 100 terms"):
        mgdb.compile_filter(hundred + " or mass_kg > 100", fields)
    with pytest.raises(InputError, match="more than 100 terms"):
        mgdb.compile_filter("0 < " * 101 + "mass_kg", fields)  # a chained comparison counts each operator


@pytest.mark.parametrize("expr, words", [
    ("x" * 3000 + " > 1 and", ["cannot parse at the end (…'x"]),
    ("mass_kg > 1 " + "y" * 3000, ["cannot parse at character 13"]),
    ("mass_kg > 1 and " + "b" * 3000 + " > 1", ["unknown field 'bbbbbbbbbbb", "at character 17"]),
    ("mass_kg > 1 and __import__('os').system('" + "z" * 3000 + "')", ["Call is not allowed at character 17"]),
    ("mass_kg > 1 and\x00 k", ["cannot parse", "?"]),
    ("   ", ["empty filter expression"]),
], ids=["end", "syntax", "field", "call", "nul", "blank"])
def test_filter_errors_quote_a_short_excerpt_with_the_position(expr, words):
    with pytest.raises(InputError) as e:
        mgdb.compile_filter(expr, tuple(mgdb.MOTOR_FIELDS))
    msg = _one_line(e, limit=600)
    assert all(w in msg for w in words), msg
    assert msg.count("x") <= 60 and msg.count("y") <= 60 and msg.count("z") <= 60 and "\x00" not in msg
    fields = ", ".join(mgdb.MOTOR_FIELDS)
    assert len(msg.replace(fields, "")) <= 200, msg


def _reference(expr: str, row: dict) -> bool:
    """The filter's meaning on one row, written out by hand for the expressions below."""
    num = lambda v: isinstance(v, (int, float)) and not isinstance(v, str)  # noqa: E731
    return {
        "a": lambda r: r["type"] == "BLDC" and r["mass_kg"] <= 0.6,
        "b": lambda r: not (r["mass_kg"] > 1) or r["k_t_Nm_per_A"] >= 0.1,
        "c": lambda r: 0.1 < r["mass_kg"] <= 0.5 and r["type"] != "DC",
        "d": lambda r: r["no_load_current_A"] != 0.05,  # NaN rows: != holds, as in Python
        "e": lambda r: bool(r["description"]) and not r["mass_kg"] == "0.3" and num(r["mass_kg"]),
        "f": lambda r: r["key"] >= "MM_2" and r["gearboxes"] > 10,
    }[expr](row)


def test_vectorised_filter_means_what_the_rows_say(cat):
    exprs = {"a": 'type == "BLDC" and mass_kg <= 0.6', "b": "not (mass_kg > 1) or k_t_Nm_per_A >= 0.1",
             "c": "0.1 < mass_kg <= 0.5 and type != 'DC'", "d": "no_load_current_A != 0.05",
             "e": "description and not mass_kg == '0.3' and mass_kg", "f": "key >= 'MM_2' and gearboxes > 10"}
    rows = cat.rows("motors")
    for name, expr in exprs.items():
        want = [r["key"] for r in rows if _reference(name, r)]
        got = [r["key"] for r in cat.select("motors", expr)]
        assert got == want and 0 < len(got) < len(rows), expr
        pred = mgdb.compile_filter(expr, tuple(mgdb.MOTOR_FIELDS))
        assert [pred(r) for r in rows[:50]] == [_reference(name, r) for r in rows[:50]]


def test_a_filter_over_84k_rows_column_wise_keeps_the_rows_the_row_by_row_filter_keeps(cat):
    """(its speed, 65x the row-by-row filter's, is benchmarks/catalog_bench.py's)"""
    rows = {r["key"]: r for r in cat.rows("motors")}
    big = [rows[m] for m, _ in cat.pairs]  # a motor row per compatible pair
    assert len(big) == 84392
    pred = mgdb.compile_filter('type == "BLDC" and mass_kg <= 0.6 and 0.01 < k_t_Nm_per_A <= 0.5 '
                               'or not (voltage_V > 48)', tuple(mgdb.MOTOR_FIELDS))
    keep = pred.mask({f: [r[f] for r in big] for f in pred.fields}, len(big))
    assert keep.shape == (84392,) and keep.sum() == sum(pred(rows[k]) for k in (m for m, _ in cat.pairs))


def test_user_values_in_other_units_warn_as_the_toml_catalog_does(tmp_path):
    """k_t = 60.3 N·m/A (60.3 mN·m/A meant) loads, with the TOML catalog's plausibility warning."""
    import warnings

    from ankle_jax.errors import InputWarning

    motors = GOOD_M.replace(",0.05,0.2,", ",60.3,0.2,")
    gears = GOOD_G.replace(",1e-7,0.8,", ",1e-7,0.2,")  # a gearbox efficiency of 20 %
    with pytest.warns(InputWarning) as got:
        c = mgdb.load(_folder(tmp_path, motors, gears, "CU_M1,CU_G1\n"))
    msgs = [str(w.message) for w in got]
    assert c.motor("CU_M1")["k_t"] == 60.3
    assert any("my_motors.csv:2: motor CU_M1: k_t = 60.3 (plausible 0.001-1); check its units" in m for m in msgs)
    assert any("my_gearboxes.csv:2: gearbox CU_G1: efficiency = 0.2 (plausible 0.3-1)" in m for m in msgs)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        mgdb.load(_folder(tmp_path, GOOD_M, GOOD_G, "CU_M1,CU_G1\n"))  # plausible values: no warning
        mgdb.load()  # nor for the shipped catalog (its big motors are real)


def test_constants_and_mixed_types_compare_as_python_does(cat):
    rows = cat.rows("gearboxes")
    cases = {
        "1" + "0" * 400 + " > ratio": lambda r: 10**400 > r["ratio"],  # an integer beyond float64
        "-1" + "0" * 400 + " < ratio": lambda r: -10**400 < r["ratio"],
        "ratio == 'x'": lambda r: False, "ratio != 'x'": lambda r: False,  # a string against a number
        "(ratio > 5) < efficiency": lambda r: (r["ratio"] > 5) < r["efficiency"],
        "motors == True": lambda r: r["motors"] == 1, "1 < 2": lambda r: True, "''": lambda r: False,
        "not description": lambda r: not r["description"], "mass_kg != mass_kg": lambda r: False,
        "-1 < ratio < 50 != stages": lambda r: -1 < r["ratio"] < 50 != r["stages"],
    }
    for expr, want in cases.items():
        kept = {r["key"] for r in rows if want(r)}
        if kept:
            assert {r["key"] for r in cat.select("gearboxes", expr)} == kept, expr[:40]
        else:
            with pytest.raises(InputError, match="matches none"):
                cat.select("gearboxes", expr)


def test_an_integer_float64_cannot_hold_compares_exactly():
    pred = mgdb.compile_filter("gearboxes == 9007199254740993", tuple(mgdb.MOTOR_FIELDS))
    assert not pred({"gearboxes": 9007199254740992.0}) and pred({"gearboxes": 9007199254740993})
