"""Reading a cube while a sweep writes it: never a false 'not readable' or 'corrupted', and an
unfinished cube answers 'none yet (k of N chunks done)', never a final 'no feasible design'."""

import os
import subprocess
import sys
import threading
import time

import pytest

import ankle_jax as aj
from ankle_jax.store import cube
from grids import PEA_CHUNKED_TOML

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GRID = PEA_CHUNKED_TOML.format(chunk_cells=2000)
BAD_WORDS = ("not a readable", "corrupt", "Traceback", "no feasible design")


def test_reads_during_a_sweep_never_look_corrupted(tmp_path, run_cli):
    cfg = tmp_path / "g.toml"
    cfg.write_text(GRID)
    out = tmp_path / "c.h5"
    p = subprocess.Popen([sys.executable, "-m", "ankle_jax", "sweep", str(cfg), "-o", str(out), "--quiet"],
                         env={**os.environ, "PYTHONPATH": ROOT}, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    reads, incomplete = 0, 0
    try:
        deadline = time.time() + 240
        while p.poll() is None and time.time() < deadline:
            if not out.exists():
                time.sleep(0.01)
                continue
            for args in (("best", out, "--top", "1"), ("pareto", out, "--no-store")):
                r = run_cli(*args)
                reads += 1
                assert not any(w in r.output for w in BAD_WORDS), (args, r.output)
                assert r.exit_code == 0 or r.one_line_error("none yet", "chunks done"), (args, r.output)
                incomplete += "INCOMPLETE" in r.output or "none yet" in r.output
        _, err = p.communicate(timeout=240)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err.decode()[-2000:]
    assert reads >= 4 and incomplete >= 1, (reads, incomplete)


def test_a_file_being_extended_is_retried_not_called_corrupted(pea_cube, tmp_path):
    path = tmp_path / "c.h5"
    data = pea_cube.read_bytes()
    path.write_bytes(data[: len(data) - 4096])  # the writer has recorded an end of file it has not written yet
    with cube.writer_lock(path):
        t = threading.Timer(0.5, lambda: path.write_bytes(data))
        t.start()
        with aj.open_cube(path) as c:  # retried until the file is whole
            assert c.complete
        t.join()
        path.write_bytes(data[: len(data) - 4096])
        with pytest.raises(aj.InputError, match="is being written") as e:
            aj.open_cube(path)
        assert "not a readable" not in str(e.value) and "corrupt" not in str(e.value)
    with pytest.raises(aj.InputError, match="not a readable HDF5 file"):  # no writer: it is broken
        aj.open_cube(path)
    (tmp_path / "c.h5.lock").write_text("")  # a lock file a killed writer left, held by no one
    t0 = time.monotonic()
    with pytest.raises(aj.InputError, match="not a readable HDF5 file"):
        aj.open_cube(path)
    assert time.monotonic() - t0 < 3


@pytest.fixture(scope="module")
def unfinished_infeasible(tmp_path_factory):
    path = tmp_path_factory.mktemp("unfinished") / "u.h5"
    spec = aj.GridSpec.from_dict({"topology": "pea", "motors": ["RE40"], "gait": {"samples": 200},
                                  "axes": {"n": [780, 800], "k_p": [0, 100], "theta_eq_deg": [0]},
                                  "run": {"chunk_cells": 2}})
    res = aj.sweep(spec, path, max_chunks=1)
    assert not res.complete and res.chunks == 2
    return path


def test_unfinished_cube_says_none_yet(unfinished_infeasible, tmp_path, run_cli):
    p = unfinished_infeasible
    r = run_cli("best", p)
    assert r.exit_code == 0 and "RE40: none yet (1 of 2 chunks done)" in r.output, r.output
    assert "no feasible design" not in r.output
    for args in (("pareto", p, "--no-store"), ("refine", p), ("report", p, "-o", tmp_path / "r"),
                 ("plot", "feasibility", p, "-o", tmp_path / "f"), ("plot", "pareto", p, "-o", tmp_path / "p")):
        r = run_cli(*args)
        assert r.one_line_error("none yet (1 of 2 chunks done)"), (args, r.output)
    with pytest.raises(aj.InputError, match=r"none yet \(1 of 2 chunks done\)"):
        aj.pareto(p, store=False)


def test_finished_cube_without_feasible_design_is_final(infeasible_cube, run_cli):
    r = run_cli("pareto", infeasible_cube, "--no-store")
    assert r.one_line_error("no feasible design in the cube"), r.output
    assert "none yet" not in r.output
