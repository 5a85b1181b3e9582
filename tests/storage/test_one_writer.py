"""One writer for every kind of sweep file (plain cube, set cube, drive file): killed writers resume to
the uninterrupted file, a full disk stops cleanly and resumes, damaged bytes never give another
answer, changed inputs are refused by name, and the writer's lock comes before anything is touched;
and whichever kind it wrote, ``best`` answers it through one interface."""

import dataclasses
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import xarray as xr
import pytest

import ankle_jax as aj
from ankle_jax import workflows
from ankle_jax.physics import model
from ankle_jax.store import cube
from catalogs import COMPAT3, GEARS3, MOTORS3, folder
from gaitsets import MINE_AND_NATURAL

ROOT = Path(__file__).resolve().parents[2]
KILLER = ROOT / "tests" / "killer.py"
KINDS = ("plain", "set", "drive", "drive_set")
#: Grid specs (one gait, a set) keeping each (motor, n)'s front: drive files of the paper's motors.
#: Killed twice here over one gait (the set's on the Dask cluster, tests/workflows/test_dask_sweep.py):
#: both are the drive file's writer and resume, as drive and drive_set are.
FRONT_KINDS = ("plain_front",)
#: Catalog drives reduced over no axis ([reduce] axes = []): every design stored, the same writer.
ALL_KINDS = ("drive_all",)
WINTER = ROOT / "data" / "winter1991_natural_cadence_ankle.csv"

GRID = """topology = "pea"
motors = ["RE40", "RE50"]
[gait]
source = "{csv}"
stride_time = 1.1396
samples = 100
[axes]
n = {{logspace = [50, 800, 12]}}
k_p = {{linspace = [0, 1500, 10]}}
theta_eq_deg = [-5, 0, 5, 10]
[run]
chunk_cells = 100
"""
SET = MINE_AND_NATURAL
DRIVES = """catalog = "{cat}"
chunk_drives = 2
[axes]
stage_ratio = {{logspace = [1, 10, 20]}}
k_s = [400.0, "inf"]
k_p = [0.0, 200.0, 400.0]
[gait]
source = "{csv}"
stride_time = 1.1396
samples = 100
[model]
driver_current = 40.0
u_max = 60.0
"""


def _inputs(d: Path) -> dict:
    """The input files of each kind in ``d``: a gait CSV, a grid spec, a set TOML, a drive catalog and spec."""
    d.mkdir(parents=True, exist_ok=True)
    csv = d / "mine.csv"
    shutil.copy(WINTER, csv)
    (d / "grid.toml").write_text(GRID.format(csv=csv))
    (d / "redgrid.toml").write_text(GRID.format(csv=csv).replace("[gait]", 'reduce = ["k_p", "theta_eq_deg"]\n[gait]'))
    # over a set each condition names its gait: the grid's own [gait] source and stride time are refused
    (d / "setgrid.toml").write_text(GRID.format(csv=csv).replace(f'source = "{csv}"\nstride_time = 1.1396\n', ""))
    (d / "set.toml").write_text(SET.format(csv=csv))
    front = GRID.format(csv=csv).replace("[run]\nchunk_cells = 100\n", "") + \
        '[reduce]\nkeep = ["front", "E_elec_J", "actuator_mass_kg"]\n'
    (d / "front.toml").write_text(front)
    (d / "setfront.toml").write_text(front.replace(f'source = "{csv}"\nstride_time = 1.1396\n', ""))
    (d / "cat").mkdir(exist_ok=True)
    folder(d / "cat", MOTORS3, GEARS3, COMPAT3)
    (d / "drives.toml").write_text(DRIVES.format(cat=d / "cat", csv=csv))
    (d / "drivesall.toml").write_text(DRIVES.format(cat=d / "cat", csv=csv) + "[reduce]\naxes = []\n")
    # catalog drives over the set, each (drive, stage ratio)'s (energy, mass) front kept (a drive per chunk:
    # a full disk then stops it between chunks as for the other kinds)
    (d / "drivesset.toml").write_text(DRIVES.format(cat=d / "cat", csv=csv).replace("chunk_drives = 2", "chunk_drives = 1").replace(
        f'[gait]\nsource = "{csv}"\nstride_time = 1.1396\nsamples = 100\n',
        f'[conditions]\ngait_set = "{d / "set.toml"}"\n[reduce]\nkeep = ["front", "E_elec_J", "actuator_mass_kg"]\n'))
    return {"csv": csv, "grid": d / "grid.toml", "redgrid": d / "redgrid.toml", "setgrid": d / "setgrid.toml",
            "set": d / "set.toml", "drives": d / "drives.toml", "drivesset": d / "drivesset.toml", "cat": d / "cat",
            "front": d / "front.toml", "setfront": d / "setfront.toml", "drivesall": d / "drivesall.toml"}


def command(kind: str, inp: dict, out) -> list[str]:
    """The command that writes ``out`` (the same command resumes it)."""
    if kind in ("plain", "reduced"):
        return ["sweep", str(inp["grid" if kind == "plain" else "redgrid"]), "-o", str(out), "--quiet"]
    if kind == "set":
        return ["sweep", str(inp["setgrid"]), "--gait-set", str(inp["set"]), "-o", str(out), "--quiet"]
    if kind == "plain_front":
        return ["sweep", str(inp["front"]), "-o", str(out), "--quiet"]
    if kind == "set_front":
        return ["sweep", str(inp["setfront"]), "--gait-set", str(inp["set"]), "-o", str(out), "--quiet"]
    spec = {"drive_set": "drivesset", "drive_all": "drivesall"}.get(kind, "drives")
    return ["drives", str(inp[spec]), "-o", str(out), "--quiet",
            "--top", "3"]


def datasets(path) -> dict[str, bytes]:
    """Every dataset of the file: its values' bytes (what a byte-identical resume must reproduce)."""
    out = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            v = np.asarray(obj[()])
            out[name] = repr(v.tolist()).encode() if v.dtype.kind == "O" else v.tobytes()

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def files(tmp_path_factory, run_cli):
    """The inputs and the uninterrupted file of each kind (and a reduced plain cube)."""
    d = tmp_path_factory.mktemp("one_writer")
    inp = _inputs(d / "in")
    ref = {}
    for kind in (*KINDS, *FRONT_KINDS, *ALL_KINDS, "reduced"):
        ref[kind] = d / f"ref_{kind}.h5"
        r = run_cli(*command(kind, inp, ref[kind]))
        assert r.exit_code == 0, r.output
    return inp, ref


def _same_as(path, ref):
    a, b = datasets(path), datasets(ref)
    assert set(a) == set(b)
    for k in b:
        assert a[k] == b[k], k


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("moment", ["close"])  # after_done and mid_chunk: test_killed_twice_...
def test_sigkill_then_the_same_command_gives_the_uninterrupted_file(files, run_cli, tmp_path, kind, moment):
    inp, ref = files
    out = tmp_path / "out.h5"
    p = subprocess.run([sys.executable, str(KILLER), moment, *command(kind, inp, out)], env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == -signal.SIGKILL, p.stderr[-2000:]
    assert out.exists()
    with h5py.File(out, "r", locking=False, swmr=True, libver="latest") as f:
        done = f["done"][...]
    assert done.sum() < done.size or moment == "close"
    r = run_cli(*command(kind, inp, out))
    assert r.exit_code == 0, r.output
    _same_as(out, ref[kind])
    assert aj.open_dataset(out).sizes == aj.open_dataset(ref[kind]).sizes


@pytest.mark.parametrize("kind", KINDS + FRONT_KINDS + ALL_KINDS)
def test_killed_twice_then_the_same_command_gives_the_uninterrupted_file(files, run_cli, tmp_path, kind):
    """SIGKILL mid-chunk, then SIGKILL again in the resumed run after its first chunk: the third run
    completes the file byte for byte as one uninterrupted run."""
    inp, ref = files
    out = tmp_path / "out.h5"
    for moment in ("mid_chunk", "after_done"):
        p = subprocess.run([sys.executable, str(KILLER), moment, *command(kind, inp, out)], env=_env(),
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == -signal.SIGKILL, (moment, p.stderr[-2000:])
    r = run_cli(*command(kind, inp, out))
    assert r.exit_code == 0, r.output
    _same_as(out, ref[kind])


@pytest.mark.parametrize("kind", KINDS)
def test_disk_full_stops_in_one_line_and_resumes_byte_identical(files, small_disk, kind):
    inp, ref = files
    out = small_disk / "out.h5"
    ballast = small_disk / "ballast"
    # room for the file's header and half its chunked data, beyond the reservation of one chunk (1.25 x its
    # raw bytes and a 1 MiB margin; a compressible file stores far less than it reserves): the disk fills
    # up mid-sweep
    with h5py.File(ref[kind], "r") as f:
        big = [f[n] for n in f if isinstance(f[n], h5py.Dataset) and f[n].chunks and f[n].id.get_num_chunks() > 1
               and n != "done"]
        chunked = sum(d.id.get_storage_size() for d in big)
        raw_chunk = sum(d.size * d.dtype.itemsize for d in big) // f["done"].size
    free = shutil.disk_usage(small_disk).free
    room = int(1.25 * raw_chunk) + (1 << 20) + chunked // 2
    ballast.write_bytes(b"\0" * (free - room - (os.path.getsize(ref[kind]) - chunked)))
    cmd = [sys.executable, "-m", "ankle_jax", *command(kind, inp, out), "--force"]
    r = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and ": estimate " not in ln]
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert len(lines) == 1 and "no space left on device" in lines[0] and "Traceback" not in r.stderr, r.stderr
    with h5py.File(out, "r") as f:
        done = f["done"][...].astype(bool)
    assert 0 < done.sum() < done.size
    ballast.unlink()
    r = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    _same_as(out, ref[kind])


def _data_bytes(path) -> list[tuple[int, int]]:
    """(offset, size) of every dataset's stored data: each chunk, or the contiguous block."""
    spans = []

    def visit(name, obj):
        if not isinstance(obj, h5py.Dataset) or obj.id.get_storage_size() == 0:
            return
        if obj.chunks:
            for i in range(obj.id.get_num_chunks()):
                info = obj.id.get_chunk_info(i)
                spans.append((info.byte_offset, info.size))
        elif obj.id.get_offset() is not None:
            spans.append((obj.id.get_offset(), obj.id.get_storage_size()))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return spans


def _equal(a, b) -> bool:
    if set(a.variables) != set(b.variables) or a.attrs != b.attrs:
        return False
    return all(a[k].dims == b[k].dims and np.array_equal(a[k].values, b[k].values,
                                                          equal_nan=a[k].dtype.kind == "f") for k in b.variables)


@pytest.mark.parametrize("kind", KINDS)
def test_random_bit_flips_never_give_another_answer(files, run_cli, tmp_path, kind):
    inp, ref = files
    path = tmp_path / "flipped.h5"
    shutil.copy(ref[kind], path)
    want = aj.open_dataset(path)
    best = run_cli("best", path)
    assert best.exit_code == 0, best.output
    answer = lambda r: [ln for ln in r.lines if "done in" not in ln]  # noqa: E731  (but the timings)
    spans = _data_bytes(path)
    weights = np.asarray([s for _, s in spans], float)
    rng = random.Random(20260101 + KINDS.index(kind))
    outcomes = {"same": 0, "refused": 0}
    for i in range(200):
        off, size = spans[rng.choices(range(len(spans)), weights)[0]]
        at, bit = off + rng.randrange(size), 1 << rng.randrange(8)
        with open(path, "r+b") as f:
            f.seek(at)
            b = f.read(1)[0]
            f.seek(at)
            f.write(bytes([b ^ bit]))
        try:
            try:
                got = aj.open_dataset(path)
            except aj.InputError as e:
                msg = str(e)
                assert "\n" not in msg and str(path) in msg, msg
                if isinstance(e, aj.StorageError):
                    assert "damaged" in msg and "'" in msg, msg  # names the dataset or attribute
                outcomes["refused"] += 1
            else:
                assert _equal(got, want), (i, at)
                outcomes["same"] += 1
            if i % 20 == 0:  # the commands read it too: the same answer, or one line
                r = run_cli("best", path)
                assert answer(r) == answer(best) or r.one_line_error(str(path)), r.output
        finally:
            with open(path, "r+b") as f:
                f.seek(at)
                f.write(bytes([b]))
    assert outcomes["refused"] > 50, outcomes  # most bytes are metric data: their checksums catch the flip


def test_a_damaged_json_attribute_is_one_line_naming_it(files, tmp_path, run_cli):
    _, ref = files
    for kind in ("plain", "reduced", "set", "drive"):
        path = tmp_path / f"{kind}.h5"
        shutil.copy(ref[kind], path)
        data = bytearray(path.read_bytes())
        at = data.find({"set": b'"motor_tables"', "drive": b'"catalog_rows"'}.get(kind, b'"identity"'))
        assert at > 0
        data[at + 3] ^= 0x01
        path.write_bytes(bytes(data))
        with pytest.raises(aj.StorageError, match="attribute 'meta'.*damaged") as e:
            aj.open_dataset(path)
        assert str(path) in str(e.value) and "\n" not in str(e.value)
        r = run_cli("best", path)
        assert r.one_line_error(str(path), "attribute 'meta'", "damaged"), r.output


@pytest.mark.parametrize("key", ["meta", "tile", "grid_axes", "reduced_over"])
def test_a_plain_cubes_json_is_checked_against_its_sha256(files, tmp_path, key):
    """Each JSON attribute of a plain cube (format "1.2") is refused by name when its text no longer
    matches its sha256, or when the sha256 is gone."""
    _, ref = files
    path = tmp_path / "c.h5"
    for change in ("value", "checksum gone"):
        shutil.copy(ref["plain"], path)
        with h5py.File(path, "r+") as f:
            if change == "value":  # still valid JSON, of the same kind: only the checksum tells
                text = f.attrs[key]
                f.attrs[key] = ('["x"]' if text == "[]" else "[1, " + text[1:] if text.startswith("[") else
                                '{"x": 1, ' + text[1:])
                json.loads(f.attrs[key])
            else:
                del f.attrs[f"{key}_sha256"]
        with pytest.raises(aj.StorageError, match=f"attribute '{key}' of / is damaged") as e:
            aj.open_dataset(path)
        assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_a_plain_cubes_damaged_done_flags_are_one_line(files, run_cli, tmp_path, monkeypatch):
    """The done flags carry Fletcher-32: a flipped bit is named, never a chunk silently undone or done."""
    from ankle_jax.store import _hdf5

    monkeypatch.setattr(_hdf5, "READ_RETRY_S", 0.2)  # the resuming sweep holds the lock: no writer to wait for
    inp, ref = files
    path = tmp_path / "c.h5"
    shutil.copy(ref["plain"], path)
    with h5py.File(path, "r") as f:
        info = f["done"].id.get_chunk_info(0)
    with open(path, "r+b") as f:
        f.seek(info.byte_offset)
        b = f.read(1)[0]
        f.seek(info.byte_offset)
        f.write(bytes([b ^ 0x01]))
    with pytest.raises(aj.StorageError, match="dataset 'done' is damaged") as e:
        aj.open_dataset(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    before = path.read_bytes()
    r = run_cli(*command("plain", inp, path))
    assert r.one_line_error(str(path), "'done' is damaged", "--overwrite"), r.output
    assert path.read_bytes() == before


def _delete(f, name) -> None:
    """Delete a dataset along dimension scales, detached first (their lists keep no reference to it)."""
    for i, d in enumerate(f[name].dims):
        for scale in list(d.values()):
            f[name].dims[i].detach_scale(scale)
    del f[name]


def as_format11(path) -> None:
    """Turn a plain cube of this release (format "1.2") into what the release before it wrote
    (format "1.1"): the dims named by the spec's axes (/motor, /n, argmin_n), no drives' coordinates."""
    with h5py.File(path, "r+") as f:
        for name in ("motor", "gearbox", "gearbox_ratio", "n"):
            if name in f:
                _delete(f, name)
        for new, old in (("drive", "motor"), ("ratio", "n"), ("argmin_drive", "argmin_motor"),
                         ("argmin_ratio", "argmin_n")):
            if new in f:
                f.move(new, old)
                if old in ("motor", "n"):
                    f[old].make_scale(old)
        f.attrs["ankle_jax_cube"] = "1.1"


def as_format1(path) -> None:
    """Turn a plain cube of this release (format "1.2") into what earlier releases wrote (format "1",
    tested equal by ``scripts/compare_release.py`` to a cube of the previous release): format "1.1"'s
    names, /done without its checksum nor the ``chunk`` scale, the JSON attributes without their sha256."""
    as_format11(path)
    with h5py.File(path, "r+") as f:
        done = f["done"][...]
        del f["done"], f["chunk"]
        d = f.create_dataset("done", data=done, chunks=(min(done.size, 1 << 16),), fillvalue=0)
        d.attrs["comment"] = "1 where the work chunk (tile) is written; C order over the tiles"
        for key in ("meta", "tile", "grid_axes", "reduced_over"):
            del f.attrs[f"{key}_sha256"]
        f.attrs["ankle_jax_cube"] = "1"


@pytest.mark.parametrize("kind, fmt", [("plain", "1"), ("reduced", "1"), ("reduced", "1.1")])
def test_a_cube_of_earlier_releases_reads_in_the_one_layout_and_resumes_in_its_own(files, run_cli, tmp_path, kind,
                                                                                   fmt):
    inp, ref = files
    path = tmp_path / "old.h5"
    shutil.copy(ref[kind], path)
    (as_format1 if fmt == "1" else as_format11)(path)
    assert _equal(aj.open_dataset(path), aj.open_dataset(ref[kind]))  # dims drive, ratio; motor(drive), n(drive, ratio)
    assert aj.open_dataset(path)["E_elec_J"].dims[:2] == ("drive", "ratio")
    with aj.open_cube(path) as c:
        assert c.format == fmt and c.complete
    if kind == "plain":  # the commands read it through the same readers (report and refine: seconds of
        # compilation more, for no other read of the file)
        for args in (["best", path, "--json", tmp_path / "best.json"], ["pareto", path],
                     ["explore", path, "-o", tmp_path / "x.html"],
                     ["plot", "feasibility", path, "-o", tmp_path / "feasibility"]):
            r = run_cli(*args)
            assert r.exit_code == 0, (args, r.output)
        assert cube.read_group(path, "pareto") is not None  # pareto wrote its group into the old cube
    # a partial old cube: the same command computes the missing chunks and keeps the file's layout
    with h5py.File(path, "r+") as f:
        f["done"][1:] = 0
    r = run_cli(*command(kind, inp, path))
    assert r.exit_code == 0, r.output
    assert _equal(aj.open_dataset(path), aj.open_dataset(ref[kind]))
    with h5py.File(path, "r") as f:
        assert f.attrs["ankle_jax_cube"] == fmt and "drive" not in f and f["n"].ndim == 1
        assert ("argmin_k_p" in f) == (kind == "reduced") and "argmin_ratio" not in f
        if fmt == "1":
            assert "chunk" not in f and "meta_sha256" not in f.attrs
            assert f["done"][...].all() and not f["done"].fletcher32


def as_earlier_set(path) -> None:
    """Turn a set cube of this release into what the release before it wrote: dims ``motor`` and ``n``
    (named by the spec's axes), no drives' coordinates (``motor``, ``gearbox``, ``gearbox_ratio``, ``n``)
    and none of the day's aggregates it did not store (``binding_ratio``, ``actuator_mass_day_kg``)."""
    old = {"drive": "motor", "ratio": "n", "argmin_ratio": "argmin_n", "grid_ratio": "grid_n"}
    with h5py.File(path, "r+") as f:
        spec = json.loads(f.attrs["variables"])
        for name in ("motor", "gearbox", "gearbox_ratio", "n", *SINCE):
            _delete(f, name)
            del spec[name]
        for new, was in old.items():
            if new in f:
                f.move(new, was)
                if was in ("motor", "n"):
                    f[was].make_scale(was)
        spec = {old.get(k, k): {**v, "dims": [old.get(d, d) for d in v["dims"]]} for k, v in spec.items()}
        chunking = json.loads(f.attrs["chunking"])
        for key in ("grid_axes", "reduced_over"):
            chunking["tile"][key] = [old.get(a, a) for a in chunking["tile"][key]]
        cube._put_json(f, "variables", spec)
        cube._put_json(f, "chunking", chunking)


#: The day's aggregates a set cube stores since the release before it.
SINCE = ("binding_ratio", "actuator_mass_day_kg")


def test_a_set_cube_of_the_earlier_layout_reads_in_the_one_layout_and_resumes_in_its_own(files, run_cli, tmp_path):
    inp, ref = files
    path = tmp_path / "old.h5"
    shutil.copy(ref["set"], path)
    as_earlier_set(path)
    was, new = aj.open_dataset(path), aj.open_dataset(ref["set"]).drop_vars(list(SINCE))
    assert was["E_elec_J"].dims == new["E_elec_J"].dims == ("condition", "drive", "ratio", "k_p", "theta_eq_deg")
    assert _equal(was, new)
    a, b = aj.best(path), aj.best(ref["set"])
    assert a.table() == b.table()
    # the same answers, less the lightest and the least system mass that only a stored day's mass gives
    assert a.best.lightest is None and b.best.lightest is not None
    assert a.recommendation == workflows.set_recommendation(
        dataclasses.replace(b.best, lightest=None, least_system_mass=None), b.topology)
    with h5py.File(path, "r+") as f:
        f["done"][1:] = 0
    r = run_cli(*command("set", inp, path))
    assert r.exit_code == 0, r.output
    assert _equal(aj.open_dataset(path), new)
    with h5py.File(path, "r") as f:
        assert "drive" not in f and "gearbox" not in f and f["n"].ndim == 1


@pytest.mark.parametrize("kind, change, names", [
    ("plain", "csv", "gait differs"),
    ("set", "csv", "condition 'mine' (gait samples) differs"),
    ("drive", "csv", "gait samples differs"),
    ("drive", "catalog", "catalog rows differs"),
    ("drive_set", "csv", "gait samples differs"),
])
def test_resume_with_a_changed_input_is_refused_naming_it(files, run_cli, tmp_path, kind, change, names):
    inp0, ref = files
    inp = _inputs(tmp_path / "in")
    out = tmp_path / "out.h5"
    shutil.copy(ref[kind], out)
    # the copied file was written from the same inputs at another path: nothing to redo
    r = run_cli(*command(kind, inp, out))
    assert r.exit_code == 0, r.output
    before = out.read_bytes()
    if change == "csv":  # the moment column ×1.3, under the same file name
        lines = inp["csv"].read_text().splitlines()
        body = [ln if ln.startswith("#") or ln.startswith("percent") else
                ",".join([*ln.split(",")[:2], repr(round(float(ln.split(",")[2]) * 1.3, 6))]) for ln in lines]
        inp["csv"].write_text("\n".join(body) + "\n")
    else:  # one catalog row: motor CU_A's winding resistance
        p = inp["cat"] / "my_motors.csv"
        p.write_text(p.read_text().replace("CU_A,Me,A,BLDC,48,0.05,0.15", "CU_A,Me,A,BLDC,48,0.05,0.16"))
    r = run_cli(*command(kind, inp, out))
    assert r.one_line_error("different sweep", names), r.output
    assert out.read_bytes() == before


@pytest.mark.parametrize("kind", KINDS)
def test_failed_overwrite_while_another_writer_runs_leaves_its_file_intact(files, run_cli, tmp_path, kind):
    inp, ref = files
    out = tmp_path / "out.h5"
    shutil.copy(ref[kind], out)
    before = out.read_bytes()
    with cube.writer_lock(out):  # another writer holds the file
        t0 = time.perf_counter()
        r = run_cli(*command(kind, inp, out), "--overwrite")
        took = time.perf_counter() - t0
    assert r.one_line_error("being written by another sweep"), r.output
    assert out.read_bytes() == before and took < 10
    _same_as(out, ref[kind])
    aj.open_dataset(out)


def test_two_drive_sweeps_into_one_file_the_second_refused_at_once(files, run_cli, tmp_path):
    inp, ref = files
    out = tmp_path / "same.h5"
    first = subprocess.Popen([sys.executable, str(KILLER), "slow", *command("drive", inp, out)], env=_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not Path(str(out) + ".lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        t0 = time.perf_counter()
        r = run_cli(*command("drive", inp, out))
        assert r.one_line_error("--output", "being written by another sweep"), r.output
        assert time.perf_counter() - t0 < 5  # refused before any computation
        assert first.wait(timeout=300) == 0, first.stderr.read()[-2000:]
    finally:
        if first.poll() is None:
            first.kill()
    _same_as(out, ref["drive"])


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("command_", ["best", "pareto", "refine"])
def test_json_output_equal_to_the_input_is_refused(files, run_cli, tmp_path, kind, command_):
    _, ref = files
    path = tmp_path / "mine.h5"
    shutil.copy(ref[kind], path)
    args = [command_, path, "--json", path] + (["--top", "1"] if command_ == "refine" else [])
    r = run_cli(*args)
    assert r.one_line_error("--json", "input"), r.output
    aj.open_dataset(path)  # still the sweep's file


def test_output_equal_to_an_input_file_is_refused(files, run_cli):
    inp, _ = files
    for kind, target in (("plain", inp["csv"]), ("set", inp["set"]), ("drive", inp["drives"]),
                         ("drive", inp["cat"] / "my_motors.csv")):
        before = target.read_bytes()
        r = run_cli(*command(kind, inp, target))
        assert r.one_line_error("input"), r.output
        assert target.read_bytes() == before


@pytest.mark.parametrize("kind", (*KINDS, *ALL_KINDS, "reduced"))
def test_xarray_opens_every_kind_with_named_dims(files, kind):
    xr = pytest.importorskip("xarray")
    _, ref = files
    with xr.open_dataset(ref[kind], engine="h5netcdf") as ds:
        dims = {name: v.dims for name, v in ds.variables.items()}
    phony = {n: d for n, d in dims.items() if any(x.startswith("phony_dim") for x in d)}
    assert not phony, phony
    # the work chunks' flags lie along their own dim (not one of an axis of the same length: the plain
    # cube's 10 chunks and 10 k_p values)
    assert dims["done"] == ("chunk",) and dims["chunk"] == ("chunk",)
    want = {"plain": ("drive", "ratio", "k_p", "theta_eq_deg"),
            "set": ("condition", "drive", "ratio", "k_p", "theta_eq_deg"),
            "drive": ("drive", "ratio"), "drive_set": ("condition", "drive", "ratio", "front"),
            "reduced": ("drive", "ratio"), "drive_all": ("drive", "ratio", "k_s", "k_p")}[kind]
    assert dims["E_elec_J"] == want  # the one layout on every kind
    if kind in ("plain", "set", "reduced"):  # a paper motor is a drive with an ideal gearbox, n its ratio
        assert dims["motor"] == dims["gearbox"] == dims["gearbox_ratio"] == ("drive",)
        assert dims["n"] == ("drive", "ratio")
        with xr.open_dataset(ref[kind], engine="h5netcdf") as ds:
            assert (ds["n"].values == ds["ratio"].values[None, :]).all() and (ds["gearbox_ratio"] == 1).all()
            assert list(ds["motor"].values) == list(ds["drive"].values)
    if kind == "reduced":
        assert dims["argmin_k_p"] == dims["argmin_theta_eq_deg"] == want
        assert dims["grid_k_p"] == ("grid_k_p",) and dims["grid_theta_eq_deg"] == ("grid_theta_eq_deg",)
    if kind in ("set", "drive_set"):
        assert dims["E_elec_weighted_J"] == want[1:]
        with xr.open_dataset(ref[kind], engine="h5netcdf") as ds:  # the same coordinates on every kind over a set
            assert {k: ds[k].attrs for k in ("condition", "weight")} == {
                "condition": {"units": "", "comment": "condition name"},
                "weight": {"units": "day-1", "comment": "strides per day"}}
    with h5py.File(ref[kind], "r") as f:
        for a in want:
            assert "units" in f[a].attrs, a


def test_readers_during_a_write_and_incomplete_files_are_one_line(files, tmp_path):
    _, ref = files
    p = tmp_path / "bare.h5"
    with h5py.File(p, "w") as f:
        f.attrs["ankle_jax_cube"] = "2"
        f.attrs["kind"] = "set"
    with pytest.raises(aj.InputError, match="no 'meta' attribute") as e:
        aj.open_dataset(p)
    assert "\n" not in str(e.value)
    with h5py.File(p, "w") as f:
        f.attrs["ankle_jax_cube"] = "1"
    with pytest.raises(aj.InputError, match="no 'meta' attribute"):
        aj.open_cube(p)
    for attr, fmt in (("ankle_jax_set_cube", "set-1"), ("ankle_jax_drive_cube", "drive-1")):
        with h5py.File(p, "w") as f:
            f.attrs[attr] = fmt
        with pytest.raises(aj.InputError, match=f"old '{fmt}' file.*remake it with") as e:
            aj.open_dataset(p)
    # a set file with two of its chunks undone, its lock held: "being written (N of M chunks)"
    w = tmp_path / "w.h5"
    shutil.copy(ref["set"], w)
    with h5py.File(w, "r+") as f:
        f["done"][:2] = 0
        total = f["done"].shape[0]
    with cube.writer_lock(w):
        with pytest.raises(aj.InputError, match=rf"being written \({total - 2} of {total} chunks\)"):
            aj.open_dataset(w)
    with pytest.raises(aj.InputError, match="unfinished set sweep"):
        aj.open_dataset(w)
    doc = json.loads(aj.open_dataset(ref["set"]).attrs["meta"])
    assert doc["objective"] == "weighted E_elec_J"


@pytest.mark.parametrize("kind", ["set", "drive", "drive_set"])
def test_a_damaged_chunk_is_recomputed_by_the_same_command(files, run_cli, tmp_path, kind):
    inp, ref = files
    out = tmp_path / "out.h5"
    shutil.copy(ref[kind], out)
    with h5py.File(out, "r") as f:
        info = f["E_elec_J"].id.get_chunk_info(1)
    with open(out, "r+b") as f:
        f.seek(info.byte_offset + info.size // 2)
        b = f.read(1)[0]
        f.seek(info.byte_offset + info.size // 2)
        f.write(bytes([b ^ 0x10]))
    with pytest.raises(aj.StorageError, match="'E_elec_J' is damaged"):
        aj.open_dataset(out)
    r = run_cli(*command(kind, inp, out))
    assert r.exit_code == 0, r.output
    _same_as(out, ref[kind])


@pytest.mark.parametrize("axes", ['stage_ratio = {logspace = [1, 10, 1000000]}\nk_s = [400.0, "inf"]\n',
                                  'stage_ratio = [2.0]\nk_s = {linspace = [100, 1000, 400]}\n'
                                  'k_p = {linspace = [0, 500, 1000]}\ntheta_eq_deg = {linspace = [-5, 5, 100]}\n'])
@pytest.mark.parametrize("output", [False, True])
def test_absurd_drive_sweeps_are_refused_up_front_in_one_line(files, run_cli, tmp_path, axes, output):
    inp, _ = files
    spec = tmp_path / "big.toml"
    spec.write_text(f'catalog = "{inp["cat"]}"\n[axes]\n{axes}[gait]\nsamples = 100\n')
    t0 = time.perf_counter()
    r = run_cli("drives", spec, "--quiet", *(["-o", tmp_path / "big.h5"] if output else []))
    assert r.one_line_error("memory"), r.output
    assert time.perf_counter() - t0 < 20 and not (tmp_path / "big.h5").exists()


def test_overwrite_without_a_drive_file_is_refused(files, run_cli):
    inp, _ = files
    r = run_cli("drives", inp["drives"], "--overwrite", "--quiet")
    assert r.one_line_error("--overwrite", "-o"), r.output


def test_a_drive_file_into_a_folder_it_cannot_write_is_refused_before_the_sweep(files, run_cli, tmp_path, monkeypatch):
    """Permissions are checked before any drive is computed (root ignores a folder's mode bits, so the
    check itself is made to see a read-only folder)."""
    from ankle_jax.engine import drive_sweep

    inp, _ = files
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == ro else real(p, mode, **kw))

    def no_sweep(*a, **k):
        raise AssertionError("the sweep started")

    monkeypatch.setattr(drive_sweep, "drive_plan", no_sweep)
    for kind in ("drive", "drive_set"):
        r = run_cli(*command(kind, inp, ro / "x.h5"))
        assert r.one_line_error("cannot write", "permission denied"), r.output
    assert not any(ro.iterdir())


def _space_args(kind: str, inp: dict) -> tuple[Path, dict]:
    """The spec file and keywords of ``aj.sweep`` that make ``command(kind)``'s file."""
    return {"plain": (inp["grid"], {}), "set": (inp["setgrid"], {"gait_set": str(inp["set"])}),
            "drive": (inp["drives"], {}), "drive_set": (inp["drivesset"], {})}[kind]


@pytest.mark.parametrize("kind", KINDS)
def test_one_entry_point_writes_every_kind_as_the_command_line_does(files, tmp_path, kind):
    """``aj.sweep(space, path)`` makes the file the CLI makes (every dataset byte for byte), and
    ``aj.sweep(space)`` the same values in memory."""
    inp, ref = files
    spec, kw = _space_args(kind, inp)
    out = tmp_path / "api.h5"
    aj.sweep(spec, out, **kw)
    _same_as(out, ref[kind])
    mem = aj.sweep(spec, **kw)
    want = aj.open_dataset(ref[kind])
    assert mem.sizes == want.sizes and set(mem.data_vars) == set(want.data_vars)
    for k in want.data_vars:
        np.testing.assert_array_equal(mem[k].values, want[k].values, err_msg=k)


def test_one_entry_point_refuses_what_does_not_apply(files, tmp_path):
    inp, _ = files
    with pytest.raises(aj.InputError) as e:
        aj.sweep(inp["drives"], tmp_path / "x.h5", shards=tmp_path / "s")
    assert e.value.field == "shards" and not (tmp_path / "x.h5").exists()
    with pytest.raises(aj.InputError) as e:
        aj.sweep(aj.SweepSpec.load(inp["grid"]), tmp_path / "x.h5", mass=80.0)
    assert e.value.field == "mass"
    with pytest.raises(aj.InputError) as e:
        aj.sweep(inp["drivesset"], max_in_memory=10)
    assert e.value.field == "path"
    with pytest.raises(aj.InputError) as e:
        aj.sweep(42, tmp_path / "x.h5")
    assert e.value.field == "space"


def test_large_coordinates_are_deflated_and_read_back_exactly(tmp_path):
    """Tens of thousands of drive names are written once, deflated (not 8 MB as they are), and read
    back through h5py and xarray unchanged; small coordinates stay as they are."""
    from ankle_jax.store import cube

    names = np.asarray([f"MM_{i:08d}+FH_GEARBOX_{i % 97:03d}_R{i % 13}:1" for i in range(20_000)])
    coords = {"drive": (("drive",), names, {"units": "", "comment": "motor key + gearbox key"}),
              "ratio": (("ratio",), np.array([2.0, 5.0]), {"units": "1", "comment": "r_s"})}
    variables = {"x": (("drive", "ratio"), np.float64, np.nan, {"units": "1", "comment": "a value"})}
    w = cube.CubeWriter.create_dataset(tmp_path / "c.h5", kind="drive", coords=coords, variables=variables,
                                       chunking={"blocks": {"dim": "drive", "size": 64}}, meta={}, identity={})
    w.close()
    with h5py.File(tmp_path / "c.h5") as f:
        assert f["drive"].compression == "gzip" and f["drive"].id.get_storage_size() < names.nbytes / 10
        assert f["ratio"].compression is None
    ds = xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf")
    assert list(ds["drive"].values) == list(names)
    ds.close()


def test_chunks_holding_only_the_fill_value_are_not_stored(tmp_path):
    """A chunk of nothing but the fill value (a front file's drives that keep no design) takes no room:
    HDF5, xarray and a resume read it as the fill value; a chunk with one value is stored whole."""
    coords = {"drive": (("drive",), np.asarray([f"d{i}" for i in range(256)]), {"units": "", "comment": "drive"})}
    variables = {"x": (("drive",), np.float64, np.nan, {"units": "1", "comment": "a value"}),
                 "k": (("drive",), np.int64, -1, {"units": "1", "comment": "an index"})}
    w = cube.CubeWriter.create_dataset(tmp_path / "c.h5", kind="drive", coords=coords, variables=variables,
                                       chunking={"blocks": {"dim": "drive", "size": 64}}, meta={}, identity={})
    x, k = np.full(256, np.nan), np.full(256, -1)
    x[70], k[70] = 1.5, 3  # chunk 1 holds a value
    for cid in range(4):
        w.write_chunk(cid, {"x": x[cid * 64:(cid + 1) * 64], "k": k[cid * 64:(cid + 1) * 64]})
    w.close()
    with h5py.File(tmp_path / "c.h5") as f:
        assert f["x"].id.get_num_chunks() == 1 and f["k"].id.get_num_chunks() == 1
        assert f["done"][...].all()
        np.testing.assert_array_equal(f["x"][...], x)
        np.testing.assert_array_equal(f["k"][...], k)
    ds = xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf")
    np.testing.assert_array_equal(ds["x"].values, x)
    ds.close()
    w = cube.CubeWriter.resume(tmp_path / "c.h5")
    assert w.verify() == []  # the chunks never stored are not damaged ones
    w.close()


@pytest.mark.parametrize("kind", (*KINDS, *FRONT_KINDS, "reduced"))
def test_best_answers_every_kind_through_one_interface(files, kind):
    """Whatever wrote the file, ``best`` gives an ``Answer``: the file's kind, a recommendation, the
    least overloaded (none here: each file has feasible designs), the refined designs, ``as_dict()``,
    and ``table()``: every design the kind lists, in its order, with the same design columns."""
    _, ref = files
    a = aj.best(ref[kind], top=3)
    assert isinstance(a, aj.Answer)
    assert a.kind == aj.workflows.kind_of(ref[kind]) == {"plain": "plain", "reduced": "plain", "set": "set"}.get(
        kind, "drive")
    assert isinstance(a.recommendation, str) and a.recommendation
    assert a.closest == [] and list(a.refined) == []
    assert a.as_dict()["recommendation"] == a.recommendation
    rows = a.table()
    if a.kind == "drive":
        own = [(r["drive"], i, r) for i, r in enumerate(a.rows, 1)]
    else:
        listed = a.motors if a.kind == "plain" else a.designs
        own = [(m, i, r) for m, rs in listed.items() for i, r in enumerate(rs, 1)]
    assert rows and len(rows) == len(own)
    for got, (group, rank, r) in zip(rows, own):
        assert (got["group"], got["rank"]) == (group, rank)
        assert {"motor", "n", "k_s", "k_p", "theta_eq_deg", "at_limit", "at_edge"} <= set(got)
        assert {k: got[k] for k in r} == r  # the kind's own row, the absent springs at their neutral values
        assert all(got[k] == v for k, v in model.ABSENT.items() if k not in r)
