"""``ankle-jax sweep`` (grid sweep into an HDF5 cube) and ``ankle-jax best`` (which design to build)."""

from __future__ import annotations

import contextlib
import math
import sys
import time
from pathlib import Path

import click
import numpy as np

from ankle_jax import cube, model, sweep
from ankle_jax.cli.common import jsonable, write_json
from ankle_jax.errors import InputError

DEFAULT_DIR = "out"
ELASTIC = ("sea", "pea", "sea_ups")


def _progress_runner(label: str, total: int, quiet: bool):
    """A click progress bar (percent, ETA, cells/s) fed by sweep.run's progress callback."""
    if quiet:
        return None, None
    bar = click.progressbar(length=int(total), label=label, show_eta=True, show_percent=True, file=sys.stderr,
                            width=24, item_show_func=lambda r: r)
    state = {"last": 0.0, "t0": time.perf_counter(), "first": None}

    def progress(done_cells, total_cells):
        now = time.perf_counter()
        if state["first"] is None:
            state["first"] = (now, done_cells)
        t1, d1 = state["first"]
        rate = (done_cells - d1) / (now - t1) if now > t1 else float("nan")
        bar.update(int(done_cells - state["last"]), f"{rate:.3g} cells/s" if math.isfinite(rate) else "")
        state["last"] = done_cells

    return bar, progress


def _run_one(spec, output, overwrite, quiet, kernel="fast", source=None, shards=None):
    label = f"{spec.topology} {spec.cells:.3g} cells"
    bar, progress = _progress_runner(label, spec.cells, quiet)
    try:
        if bar is not None:
            with bar:
                res = sweep.run(spec, output, overwrite=overwrite, progress=progress, kernel=kernel, source=source,
                                shards=shards)
        else:
            res = sweep.run(spec, output, overwrite=overwrite, kernel=kernel, source=source, shards=shards)
    except sweep.Interrupted as e:
        click.echo(f"\n{e}", err=True)
        sys.exit(130)
    done = "complete" if res["complete"] else "incomplete"
    click.echo(f"{res['path']}: {spec.topology}, {res['cells']} cells ({done}); computed {res['computed_cells']:.0f} "
               f"cells in {res['seconds']:.1f} s ({res['rate']:.3g} cells/s)")
    return res


@click.command("sweep")
@click.argument("config", required=False, type=click.Path())
@click.option("-o", "--output", type=click.Path(),
              help="Cube file (with CONFIG; default out/sweep_<topology>.h5); without CONFIG the output directory "
                   "for the default grids (default out/).")
@click.option("--topology", "topologies", multiple=True, type=click.Choice(ELASTIC),
              help="Without CONFIG: run only these default grids (repeatable; default all three).")
@click.option("--overwrite", is_flag=True, help="Replace an existing cube holding a different sweep.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--kernel", type=click.Choice(["fast", "reference"]), default="fast", hidden=True,
              help="Kernel (reference: vmap of model.evaluate; for checks and benchmarks).")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="Run the chunks on an existing Dask scheduler (this process stays the only writer).")
@click.option("--cluster", metavar="local:N", help="Run the chunks on a Dask LocalCluster of N worker processes.")
@click.option("--shards", type=click.Path(file_okay=False),
              help="With CONFIG: each chunk is written to its own shard file in this directory (shared storage "
                   "for Dask workers) and the cube is an HDF5 virtual dataset over them.")
def sweep_cmd(config, output, topologies, overwrite, quiet, kernel, scheduler, cluster, shards):
    """Evaluate every cell of a grid over (motor, n, k_s, k_p, θ_eq) into an HDF5 cube.

    CONFIG is a TOML grid spec (see the README, "Grid specification"). Without it, the built-in default grids
    (the paper's ranges, >= 1e7 cells per topology, both catalog motors) run for sea, pea and
    sea_ups, one cube each. Rerunning the same command resumes an interrupted sweep.
    With --scheduler or --cluster the chunks run on Dask workers (pip install 'ankle-jax[dask]').
    """
    if shards and config is None:
        raise InputError("--shards: only with CONFIG (one sweep, one shard directory)")
    if cluster:
        from ankle_jax.dask_sweep import parse_cluster

        parse_cluster(cluster)  # fail before anything starts
    with _chunk_source(scheduler, cluster) as source:
        _sweep(config, output, topologies, overwrite, quiet, kernel, source, shards)


@contextlib.contextmanager
def _chunk_source(scheduler, cluster):
    """None (in process) or a Dask chunk source, with its client and cluster closed afterwards."""
    if not (scheduler or cluster):
        yield None
        return
    try:
        from ankle_jax import dask_sweep
    except ImportError:
        raise InputError("--scheduler/--cluster: Dask is not installed (pip install 'ankle-jax[dask]')") from None
    client, local = dask_sweep.client_for(scheduler=scheduler, cluster=cluster)
    try:
        yield dask_sweep.chunk_source(client)
    finally:
        client.close()
        if local is not None:
            local.close()


def _sweep(config, output, topologies, overwrite, quiet, kernel, source, shards):
    if config is not None:
        if topologies:
            raise InputError("--topology: only without CONFIG (the config names its topology)")
        spec = sweep.load_spec(config)
        out = Path(output) if output else Path(DEFAULT_DIR) / f"sweep_{spec.topology}.h5"
        if not output:
            out.parent.mkdir(parents=True, exist_ok=True)
        _run_one(spec, out, overwrite, quiet, kernel, source, shards)
        return
    outdir = Path(output or DEFAULT_DIR)
    if outdir.suffix == ".h5":
        raise InputError(f"-o: without CONFIG, -o is a directory for one cube per topology, got {outdir}")
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"-o: cannot create directory {outdir}: {e.strerror}") from None
    for topo in topologies or ELASTIC:
        spec = sweep.default_spec(topo)
        click.echo(f"default grid {topo}: {spec.cells:.3g} cells -> {outdir / f'sweep_{topo}.h5'}", err=True)
        _run_one(spec, outdir / f"sweep_{topo}.h5", overwrite, quiet, kernel, source)


# ---------------------------------------------------------------------------------------------

def top_candidates(c: cube.Cube, objective: str, per_motor: int) -> dict[int, np.ndarray]:
    """Flat indices of the ``per_motor`` best feasible cells (float32 objective) for each motor index."""
    block = int(np.prod(c.shape[1:]))
    best: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for idx, vals in c.iter_blocks([objective, "feasible"]):
        score = np.where(vals["feasible"].astype(bool), vals[objective], np.inf)
        score = np.where(np.isnan(score), np.inf, score)
        motor = idx // block
        for m in np.unique(motor):
            sel = motor == m
            s, i = score[sel], idx[sel]
            if m in best:
                s, i = np.concatenate([best[m][0], s]), np.concatenate([best[m][1], i])
            k = min(per_motor, s.size)
            part = np.argpartition(s, k - 1)[:k]
            keep = part[np.isfinite(s[part])]
            best[int(m)] = (s[keep], i[keep])
    return {m: i for m, (s, i) in best.items()}


def rescore(c: cube.Cube, flat: np.ndarray, gait, catalog, options):
    """Full metrics of cube cells in float64 with model.evaluate."""
    d = c.designs(flat)
    out = []
    for name in np.unique(d["motor"]):
        sel = np.flatnonzero(d["motor"] == name)
        design = model.Design.make(d["n"][sel], k_s=d["k_s"][sel], k_p=d["k_p"][sel], theta_eq_deg=d["theta_eq_deg"][sel])
        m = model.evaluate_many(design, catalog[str(name)], gait, options, chunk=max(8, 1 << int(np.ceil(np.log2(len(sel))))))
        for j, i in enumerate(sel):
            row = {"flat_index": int(flat[i]), "motor": str(name), "n": float(d["n"][i]), "k_s": float(d["k_s"][i]),
                   "k_p": float(d["k_p"][i]), "theta_eq_deg": float(d["theta_eq_deg"][i])}
            for k in cube.METRICS:
                v = np.asarray(getattr(m, k))[j]
                row[k] = bool(v) if k == "feasible" else float(v)
            out.append(row)
    return out


def best_of(path, top: int) -> dict:
    with cube.open(path) as c:
        objective = c.meta.get("objective", "E_elec_J")
        gait, catalog, options = c.gait(), c.catalog(), c.options()
        cand = top_candidates(c, objective, max(4 * top, top + 8))
        motors = {}
        for m_idx, name in enumerate(c.axes["motor"]):
            rows = rescore(c, cand[m_idx], gait, catalog, options) if m_idx in cand and cand[m_idx].size else []
            rows = sorted((r for r in rows if r["feasible"]), key=lambda r: r[objective])[:top]
            motors[str(name)] = rows
        smallest = next((m for m in catalog.names if motors.get(m)), None)
        refined = cube.read_group(path, "refined")
        ref_rows = []
        if refined is not None:
            arrays, attrs = refined
            count = len(next(iter(arrays.values()))) if arrays else 0
            for i in range(count):
                ref_rows.append({k: (v[i].item() if np.ndim(v[i]) == 0 else None) for k, v in arrays.items()
                                 if np.ndim(v) == 1})
        return dict(path=str(path), topology=c.topology, objective=objective, regen=c.regen, complete=c.complete,
                    cells=int(np.prod(c.shape)), reduced_over=list(c.reduced_over), motors=motors,
                    smallest_feasible_motor=smallest, refined=ref_rows,
                    refined_attrs=refined[1] if refined is not None else None)


def _fmt_row(r, objective):
    ks = "rigid" if math.isinf(r["k_s"]) else f"{r['k_s']:.4g}"
    return (f"n={r['n']:<7.4g} k_s={ks:<7s} k_p={r['k_p']:<7.4g} θ_eq={r['theta_eq_deg']:<+6.3g} "
            f"{objective}={r[objective]:.4g} E_mech_abs={r['E_mech_abs_J']:.4g} P_elec_peak={r['P_elec_peak_W']:.4g} "
            f"rms={r['rms_torque_ratio']:.3f} I={r['peak_current_ratio']:.3f} U={r['voltage_ratio']:.3f} "
            f"speed={r['speed_ratio']:.3f}")


@click.command("best")
@click.argument("cubes", nargs=-1, required=True, type=click.Path())
@click.option("--top", type=int, default=5, show_default=True, help="Designs shown per motor.")
@click.option("--json", "json_path", type=click.Path(), help="Write the designs as JSON here.")
def best_cmd(cubes, top, json_path):
    """Top feasible designs per topology and motor, re-scored in float64; smallest feasible motor flagged."""
    if top < 1:
        raise InputError(f"--top: must be >= 1, got {top}")
    results = [best_of(p, top) for p in cubes]
    for res in results:
        obj = res["objective"]
        click.echo(f"{res['path']}: {res['topology']}, {res['cells']} cells"
                   f"{'' if res['complete'] else ' (INCOMPLETE)'}, objective {obj} (float64 re-scored)"
                   + (f", reduced over {', '.join(res['reduced_over'])}" if res["reduced_over"] else ""))
        for name, rows in res["motors"].items():
            flag = "  <- smallest motor with a feasible design" if name == res["smallest_feasible_motor"] else ""
            click.echo(f"  {name}:{flag}" if rows else f"  {name}: no feasible design")
            for i, r in enumerate(rows, 1):
                click.echo(f"    {i}. {_fmt_row(r, obj)}")
        if res["refined"]:
            click.echo(f"  refined ({(res['refined_attrs'] or {}).get('objective', obj)}):")
            for r in res["refined"]:
                ks = r.get("k_s")
                ks = "rigid" if ks is not None and math.isinf(ks) else f"{ks:.4g}" if ks is not None else "-"
                click.echo(f"    {r.get('motor')}: n={r.get('n', float('nan')):.4g} k_s={ks} "
                           f"k_p={r.get('k_p', float('nan')):.4g} θ_eq={r.get('theta_eq_deg', float('nan')):+.3g} "
                           f"objective={r.get('objective', float('nan')):.4g} "
                           f"(grid start {r.get('start_objective', float('nan')):.4g}, "
                           f"improvement {100 * r.get('improvement', float('nan')):.2f} %)")
    if json_path:
        def clean(x):
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, list):
                return [clean(v) for v in x]
            if isinstance(x, (float, np.floating)):
                return jsonable(x)
            if isinstance(x, np.generic):
                return x.item()
            return x

        write_json(json_path, {"cubes": clean(results)})


COMMANDS = (sweep_cmd, best_cmd)
