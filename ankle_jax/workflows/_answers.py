"""One entry point per answer, for every kind of file a sweep writes: ``best``, ``pareto``, ``refine``.

Each takes a path (a plain cube, a gait-set cube, a drive file over one gait or a day), answers
with what that kind holds, and refuses in one line (``InputError`` naming the argument) an option
that does not apply to it: none is ignored. The kinds' own answers stay where they are computed
(``best_designs``, ``set_answers``, ``drive_best``; ``pareto_front``, ``set_pareto_front``,
``drive_pareto``; ``refine_cube``, ``refine_set``, ``refine_drives``); these choose among them.

=========  =====================================  ==========================================
kind       ``best`` returns                       ``refine`` returns
=========  =====================================  ==========================================
plain      ``BestDesigns`` (per motor)            ``RefinedCube``
set        ``SetAnswers`` (the day, one           ``list[SetRefined]`` (the day's energy,
           condition, least overloaded)           every condition's limits)
drive      ``DriveBest`` (per drive; with         ``list[dict]`` (each drive fixed; its stage
           ``condition``, the best alone)         ratio and springs)
=========  =====================================  ==========================================

``pareto`` returns a ``ParetoFront`` on every kind, honours ``duplicates`` and stores the front
as the file's ``pareto`` group (unless ``store=False``).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import time

import numpy as np

from ankle_jax._version import __version__
from ankle_jax.engine import pareto as pareto_mod
from ankle_jax.errors import InputError, check_count
from ankle_jax.physics import model
from ankle_jax.store import cube as cube_mod
from ankle_jax.store import dataset
from ankle_jax.workflows._best import best_designs, drive_best, refined_rows, set_answers, set_objective, swept_objective
from ankle_jax.workflows._pareto import (ParetoFront, default_objectives, drive_pareto, pareto_front, set_pareto_front,
                                        stored_front)
from ankle_jax.workflows._refine import (NotStoredError, check_storable, refine_cube, refine_drives, refine_set,
                                        refuse_swept_for)

#: What each kind is called in a refusal (None: not a file of a sweep; its reader says what is wrong).
_WHAT = {"plain": "a plain cube", "set": "a gait-set cube", "drive": "a drive file",
         None: "a file that is not a gait-set cube or drive file"}


def kind_of(path) -> str | None:
    """"plain", "set" or "drive"; None for a file no sweep wrote (its reader then says what is wrong). A
    retired layout is one line naming the command that remakes it."""
    k = dataset.kind(path)
    if k is not None and k.endswith("-1"):
        dataset.open_dataset(path)  # raises, naming the command
    return k


def _refuse(path, kind: str | None, why: str, **given) -> None:
    """A one-line InputError for the first option given (not None/False) that does not apply to ``kind``."""
    for name, value in given.items():
        if value is not None and value is not False:
            raise InputError(name, f"does not apply to {_WHAT[kind]} ({path}): {why}")


def best(path, *, top: int | None = None, condition: str | None = None, by: str | None = None,
         max_energy: float | None = None, progress=None):
    """The designs to build from any file, re-evaluated in float64.

    ``top``: distinct designs per motor (plain cubes; set cubes: for the day, each rechecked in every
    condition; default 5) or drives listed (drive files, default 5); a set cube also answers the
    best design for the day beside the best for ``condition`` and, where nothing is feasible all
    day, the least overloaded one. ``condition``: a set cube's condition to compare the day's
    best with (default ``level_natural``, else the heaviest-weighted); on a drive file over a day,
    its drives are swept again over that condition alone (``progress(done, total)``). ``by``
    (``DRIVE_BY``: the energy the file counts or the actuator mass; over a day also
    ``system_mass_kg``; on a set cube also a metric's worst condition or one condition's, ``set_by``,
    by default what its sweep minimized) ranks the designs (drives) listed, and ``max_energy`` (J per stride, or per
    day over a set) keeps those under it and answers the lightest under that cap: on every kind.
    """
    k = kind_of(path)
    if k == "drive":
        res = drive_best(path, by=by, max_energy=max_energy, top=5 if top is None else top,
                         condition=condition, progress=progress)
        return dataclasses.replace(res, refined=refined_rows(path)[0])
    if k == "set":
        res = set_answers(path, condition, 5 if top is None else top, by=by, max_energy=max_energy)
        return dataclasses.replace(res, refined=refined_rows(path)[0])
    _refuse(path, k, "it was swept over one gait (sweep a gait set to compare conditions)", condition=condition)
    return best_designs(path, 5 if top is None else top, by=by or "E_elec_J", max_energy=max_energy)


def pareto(path, objectives=None, *, duplicates: str = "first", store: bool = True) -> ParetoFront:
    """The exact Pareto front of any file, stored as its ``pareto`` group unless ``store=False``.

    A plain cube: every feasible cell, streamed (``pareto_front``). A set cube: the designs
    feasible in every condition, on the day's aggregates or a metric's worst condition
    (``set_objective``). A drive file: its feasible stored cells, the (drive, stage ratio) optima
    or every point of their fronts (``drive_pareto``). The default objectives on every kind:
    ``default_objectives`` (the energy the file counts, with or without regeneration).
    ``objectives``: 2 to 4 names ("NAME:min|max" where the kind allows a sense), a list or one
    comma-separated string. ``duplicates``: designs with identical objective values, the lowest flat
    index or all. An empty front is a one-line error, and nothing is stored.
    """
    if duplicates not in pareto_mod.DUPLICATES:
        raise InputError("duplicates", f"must be 'first' or 'all', got {duplicates!r}")
    k = kind_of(path)
    if k in ("plain", None):
        return pareto_front(path, default_objectives(path) if objectives is None else objectives, duplicates=duplicates,
                            store=store)
    if isinstance(objectives, (list, tuple)):
        objectives = ",".join(objectives)
    if k == "set":
        ds = dataset.open_dataset(path)
        names = tuple(o.strip() for o in (objectives or default_objectives(path)).split(",") if o.strip())
        rows = set_pareto_front(ds, names, duplicates=duplicates)
        senses = tuple(set_objective(ds, n)[1] for n in names)
        cells = int(ds["feasible_all"].size)
        what = "no feasible design in every condition"
    else:
        f = drive_pareto(path, objectives, duplicates=duplicates)
        names, senses, rows, cells = tuple(f["objectives"]), tuple(f["senses"]), f["designs"], f["cells"]
        stored = f["stored"]
        what = "no feasible design stored"
    if not rows:
        raise InputError("cube", f"{path}: {what}, so no front")
    table = {c: np.asarray([r[c] for r in rows]) for c in rows[0]}
    if store:
        cube_mod.write_group(path, "pareto", table,
                             {"objectives": list(names), "senses": list(senses), "duplicates": duplicates})
    return ParetoFront(names, senses, table, cells, True, k, stored if k == "drive" else "")


def front_values(path, objectives=None) -> tuple[tuple[str, ...], tuple[str, ...], np.ndarray]:
    """(names, senses, values (m, k) float64) of any file's exact front: ``pareto``'s, not stored (a plain
    cube's stored front where it holds these objectives and senses)."""
    table = None
    if kind_of(path) in ("plain", None):
        names, senses = pareto_mod.parse_objectives(objectives or default_objectives(path))
        table = stored_front(path, names, senses)
    if table is None:
        f = pareto(path, objectives, store=False)
        names, senses, table = f.objectives, f.senses, f.table
    return names, senses, np.stack([np.asarray(table[o], dtype=np.float64) for o in names], axis=1)


def refine(path, *, top: int | None = None, objective=None, nearly_feasible: bool = False, slack: float | None = None,
           integer_n: bool = False, gear_ratios=None, bounds=None, options=None, iterations: int | None = None,
           max_energy: float | None = None, store: bool = True):
    """Refine the best designs of any file; see the table in the module docstring for what comes back.

    ``top`` (default 8): starting cells per motor, or drives. A plain cube (``refine_cube``): each
    motor's best cells, optax then the exact check; ``objective`` a metric or weights,
    ``nearly_feasible``/``slack``, ``integer_n``/``gear_ratios``, ``bounds``, ``options``
    (``RefineOptions``). A set cube (``refine_set``): each motor's best cells feasible in every
    condition, for the day's energy with every condition's limits; ``bounds``, ``options``. A drive
    file (``refine_drives``): the best drives' stage ratio and springs, each drive fixed, with its
    own limits; ``objective`` (``DRIVE_BY``; over a day the day's energy), ``bounds`` (the springs'
    ranges), ``options``, ``max_energy`` (a cap on E_elec, J per stride or per day; default the
    sweep's own). On every kind the optimizer (optax) and its exact choice, then ``iterations``
    steps of the exact pattern search (plain cubes, default 0: the release's refinement; set
    cubes, default 60; drive files, default 80). On every kind the
    feasible refined designs go into the file's ``refined`` group (``best`` lists them) unless
    ``store=False``; the file is checked writable before the work.
    """
    from ankle_jax.engine import refinement as rf

    if top is not None:
        check_count("top", top)
    k = kind_of(path)
    if k in ("plain", None):
        return refine_cube(path, top=8 if top is None else top, objective=objective, nearly_feasible=nearly_feasible,
                           slack=0.05 if slack is None else slack, integer_n=integer_n, gear_ratios=gear_ratios,
                           bounds=bounds, options=rf.RefineOptions() if options is None else options,
                           iterations=0 if iterations is None else iterations, max_energy=max_energy, store=store)
    grid_only = {"nearly_feasible": nearly_feasible, "slack": slack, "integer_n": integer_n, "gear_ratios": gear_ratios}
    if k == "set":
        _refuse(path, k, "refine minimizes the day's energy with every condition's constraints", objective=objective,
                max_energy=max_energy, **grid_only)
    else:
        _refuse(path, k, "each drive is fixed and only its stage ratio and springs move, for one objective",
                **grid_only)
    if k == "set" and swept_objective(ds := dataset.open_dataset(path)) != "E_elec_J":
        refuse_swept_for(path, swept_objective(ds), ds.attrs["objective"])
    if store:
        check_storable(path)
    t0 = time.perf_counter()
    if k == "set":
        import json

        meta = json.loads(ds.attrs["meta"])
        rows = refine_set(ds, dataset.gait_set(path), top=8 if top is None else top, bounds=bounds,
                          options=dataset.options(meta), catalog=dataset.set_catalog(meta),
                          refine_options=options, iterations=60 if iterations is None else iterations)
        if not rows:  # as on every kind: nothing to start from is one line, and nothing is stored
            raise InputError("cube", f"{path} has no stored design feasible in every condition to start from "
                                     "(`ankle-jax best` lists the least overloaded designs)")
        arrays, attrs = _set_refined(rows)
    else:
        rows = refine_drives(path, top=8 if top is None else top, objective=objective or "E_elec_J", bounds=bounds,
                             options=options, max_energy=max_energy,
                             iterations=80 if iterations is None else iterations)
        arrays, attrs = _drive_refined(rows, objective or "E_elec_J")
    if store:
        attrs |= {"top": 8 if top is None else top, "seconds": time.perf_counter() - t0, "version": __version__,
                  "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
        try:
            cube_mod.write_group(path, "refined", arrays, attrs)
        except InputError as e:
            raise NotStoredError("cube", f"refined designs not stored: {e.message}", rows) from None
    return rows


def _set_refined(rows) -> tuple[dict, dict]:
    """A set cube's 'refined' group: the designs feasible in every condition, the day's energy (J/day)."""
    ok = [r for r in rows if r.result.feasible]
    design = [{**model.ABSENT, **r.start, **r.design} for r in ok]
    arrays = {"motor": np.asarray([r.motor for r in ok], dtype=np.str_),
              **{a: np.asarray([d[a] for d in design], np.float64) for a in ("n", "k_s", "k_p", "theta_eq_deg")},
              "objective": np.asarray([r.day_J(r.result) for r in ok], np.float64),
              "start_objective": np.asarray([r.day_J(r.start_result) for r in ok], np.float64),
              "improvement": np.asarray([r.improvement for r in ok], np.float64),
              "binding_condition": np.asarray([r.result.binding_condition for r in ok], dtype=np.str_),
              "evaluations": np.asarray([r.evaluations for r in ok], np.int64)}
    return arrays, {"objective": rows[0].energy if rows else "E_elec_weighted_J", "units": "J/day", "starts": len(rows),
                    "reported": len(ok)}


def _drive_refined(rows, objective: str) -> tuple[dict, dict]:
    """A drive file's 'refined' group: each drive's refined design that is feasible (over a day, in every
    condition), its objective value beside the stored start's."""
    ok = [r for r in rows if r.get("feasible", True) and r["refined"]["feasible"] == 1.0]
    arrays = {k: np.asarray([r["refined"][k] for r in ok], dtype=np.str_) for k in ("drive", "motor", "gearbox")}
    arrays |= {k: np.asarray([r["refined"][k] for r in ok], np.float64)
               for k in ("stage_ratio", "n", "k_s", "k_p", "theta_eq_deg")}
    arrays |= {"objective": np.asarray([r["value"] for r in ok], np.float64),
               "start_objective": np.asarray([r["start_value"] for r in ok], np.float64),
               "improvement": np.asarray([r["improvement"] for r in ok], np.float64),
               "evaluations": np.asarray([r["evaluations"] for r in ok], np.int64)}
    name = rows[0]["objective"] if rows else objective
    return arrays, {"objective": name, "starts": len(rows), "reported": len(ok)}
