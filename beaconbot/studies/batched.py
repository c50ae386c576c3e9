"""Many closed-loop episodes at once: batches of lanes over worker processes -- how
`beaconbot layouts` and `beaconbot sweep` run their episodes.

`run_batched(episodes, row, lanes=L, workers=W)` takes (scenario, seed, tag) triples and
a function `row(tag, LaneResult) -> row` (module-level, so that it travels to a worker;
the result carries the scenario and seed) and returns one row per episode, in the order
given. Episodes that can share a batch -- the same number of beacons and control rate
(one compiled arena, one substep count), the same recorded filters, the geometric camera
-- are grouped, each group cut into chunks of at most `lanes` lanes (and into at least as
many chunks as its share of the workers), and each chunk runs as one
`episode.batch.BatchEpisode` with the per-lane engine in a worker process (its physics
on one thread: the processes are the parallelism): every lane runs the scalar parts of
`episode.loop.Episode` on its row of `mujoco.batch`, so its result equals `run_episode`
of its scenario and seed (tests/test_batch.py, tests/test_batched.py). A pixel-camera
episode (its camera renders its own scene) runs alone, through `run_episode`; `lanes=1`
runs every episode alone.

What it gains, measured (`beaconbot bench --only layouts`, README's performance table):
the processes, one per CPU. Within a process a per-lane batch costs what its episodes
cost one at a time -- each lane's sensing, estimation, planning and judging is its own
Python, the physics per lane is the same C -- and so does the layout's minimum-time
bound, a third of a short episode; the vectorised twins (task beacon) are what makes a
batch cheaper per lane.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

#: lanes per batch by default: one arena compiled per 16 episodes, and chunks small enough
#: that a chunk's slowest lane does not hold its process long after the others finish
LANES = 16


def batch_key(sc, filters: tuple) -> tuple | None:
    """What lanes of one batch must share (None: the episode runs alone)."""
    from beaconbot.config.schema import ControlConfig
    if sc.camera.mode != "geometric":
        return None
    return len(sc.beacons), ControlConfig(**sc.control).rate_hz, tuple(filters)


def chunks(keys: list, lanes: int, workers: int) -> list[list[int]]:
    """The episodes' indices in chunks: each chunk one key (None: one episode per chunk),
    at most `lanes` long; a group of g of the n episodes is cut into at least
    ceil(workers * g / n) chunks of near-equal size, so that every worker has work. The
    largest chunks first (they finish last)."""
    groups: dict = {}
    for i, k in enumerate(keys):
        groups.setdefault(k if k is not None else ("alone", i), []).append(i)
    out = []
    for idx in groups.values():
        g = len(idx)
        k = min(g, max(math.ceil(g / lanes), math.ceil(workers * g / len(keys))))
        out += [idx[j * g // k:(j + 1) * g // k] for j in range(k)]
    return sorted(out, key=len, reverse=True)


def run_chunk(items: list, row, filters) -> list[tuple[int, object, float]]:
    """One chunk: items [(index, scenario, seed, tag)] of one batch key -> [(index, row,
    wall s)], the wall time each episode's share of the chunk's."""
    from beaconbot.episode.batch import BatchEpisode, LaneResult
    from beaconbot.episode.loop import run_episode

    t0 = time.perf_counter()
    scs = [sc for _, sc, _, _ in items]
    seeds = [seed for _, _, seed, _ in items]
    f = filters(scs[0])
    if len(items) == 1:
        rec = run_episode(scs[0], seed=seeds[0], filters=f)
        results = [LaneResult(scs[0], seeds[0], rec.summary(),
                              tuple(float(v) for v in rec.traj[-1, 1:4]),
                              len(rec.traj) - 1, record=rec)]
    else:
        results = BatchEpisode(scs, seeds=seeds, filters=f, engine="lanes",
                               nthread=1).run()
    wall = (time.perf_counter() - t0) / len(items)
    return [(i, row(tag, r), wall) for (i, _, _, tag), r in zip(items, results)]


def no_filters(sc) -> tuple:
    """The filters a run records beside the driving one: none (`beaconbot layouts`)."""
    return ()


def run_batched(episodes: list[tuple], row, *, filters=no_filters, lanes: int = LANES,
                workers: int = 1, progress=None, ray_address: str | None = None
                ) -> list[tuple[dict, float]]:
    """Every (scenario, seed, tag) of `episodes` -> (row, wall s) in their order (see the
    module docstring). filters: callable(scenario) -> the filter names to record (a
    module-level function when workers > 1); workers: processes (1: this process);
    progress: callable(n) after every n episodes done; ray_address: the chunks as tasks
    of a Ray cluster instead."""
    keys = [batch_key(sc, filters(sc)) for sc, _, _ in episodes]
    plan = [[(i, *episodes[i]) for i in c] for c in chunks(keys, max(1, lanes), workers)]
    out: list = [None] * len(episodes)

    def take(done):
        for i, r, wall in done:
            out[i] = (r, wall)
        if progress is not None:
            progress(len(done))

    if ray_address is not None:
        import ray
        ray.init(address=ray_address, ignore_reinit_error=True)
        remote = ray.remote(run_chunk)
        for done in ray.get([remote.remote(c, row, filters) for c in plan]):
            take(done)
    elif workers == 1 or len(plan) == 1:
        for c in plan:
            take(run_chunk(c, row, filters))
    else:
        import multiprocessing as mp
        with ProcessPoolExecutor(max_workers=min(workers, len(plan)),
                                 mp_context=mp.get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(run_chunk, c, row, filters) for c in plan]):
                take(fut.result())
    return out


__all__ = ["run_batched", "run_chunk", "chunks", "batch_key", "no_filters", "LANES"]
