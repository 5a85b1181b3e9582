#!/usr/bin/env python3
"""The outputs of this checkout are unchanged against a previous release (a refactor must change no number).

    python3 scripts/compare_release.py [--ref REF] [--workdir DIR] [--keep] [--self-test] [--serial]

REF (a git revision; default the 0.1.0 release) is exported with ``git archive`` into a scratch
directory. Every command then runs twice through the CLI only, ``python3 -m ankle_jax ...``, once
with PYTHONPATH=<the REF tree> and once with PYTHONPATH=<this checkout> (its working tree, edits
included), each in its own output directory (the two side by side unless --serial), and the
outputs are compared:

  reproduce --json              identical JSON
  evaluate --json --timeseries  identical JSON and CSV, for a few designs
  sweep CONFIG -o CUBE --quiet  the README's sea_ups grid, its reduced variant and a small pea grid:
                                every group, dataset (dtype, shape, values with NaN equal to NaN,
                                chunking and filters) and attribute equal; the root 'meta' JSON
                                equal except its 'created' and 'version' keys; a cube of format
                                "1.1" or "1.2" against one of format "1" differs exactly as documented
                                (docs/cube.md): its format, the /chunk scale of /done, /done's
                                Fletcher-32, and the sha256 of each root JSON attribute; "1.2"
                                against "1" or "1.1" besides: the dims /motor, /n named /drive,
                                /ratio (a comment each), the drives' coordinates /motor,
                                /gearbox, /gearbox_ratio, /n(drive, ratio), a CF
                                'coordinates' attribute naming them on every dataset along
                                /drive, and a reduced axis's values at the root (/grid_<dim>),
                                all checked
  best CUBES --json             identical except the cube paths, and the keys added since
                                (``BEST_ADDED``: ranking by mass), which old documents lack
  pareto CUBE --json --no-store identical except the cube path (2 and 3 objectives)
  refine CUBE --top 4           on a copy of the pea cube: the 'refined' group's datasets identical,
                                its attributes identical except 'seconds', 'created', 'version'

One line per comparison, ``same`` or ``DIFFERENT: <first difference>``; exit status 0 only when
every comparison is the same, 1 otherwise. This script imports nothing from ankle_jax: it reads
the JSON, CSV and HDF5 files the two CLIs wrote.

--self-test compares REF with a scratch copy of this checkout whose supply-voltage default is
changed (u_max 48.0 -> 47.0); it exits 0 only when that change is detected.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

#: the 0.1.0 release
DEFAULT_REF = "a76e44c1eacc97ed0242bf142eb34867242dca6b"

CHECKOUT = Path(__file__).resolve().parents[1]

#: the README's "Grid specification" example, its reduced variant, and a small pea grid
README_GRID = """\
topology = "sea_ups"
motors = ["RE40", "RE50"]
{reduce}
[gait]
samples = 400

[axes]
n = {{logspace = [50, 800, 100]}}
k_s = {{logspace = [100, 2000, 24], rigid = true}}
k_p = {{linspace = [0, 1500, 101]}}
theta_eq_deg = [-10, -5, 0, 5, 10]
"""
GRIDS = {
    "sea_ups": README_GRID.format(reduce=""),
    "sea_ups_reduced": README_GRID.format(reduce='reduce = ["k_p", "theta_eq_deg"]'),
    "pea": """\
topology = "pea"
motors = ["RE40", "RE50"]

[gait]
samples = 400

[axes]
n = {logspace = [50, 800, 40]}
k_p = {linspace = [0, 1500, 31]}
theta_eq_deg = [-10, -5, -1, 0, 5, 10]
""",
}

DESIGNS = {
    "pea_RE40": ["--topology", "pea", "--n", "251", "--kp", "564", "--theta-eq", "-1", "--motor", "RE40"],
    "sea_RE50": ["--topology", "sea", "--n", "248", "--ks", "330", "--motor", "RE50"],
    "sea_ups_RE40": ["--topology", "sea_ups", "--n", "246", "--ks", "2000", "--kp", "590", "--theta-eq", "-1"],
}

PARETO = {
    "pea_2": ("pea", "E_elec_J,P_elec_peak_W"),
    "sea_ups_2": ("sea_ups", "E_elec_J,P_elec_peak_W"),
    "sea_ups_3": ("sea_ups", "E_elec_J,P_elec_peak_W,reflected_inertia_kgm2"),
    "sea_ups_reduced_2": ("sea_ups_reduced", "E_elec_J,P_elec_peak_W"),
}

#: root 'meta' keys that differ between any two runs
META_VOLATILE = ("created", "version")
#: 'refined' group attributes that differ between any two runs
REFINED_VOLATILE = ("seconds", "created", "version")
#: dataset creation properties compared besides the values
LAYOUT = ("chunks", "compression", "compression_opts", "shuffle", "fletcher32", "scaleoffset")
#: plain cubes, format "1" -> "1.1" (docs/cube.md): the root JSON attributes that gained their sha256
#: beside them, and what /done and its new /chunk scale hold (as ``_attr`` renders them)
JSON_CHECKED = ("meta", "tile", "grid_axes", "reduced_over")
DONE_NEW_ATTRS = {"DIMENSION_LIST": ["object", [1], [["object", [1], ["<ref /chunk>"]]]], "units": "1"}
CHUNK_ATTRS = {"CLASS": "DIMENSION_SCALE", "NAME": "chunk", "units": "1", "comment": "work chunk id",
               "REFERENCE_LIST": ["{'names': ['dataset', 'dimension'], 'formats': ['O', '<u4'], 'offsets': [0, 8], "
                                  "'itemsize': 16}", [1], [["<ref /done>", ["uint32", 0]]]]}

#: plain cubes, format "1.1" -> "1.2" (docs/cube.md): the one layout's names (a paper motor is a drive,
#: n its ratio) for the old dims and an argmin of them, and the drives' coordinates added
ONE_LAYOUT = {"motor": "drive", "n": "ratio", "argmin_motor": "argmin_drive", "argmin_n": "argmin_ratio"}
DRIVE_COORDS = ("motor", "gearbox", "gearbox_ratio", "n")
DIM_COMMENTS = {"drive": "motor name (an ideal gearbox)", "ratio": "the gear ratio n (an ideal gearbox: r_g = 1, n = ratio)"}


class Failed(Exception):
    """A command failed in one of the trees (reported as a difference)."""


# ---------------------------------------------------------------------------------------------
# running the two trees

class Tree:
    def __init__(self, label: str, src: Path, out: Path):
        self.label, self.src, self.out = label, src, out
        out.mkdir(parents=True, exist_ok=True)
        self.env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        self.env.update(PYTHONPATH=str(src), MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")

    def run(self, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
        """``python3 -m ankle_jax ARGS`` in this tree's output directory."""
        p = subprocess.run([sys.executable, "-m", "ankle_jax", *args], cwd=self.out, env=self.env,
                           capture_output=True, text=True, timeout=timeout)
        if p.returncode != 0:
            tail = (p.stderr.strip() or p.stdout.strip()).splitlines()[-1:] or [""]
            raise Failed(f"{self.label}: 'ankle-jax {' '.join(args)}' exited {p.returncode}: {tail[0]}")
        return p

    def check_import(self) -> str:
        """The ankle_jax this tree's runs import must be the tree's own (not an installed copy)."""
        p = subprocess.run([sys.executable, "-c", "import ankle_jax; print(ankle_jax.__file__)"],
                           cwd=self.out, env=self.env, capture_output=True, text=True, timeout=120)
        if p.returncode != 0:
            raise SystemExit(f"{self.label}: cannot import ankle_jax from {self.src}: {p.stderr.strip()}")
        where = Path(p.stdout.strip()).resolve()
        if not where.is_relative_to(self.src.resolve()):
            raise SystemExit(f"{self.label}: PYTHONPATH={self.src} imports ankle_jax from {where}")
        return str(where)


def export(ref: str, dest: Path) -> str:
    """``git archive REF`` of this repository, unpacked into ``dest``; returns the commit id."""
    sha = subprocess.run(["git", "-C", str(CHECKOUT), "rev-parse", "--verify", f"{ref}^{{commit}}"],
                         capture_output=True, text=True)
    if sha.returncode != 0:
        raise SystemExit(f"--ref {ref}: not a commit of {CHECKOUT}: {sha.stderr.strip()}")
    sha = sha.stdout.strip()
    tar = subprocess.run(["git", "-C", str(CHECKOUT), "archive", "--format=tar", sha], capture_output=True, check=True)
    dest.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(tar.stdout)) as t:
        t.extractall(dest, filter="data")
    return sha


def mutant(dest: Path) -> str:
    """A copy of this checkout's package and data with the u_max default 48.0 changed to 47.0."""
    for d in ("ankle_jax", "data"):
        shutil.copytree(CHECKOUT / d, dest / d, ignore=shutil.ignore_patterns("__pycache__"))
    places = []
    for f in sorted((dest / "ankle_jax").rglob("*.py")):
        lines = f.read_text(encoding="utf-8").splitlines(keepends=True)
        changed = False
        for i, line in enumerate(lines):
            if re.search(r"u[_-]max", line) and "48.0" in line:
                lines[i] = line.replace("48.0", "47.0")
                places.append(f"{f.relative_to(dest)}:{i + 1}")
                changed = True
        if changed:
            f.write_text("".join(lines), encoding="utf-8")
    if not places:
        raise SystemExit("--self-test: no u_max default 48.0 found to change")
    return ", ".join(places)


# ---------------------------------------------------------------------------------------------
# comparing

def _same_float(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def diff_json(a, b, where: str = "") -> str | None:
    """The first difference of two JSON values (exact: floats bit-equal, NaN equal to NaN), or None."""
    at = where or "top level"
    if type(a) is not type(b):
        return f"{at}: {a!r} ({type(a).__name__}) vs {b!r} ({type(b).__name__})"
    if isinstance(a, dict):
        if list(a) != list(b):
            only_a, only_b = sorted(set(a) - set(b)), sorted(set(b) - set(a))
            if only_a or only_b:
                return f"{at}: keys only in old {only_a}, only in new {only_b}"
            return f"{at}: key order {list(a)} vs {list(b)}"
        for k in a:
            d = diff_json(a[k], b[k], f"{where}.{k}" if where else k)
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{at}: {len(a)} items vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = diff_json(x, y, f"{where}[{i}]")
            if d:
                return d
        return None
    if isinstance(a, float):
        return None if _same_float(a, b) else f"{at}: {a!r} vs {b!r}"
    return None if a == b else f"{at}: {a!r} vs {b!r}"


def load_json(path: Path):
    return json.loads(path.read_text(encoding="utf-8"))


def mask(doc, *paths: tuple):
    """``doc`` with the values at the given key paths ('*' = every list item) replaced by '<path>'."""
    for path in paths:
        _mask(doc, list(path))
    return doc


def drop_added(old, new, *paths: tuple):
    """``new`` less the keys at the given paths ('*' = every list item or dict value; the last item a
    key) that ``old`` lacks there: the keys a release documents as added, every other key compared."""
    for path in paths:
        _drop(old, new, list(path))
    return new


def _drop(old, new, path):
    key, rest = path[0], path[1:]
    if not rest:
        if isinstance(new, dict) and isinstance(old, dict) and key in new and key not in old:
            del new[key]
        return
    if key == "*":
        pairs = (zip(old, new) if isinstance(old, list) and isinstance(new, list) else
                 ((old[k], new[k]) for k in new if k in old) if isinstance(old, dict) and isinstance(new, dict)
                 else ())
    else:
        pairs = [(old[key], new[key])] if isinstance(old, dict) and isinstance(new, dict) and key in old and key in new \
            else []
    for o, n in pairs:
        _drop(o, n, rest)


#: Keys ``best --json`` added since earlier releases (ranking by mass, a cap): each cube's ``by``,
#: ``max_energy_J`` and ``mass_note``, each design's float64 ``spring_mass_kg`` and ``actuator_mass_kg``.
BEST_ADDED = [("cubes", "*", k) for k in ("by", "max_energy_J", "mass_note")] + \
    [("cubes", "*", group, "*", "*", k) for group in ("motors",) for k in ("spring_mass_kg", "actuator_mass_kg")] + \
    [("cubes", "*", "closest", "*", k) for k in ("spring_mass_kg", "actuator_mass_kg")]


def _mask(node, path):
    key, rest = path[0], path[1:]
    if key == "*":
        items = range(len(node)) if isinstance(node, list) else []
    else:
        items = [key]
    for k in items:
        try:
            child = node[k]
        except (KeyError, IndexError, TypeError):
            continue
        if rest:
            _mask(child, rest)
        else:
            node[k] = "<path>"


def _attr(v, f: h5py.File | None = None):
    """An HDF5 attribute as a comparable Python value; object references (dimension scales) become
    the names of the objects they point at, compound values tuples."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, h5py.Reference):
        return f"<ref {f[v].name if f is not None and v else None}>"
    if isinstance(v, np.void) and v.dtype.names:
        return tuple(_attr(v[k], f) for k in v.dtype.names)
    if isinstance(v, np.ndarray):
        if v.dtype.kind in "OV":
            return (str(v.dtype) if v.dtype.kind == "V" else "object", v.shape,
                    [_attr(x, f) for x in v.reshape(-1)])
        return (str(v.dtype), v.shape, [x.decode() if isinstance(x, bytes) else x for x in v.reshape(-1).tolist()])
    if isinstance(v, np.generic):
        return (str(v.dtype), v.item())
    return v


def _as_old_layout(v):
    """A rendered attribute of a format "1.2" cube in format "1.1"'s names: references to the drives'
    coordinates (dimension scales list them) dropped, the one layout's dims named as before."""
    if isinstance(v, tuple) and len(v) == 3 and isinstance(v[2], list):
        items = [x for x in v[2] if not (isinstance(x, tuple) and x and isinstance(x[0], str)
                                         and x[0] in {f"<ref /{c}>" for c in DRIVE_COORDS})]
        return (v[0], (len(items),) + tuple(v[1][1:]) if v[1] else v[1], [_as_old_layout(x) for x in items])
    if isinstance(v, (tuple, list)):
        return type(v)(_as_old_layout(x) for x in v)
    if isinstance(v, str):
        for old, new in ONE_LAYOUT.items():
            if v in (f"<ref /{new}>", new):
                return f"<ref /{old}>" if v.startswith("<ref") else old
    return v


def diff_attrs(oa, ob, where: str, *, skip=(), json_keys=(), one_layout: bool = False) -> str | None:
    """First difference of the attributes of two HDF5 objects (``one_layout``: ``ob`` of a format "1.2"
    cube, its attributes read in format "1.1"'s names)."""
    a, b = oa.attrs, ob.attrs
    ka, kb = set(a.keys()) - set(skip), set(b.keys()) - set(skip)
    if ka != kb:
        return f"{where}: attributes only in old {sorted(ka - kb)}, only in new {sorted(kb - ka)}"
    for k in sorted(ka):
        va, vb = _attr(a[k], oa.file), _attr(b[k], ob.file)
        if one_layout:
            vb = _as_old_layout(vb)
        if k in json_keys:
            d = diff_json(json.loads(va), json.loads(vb), f"{where}@{k}")
        else:
            d = diff_json(_plain(va), _plain(vb), f"{where}@{k}")
        if d:
            return d
    return None


def _plain(v):
    """Tuples (from _attr) as lists, so diff_json walks them; NaN stays NaN."""
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


def diff_dataset(a: h5py.Dataset, b: h5py.Dataset, where: str, *, layout=LAYOUT) -> str | None:
    if a.dtype != b.dtype:
        return f"{where}: dtype {a.dtype} vs {b.dtype}"
    if a.shape != b.shape:
        return f"{where}: shape {a.shape} vs {b.shape}"
    for prop in layout:
        pa, pb = getattr(a, prop), getattr(b, prop)
        if pa != pb:
            return f"{where}: {prop} {pa!r} vs {pb!r}"
    if a.is_virtual != b.is_virtual:
        return f"{where}: virtual {a.is_virtual} vs {b.is_virtual}"
    x, y = a[()], b[()]
    if isinstance(x, np.ndarray) and x.dtype.kind in "fc":
        same = np.array_equal(x, y, equal_nan=True)
    else:
        same = np.array_equal(x, y)
    if not same:
        if isinstance(x, np.ndarray) and x.shape:
            bad = x != y
            if x.dtype.kind in "fc":
                bad &= ~(np.isnan(x) & np.isnan(y))
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            return (f"{where}: {int(bad.sum())} of {x.size} values differ, first at {first}: "
                    f"{x[first]!r} vs {y[first]!r}")
        return f"{where}: {x!r} vs {y!r}"
    return None


def format_1_1(fa: h5py.File, fb: h5py.File) -> str | None:
    """Where a new plain cube of format "1.1" departs from the old one of format "1" otherwise than
    documented, or None. Documented: the format; /chunk, int64 0..N-1, Fletcher-32, the dimension
    scale of /done (and nothing else); /done Fletcher-32 with a ``units`` attribute; each root JSON
    attribute's sha256, equal to that of its text (the texts themselves compared as before)."""
    if "chunk" in fa or any(f"{k}_sha256" in fa.attrs for k in JSON_CHECKED):
        return "/: the old cube of format '1' holds a part of format '1.1'"
    for k in JSON_CHECKED:
        want = hashlib.sha256(_attr(fb.attrs[k]).encode()).hexdigest() if k in fb.attrs else None
        got = _attr(fb.attrs.get(f"{k}_sha256"))
        if got != want:
            return f"/@{k}_sha256: {got!r}, not the sha256 of /@{k} {want!r}"
    c, d = fb.get("chunk"), fb["done"]
    if not isinstance(c, h5py.Dataset):
        return "/chunk: missing in new"
    if c.dtype != np.int64 or not np.array_equal(c[()], np.arange(d.shape[0])) or not c.fletcher32:
        return (f"/chunk: {c.dtype} {c[()]!r} (fletcher32 {c.fletcher32}), not int64 0..{d.shape[0] - 1} "
                "with Fletcher-32")
    got = {k: _plain(_attr(v, fb)) for k, v in c.attrs.items()}
    if got != CHUNK_ATTRS:
        return f"/chunk: attributes {got!r}, not {CHUNK_ATTRS!r}"
    if fa["done"].fletcher32 or not d.fletcher32:
        return f"/done: fletcher32 {fa['done'].fletcher32!r} vs {d.fletcher32!r}, not False vs True"
    for k, v in DONE_NEW_ATTRS.items():
        if k in fa["done"].attrs or k not in d.attrs or _plain(_attr(d.attrs[k], fb)) != v:
            return f"/done@{k}: not only in new, as {v!r}"
    return None


def format_1_2(fb: h5py.File) -> str | None:
    """Where a new plain cube of format "1.2" holds the drives' coordinates otherwise than documented,
    or None. Documented: /motor, /gearbox (""), /gearbox_ratio (1.0) along /drive, the motors' names
    as /drive holds them; /n along (/drive, /ratio), each row the ratio axis, where it is stored; a
    ``comment`` on /drive and /ratio (``DIM_COMMENTS``); a CF ``coordinates`` attribute naming those
    on every dataset along /drive (and on no other); each reduced axis's values at the root as
    /grid_<dim> (a dimension scale, /grid/<axis>'s values)."""
    drives = fb["drive"][()]
    want = {"motor": drives, "gearbox": np.asarray([b""] * len(drives), dtype=object),
            "gearbox_ratio": np.ones(len(drives))}
    if "ratio" in fb:
        want["n"] = np.broadcast_to(fb["ratio"][()], (len(drives), fb["ratio"].shape[0]))
    for name in DRIVE_COORDS:
        if (name in want) != (name in fb):
            return f"/{name}: {'missing in' if name in want else 'unexpected in'} new"
        if name not in fb:
            continue
        got, dims = fb[name][()], ["drive", "ratio"][:fb[name].ndim]
        if not np.array_equal(np.asarray(got, dtype=object if got.dtype.kind in "OS" else None), want[name]):
            return f"/{name}: {got!r}, not {want[name]!r}"
        refs = [d[0].name if len(d) else None for d in fb[name].dims]
        if refs != [f"/{d}" for d in dims]:
            return f"/{name}: along {refs}, not {dims}"
    for name, comment in DIM_COMMENTS.items():
        if name in fb and _attr(fb[name].attrs.get("comment")) != comment:
            return f"/{name}@comment: {_attr(fb[name].attrs.get('comment'))!r}, not {comment!r}"
    reduced = json.loads(_attr(fb.attrs["reduced_over"]))
    for axis in reduced:  # a reduced axis's values at the root, as /grid holds them
        name = "grid_" + ONE_LAYOUT.get(axis, axis)
        if name not in fb or not np.array_equal(fb[name][()], fb["grid"][axis][()]):
            return f"/{name}: missing in new or not /grid/{axis}"
        if _attr(fb[name].attrs.get("CLASS")) != "DIMENSION_SCALE":
            return f"/{name}: not a dimension scale"
    extra = sorted(k for k in fb if k.startswith("grid_") and k[5:] not in
                   {ONE_LAYOUT.get(a, a) for a in reduced})
    if extra:
        return f"/{extra[0]}: unexpected in new"
    coordinates = " ".join(name for name in DRIVE_COORDS if name in want)
    for name, obj in fb.items():  # each dataset along the drives names their coordinates (CF)
        if not isinstance(obj, h5py.Dataset) or name in DRIVE_COORDS or name in ("drive", "ratio") \
                or name.startswith("grid_"):
            continue
        along = obj.ndim and len(obj.dims[0]) and obj.dims[0][0].name == "/drive"
        got = _attr(obj.attrs.get("coordinates"))
        if got != (coordinates if along else None):
            return f"/{name}@coordinates: {got!r}, not {coordinates if along else None!r}"
    return None


def _members(f: h5py.File, under: str | None) -> dict[str, str]:
    """name -> 'group' / 'dataset' of everything in the file (or below group ``under``)."""
    out = {}
    root = f[under] if under else f
    root.visititems(lambda name, obj: out.__setitem__(name, "group" if isinstance(obj, h5py.Group) else "dataset"))
    return out


def diff_cube(pa: Path, pb: Path, *, group: str | None = None, skip_attrs=()) -> str | None:
    """The differences of two HDF5 files (or of one group in each; ``skip_attrs`` for that group):
    the first one in full (datasets before attributes, so a changed number comes first), then
    how many objects differ and which; None when there is none."""
    found: list[str] = []
    with h5py.File(pa, "r", locking=False) as fa, h5py.File(pb, "r", locking=False) as fb:
        # a plain cube of format "1.1" against "1": the documented differences checked, then left out
        old_fmt, new_fmt = (_attr(f.attrs.get("ankle_jax_cube")) for f in (fa, fb))
        new_format = group is None and old_fmt == "1" and new_fmt in ("1.1", "1.2")
        one_layout = group is None and old_fmt in ("1", "1.1") and new_fmt == "1.2"
        skip_root, skip_done, done_layout = ("meta",), (), LAYOUT
        if new_format:
            found.append(format_1_1(fa, fb))
            skip_root = ("meta", "ankle_jax_cube", *(f"{k}_sha256" for k in JSON_CHECKED))
            skip_done, done_layout = tuple(DONE_NEW_ATTRS), tuple(p for p in LAYOUT if p != "fletcher32")
        if one_layout:
            found.append(format_1_2(fb))
            skip_root = tuple(dict.fromkeys((*skip_root, "ankle_jax_cube")))
        if group is not None:
            missing = [label for f, label in ((fa, "old"), (fb, "new")) if group not in f]
            if missing:
                return f"/{group}: missing in {' and '.join(missing)}"
            ra, rb = fa[group], fb[group]
        else:
            ra, rb = fa, fb
        prefix = f"/{group}/" if group else "/"
        mema, memb = _members(fa, group), _members(fb, group)
        if new_format and memb.get("chunk") == "dataset":
            del memb["chunk"]  # checked by format_1_1
        new_name = {}  # an old dataset's name in the new cube (format "1.2": the one layout's)
        if one_layout:  # the drives' coordinates checked by format_1_2, the renamed dims compared as before
            old_name = {v: k for k, v in ONE_LAYOUT.items()}
            memb = {old_name.get(k, k): v for k, v in memb.items() if k not in DRIVE_COORDS and not k.startswith("grid_")}
            new_name = ONE_LAYOUT
        if mema != memb:
            only_a = sorted(set(mema) - set(memb))
            only_b = sorted(set(memb) - set(mema))
            kinds = sorted(k for k in set(mema) & set(memb) if mema[k] != memb[k])
            found.append(f"{prefix}: only in old {only_a}, only in new {only_b}, kind differs {kinds}")
        common = sorted(k for k in set(mema) & set(memb) if mema[k] == memb[k])
        for name in common:  # the values first
            if mema[name] == "dataset":
                found.append(diff_dataset(ra[name], rb[new_name.get(name, name)], prefix + name,
                                          layout=done_layout if prefix + name == "/done" else LAYOUT))
        for name in common:
            renamed = new_name.get(name, name)
            found.append(diff_attrs(ra[name], rb[renamed], prefix + name,
                                    skip=(skip_done if prefix + name == "/done" else ())
                                    + (("comment",) if renamed in DIM_COMMENTS else ())
                                    + (("coordinates",) if one_layout else ()), one_layout=one_layout))
        if group is not None:
            found.append(diff_attrs(ra, rb, f"/{group}", skip=skip_attrs,
                                    json_keys=set(json.loads(_attr(ra.attrs.get("_json_attrs", "[]"))))))
        else:
            found.append(diff_attrs(ra, rb, "/", skip=skip_root))
            ma, mb = (json.loads(_attr(r.attrs["meta"])) if "meta" in r.attrs else None for r in (ra, rb))
            for m in (ma, mb):
                for k in META_VOLATILE:
                    if isinstance(m, dict):
                        m.pop(k, None)
            found.append(diff_json(ma, mb, "/@meta"))
    found = [d for d in found if d]
    if not found:
        return None
    if len(found) == 1:
        return found[0]
    names = [d.split(":", 1)[0] for d in found[1:]]
    more = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
    return f"{found[0]} (and {len(names)} more: {more})"


def diff_text(pa: Path, pb: Path) -> str | None:
    a, b = pa.read_text(encoding="utf-8").splitlines(), pb.read_text(encoding="utf-8").splitlines()
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"{pa.name} line {i + 1}: {x[:120]!r} vs {y[:120]!r}"
    return None if len(a) == len(b) else f"{pa.name}: {len(a)} lines vs {len(b)}"


# ---------------------------------------------------------------------------------------------
# the comparisons

def both(old: Tree, new: Tree, *args: str, parallel: bool):
    """Run one command in both trees (side by side when ``parallel``)."""
    if not parallel:
        old.run(*args)
        new.run(*args)
        return
    with ThreadPoolExecutor(2) as ex:
        for fut in [ex.submit(t.run, *args) for t in (old, new)]:
            fut.result()


def comparisons(old: Tree, new: Tree, parallel: bool):
    """Yield (name, thunk) pairs; each thunk runs its commands and returns the first difference or None."""
    run = lambda *a: both(old, new, *a, parallel=parallel)  # noqa: E731

    def reproduce():
        run("reproduce", "--json", "reproduce.json")
        return diff_json(load_json(old.out / "reproduce.json"), load_json(new.out / "reproduce.json"))

    yield "reproduce --json", reproduce

    for name, args in DESIGNS.items():
        def evaluate(name=name, args=args):
            run("evaluate", *args, "--json", f"evaluate_{name}.json", "--timeseries", f"evaluate_{name}.csv")
            return (diff_json(load_json(old.out / f"evaluate_{name}.json"), load_json(new.out / f"evaluate_{name}.json"))
                    or diff_text(old.out / f"evaluate_{name}.csv", new.out / f"evaluate_{name}.csv"))

        yield f"evaluate {' '.join(args)}", evaluate

    for name, text in GRIDS.items():
        def sweep(name=name, text=text):
            for t in (old, new):
                (t.out / f"{name}.toml").write_text(text, encoding="utf-8")
            run("sweep", f"{name}.toml", "-o", f"{name}.h5", "--quiet")
            return diff_cube(old.out / f"{name}.h5", new.out / f"{name}.h5")

        yield f"sweep {name}.toml (cube)", sweep

    cubes = [f"{name}.h5" for name in GRIDS]

    def best():
        run("best", *cubes, "--top", "5", "--json", "best.json")
        # the cube paths may differ; nothing else may
        a, b = (mask(load_json(t.out / "best.json"), ("cubes", "*", "path")) for t in (old, new))
        return diff_json(a, drop_added(a, b, *BEST_ADDED))

    yield f"best {' '.join(cubes)} --top 5 --json", best

    for name, (cube, objectives) in PARETO.items():
        def pareto(name=name, cube=cube, objectives=objectives):
            run("pareto", f"{cube}.h5", "--objectives", objectives, "--no-store", "--json", f"pareto_{name}.json")
            a, b = (mask(load_json(t.out / f"pareto_{name}.json"), ("cube",)) for t in (old, new))
            return diff_json(a, b)

        yield f"pareto {cube}.h5 --objectives {objectives} --no-store --json", pareto

    def refine():
        for t in (old, new):
            shutil.copyfile(t.out / "pea.h5", t.out / "pea_refined.h5")
        run("refine", "pea_refined.h5", "--top", "4")
        return diff_cube(old.out / "pea_refined.h5", new.out / "pea_refined.h5", group="refined",
                         skip_attrs=REFINED_VOLATILE)

    yield "refine pea_refined.h5 --top 4 ('refined' group)", refine


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", default=DEFAULT_REF, help="git revision of the previous release (default: 0.1.0, %(default)s)")
    ap.add_argument("--workdir", type=Path, help="keep the trees and outputs here (default: a temporary directory, removed)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory")
    ap.add_argument("--self-test", action="store_true",
                    help="compare REF with a copy of this checkout whose u_max default is 47 V: must differ")
    ap.add_argument("--serial", action="store_true", help="run the two trees one after the other (default: side by side)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    if args.workdir:
        work = args.workdir.resolve()
        if work.exists() and any(work.iterdir()):
            ap.error(f"--workdir {work}: not empty")
        work.mkdir(parents=True, exist_ok=True)
    else:
        work = Path(tempfile.mkdtemp(prefix="ankle-jax-compare-"))
    try:
        sha = export(args.ref, work / "ref_tree")
        if args.self_test:
            new_src = work / "mutant_tree"
            print(f"self-test: u_max default 48.0 -> 47.0 at {mutant(new_src)}")
        else:
            new_src = CHECKOUT
        old = Tree(f"ref {sha[:12]}", work / "ref_tree", work / "out_ref")
        new = Tree("this checkout" if not args.self_test else "mutated checkout", new_src, work / "out_new")
        print(f"old: {args.ref} = {sha} -> {old.check_import()}")
        print(f"new: {new.label} {new_src} -> {new.check_import()}")
        print(f"outputs in {work}", flush=True)
        results = []
        for name, thunk in comparisons(old, new, parallel=not args.serial):
            t = time.perf_counter()
            try:
                d = thunk()
            except Failed as e:
                d = str(e)
            results.append(d)
            print(f"{name}: {'same' if d is None else 'DIFFERENT: ' + d}  ({time.perf_counter() - t:.1f} s)", flush=True)
        different = sum(d is not None for d in results)
        print(f"{len(results) - different} of {len(results)} same, {different} different "
              f"({time.perf_counter() - t0:.0f} s)")
    finally:
        if not args.workdir and not args.keep:
            shutil.rmtree(work, ignore_errors=True)
        elif not args.workdir:
            print(f"kept {work}")
    if args.self_test:
        ok = different > 0
        print(f"self-test: {'the change was detected' if ok else 'the change was NOT detected'}")
        return 0 if ok else 1
    return 0 if different == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
