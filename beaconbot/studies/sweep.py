"""`beaconbot sweep SPEC`: closed-loop episodes over a grid or a random sample of scenario
variations, on a local process pool (default) or a Ray cluster (`--ray ADDRESS`), into
one table with the inputs of every run.

SPEC is a small TOML file:

    base = "../scenarios/figure_eight.toml"   # relative to the SPEC file
    seeds = [1, 2]                            # every point is run with each seed
                                              # (or: replicates = 3 -> the base seed + 0, 1, 2)
    [grid]                                    # every combination (a Cartesian product)
    "camera.noise_deg" = [0.3, 1.0]
    "control.k_psi" = [2.0, 3.0]

    [random]                                  # or: n points drawn from distributions
    n = 8
    seed = 0
    "camera.noise_deg" = { uniform = [0.1, 1.0] }
    "control.k_psi" = { loguniform = [1.0, 6.0] }
    "camera.fov_deg" = { choice = [60.0, 90.0] }

A parameter is a dotted key into the scenario file ("camera.noise_deg",
"camera.offset_d", "control.k_psi", "control.v_max", "duration", "robot.start", ...): it
is written into the base scenario's TOML document and the result is validated by the
scenario loader, so a bad value is reported like a bad scenario file. The physical model
(friction, motor constants) is not a sweep parameter yet: `run_episode` builds its world
from a scene file, and sweeping the MJCF needs a per-run scene.

Each run is an episode of its scenario and seed, the runs stepped in batches of lanes
over the worker processes (`studies.batched`: each lane's result equals
`run_episode(scenario, seed=seed)`; `--lanes 1` runs them one at a time); its row holds
the run index, the seed, every parameter, and the episode's summary (success, time,
collisions, min_clearance, stop_reason, simulated_time, measurements) plus, per filter,
the final distance of the estimate of each beacon from the truth (m). Rows are in run order whatever
order the workers finish in, and nothing in them depends on the machine (wall times go
to sweep.json), so the same SPEC gives the same sweep.csv byte for byte.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaconbot.io.files import atomic_write_text, strict_json
from beaconbot.errors import BeaconbotError

SUMMARY_COLUMNS = ("success", "time", "collisions", "min_clearance", "stop_reason",
                   "simulated_time", "measurements")


#: the most runs a SPEC may expand to (checked before the grid is expanded)
MAX_POINTS = 100_000


class SweepError(BeaconbotError):
    pass


@dataclass(frozen=True)
class Point:
    """One run: its index, seed and parameter values (dotted key -> value)."""

    run: int
    seed: int
    params: tuple[tuple[str, object], ...]


@dataclass(frozen=True)
class Spec:
    path: str
    base: str
    base_doc: dict
    names: tuple[str, ...]        # parameter names, in the SPEC's order
    points: tuple[Point, ...]


def _err(path, key, why) -> SweepError:
    return SweepError(f"{path}: {key}: {why}")


def load_spec(path: str | Path) -> Spec:
    """Parse and check a SPEC file; expand it into its runs (points)."""
    from beaconbot.config.load import load_scenario, parse_toml, read_text_file
    p = Path(path)
    doc = parse_toml(read_text_file(p), str(p))
    known = {"base", "seeds", "replicates", "grid", "random"}
    for k in doc:
        if k not in known:
            raise _err(p, k, f"unknown key (known: {', '.join(sorted(known))})")
    if not isinstance(doc.get("base"), str):
        raise _err(p, "base", "the base scenario file (a string) is required")
    base = (p.parent / doc["base"]).resolve()
    if not base.is_file():
        raise _err(p, "base", f"no such file {base}")
    sc0 = load_scenario(base)               # the base must be a valid scenario itself
    base_doc = tomllib.loads(read_text_file(base))
    if "seeds" in doc and "replicates" in doc:
        raise _err(p, "seeds", "give seeds or replicates, not both")
    if "seeds" in doc:
        seeds = doc["seeds"]
        if not (isinstance(seeds, list) and seeds
                and all(type(s) is int and 0 <= s < 2**63 for s in seeds)):
            raise _err(p, "seeds", "a non-empty list of integers >= 0")
    else:
        r = doc.get("replicates", 1)
        if type(r) is not int or not 1 <= r <= MAX_POINTS:
            raise _err(p, "replicates", f"an integer from 1 to {MAX_POINTS:,}")
        seeds = [sc0.seed + i for i in range(r)]
    if ("grid" in doc) == ("random" in doc):
        raise _err(p, "grid", "give exactly one of [grid] and [random]")
    if "grid" in doc:
        grid = doc["grid"]
        if not isinstance(grid, dict) or not grid:
            raise _err(p, "grid", "a table of parameter = [values]")
        for k, v in grid.items():
            if not isinstance(v, list) or not v:
                raise _err(p, f"grid.{k}", "a non-empty list of values")
        names = tuple(grid)
        if math.prod(len(v) for v in grid.values()) * len(seeds) > MAX_POINTS:
            raise _err(p, "grid", f"more than {MAX_POINTS:,} runs (every combination times "
                       "every seed)")
        combos = list(itertools.product(*(grid[k] for k in names)))
    else:
        if not isinstance(doc["random"], dict):
            raise _err(p, "random", "a table: n, seed and parameter = {distribution}")
        rnd = dict(doc["random"])
        n = rnd.pop("n", None)
        seed = rnd.pop("seed", 0)
        if type(n) is not int or not 1 <= n * len(seeds) <= MAX_POINTS:
            raise _err(p, "random.n", f"the number of points, an integer >= 1 (at most "
                       f"{MAX_POINTS:,} runs with the seeds)")
        if type(seed) is not int or not 0 <= seed < 2**63:
            raise _err(p, "random.seed", "an integer >= 0")
        if not rnd:
            raise _err(p, "random", "no parameters to draw")
        names = tuple(rnd)
        g = np.random.default_rng(seed)
        cols = [_draw(p, k, rnd[k], g, n) for k in names]
        combos = list(zip(*cols))
    points = []
    for combo in combos:
        for s in seeds:
            points.append(Point(len(points), int(s), tuple(zip(names, combo))))
    spec = Spec(str(p), str(base), base_doc, names, tuple(points))
    for pt in spec.points[::len(seeds)]:          # validate every combination once
        scenario_for(spec, pt)
    return spec


def _draw(path, key, dist, g, n) -> list:
    if not isinstance(dist, dict) or len(dist) != 1:
        raise _err(path, f"random.{key}", "one of {uniform = [lo, hi]}, "
                   "{loguniform = [lo, hi]}, {choice = [values]}")
    (kind, arg), = dist.items()
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise _err(path, f"random.{key}.choice", "a non-empty list")
        return [arg[i] for i in g.integers(0, len(arg), n)]
    if kind not in ("uniform", "loguniform"):
        raise _err(path, f"random.{key}", f"unknown distribution {kind!r}")
    if not (isinstance(arg, list) and len(arg) == 2
            and all(isinstance(x, (int, float)) for x in arg) and arg[0] < arg[1]):
        raise _err(path, f"random.{key}.{kind}", "[lo, hi] with lo < hi")
    lo, hi = map(float, arg)
    if kind == "uniform":
        return [float(x) for x in g.uniform(lo, hi, n)]
    if lo <= 0:
        raise _err(path, f"random.{key}.loguniform", "needs lo > 0")
    return [float(x) for x in np.exp(g.uniform(math.log(lo), math.log(hi), n))]


def scenario_for(spec: Spec, pt: Point):
    """The base scenario with the point's parameters written in, validated by the loader."""
    import copy

    from beaconbot.config.load import scenario_from_dict
    doc = copy.deepcopy(spec.base_doc)
    for key, value in pt.params:
        *parents, leaf = key.split(".")
        t = doc
        for k in parents:
            t = t.setdefault(k, {})
            if not isinstance(t, dict):
                raise _err(spec.path, key, f"{k!r} is not a table in the base scenario")
        t[leaf] = value
    return scenario_from_dict(doc, f"{spec.base} (sweep run {pt.run})")


def point_row(pt: Point, rec) -> dict:
    """The row of sweep.csv of point pt from its episode's record."""
    summ = rec.summary()
    row = {"run": pt.run, "seed": pt.seed}
    row.update({k: v for k, v in pt.params})
    row.update({k: summ.get(k) for k in SUMMARY_COLUMNS})
    last = {}
    for (t, b, name, x, y, *_rest, xt, yt) in rec.estimates:
        last[(name, b)] = math.hypot(x - xt, y - yt)
    for (name, b), e in sorted(last.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        row[f"final_error_{name}_b{b}"] = e
    return row


def _lane_row(pt: Point, result) -> dict:
    """A batch lane's row: its point's row of sweep.csv and its simulated time (s)."""
    return {"row": point_row(pt, result.record), "sim_s": float(result.record.traj[-1, 0])}


def run_sweep(spec: Spec, *, workers: int | None = None, ray_address: str | None = None,
              progress=None, lanes: int | None = None) -> list[dict]:
    """All points, in batches of `lanes` lanes (default `studies.batched.LANES`; 1: one
    episode at a time) over `workers` processes (default one per CPU; 1: this process)
    or a Ray cluster; results in run order, each with its row, its wall time (a batch
    lane's: its share of the batch's) and its simulated time. progress: callable(n)
    after every n runs done."""
    from beaconbot.episode.loop import recorded_filters
    from beaconbot.studies.batched import LANES, run_batched

    if ray_address is not None:
        try:
            import ray  # noqa: F401
        except ImportError:
            raise SweepError("--ray: ray is not installed (pip install 'ray>=2.9'); "
                             "leave out --ray to use the local process pool") from None
    episodes = [(scenario_for(spec, pt), pt.seed, pt) for pt in spec.points]
    out = run_batched(episodes, _lane_row, filters=recorded_filters,
                      lanes=LANES if lanes is None else lanes,
                      workers=workers or os.cpu_count() or 1,
                      progress=progress,
                      ray_address=ray_address)
    return [{"row": r["row"], "wall_s": wall, "sim_s": r["sim_s"]} for r, wall in out]


def columns(rows: list[dict]) -> list[str]:
    """Union of the rows' keys, first-seen order (run, seed, parameters, summary, errors)."""
    cols: dict[str, None] = {}
    for r in rows:
        for k in r:
            cols.setdefault(k, None)
    return list(cols)


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return " ".join(_cell(x) for x in v)
    return str(v)


def table_csv(rows: list[dict]) -> str:
    cols = columns(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def write_sweep(spec: Spec, results: list[dict], out_dir: str | Path, *, wall_s: float,
                backend: str) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = [r["row"] for r in results]
    (out / "sweep.csv").write_text(table_csv(rows))
    meta = dict(spec=spec.path, base=spec.base, parameters=list(spec.names), runs=len(rows),
                backend=backend, wall_s=wall_s,
                run_wall_s=[r["wall_s"] for r in results],
                simulated_s=sum(r["sim_s"] for r in results),
                successes=sum(bool(r["row"].get("success")) for r in results))
    atomic_write_text(out / "sweep.json", strict_json(meta, indent=2))
    return out / "sweep.csv"
