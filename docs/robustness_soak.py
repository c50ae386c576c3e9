"""1-hour simulated run with RSS sampled every simulated minute (progress callback).

Usage: .venv/bin/python docs/robustness_soak.py scenarios/soak-1h.toml OUT_DIR > docs/robustness-soak.json
"""
import json
import resource
import sys
import time
from pathlib import Path

import psutil

from beaconbot.config.load import parse_scenario
from beaconbot.io.outputs import write_episode
from beaconbot.episode.loop import run_episode

TEXT = open(sys.argv[1]).read()
sc = parse_scenario(TEXT, sys.argv[1])
proc = psutil.Process()
samples = []
def progress(t):
    if int(round(t)) % 60 == 0:
        samples.append((round(t), proc.memory_info().rss / 2**20, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))
w = time.perf_counter()
rec = run_episode(sc, filters=("paper", "ekf", "ukf"), progress=progress)
wall = time.perf_counter() - w
rss_run_end = proc.memory_info().rss / 2**20
write_episode(rec, Path(sys.argv[2]))
rss_after_write = proc.memory_info().rss / 2**20
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
at5 = [r for t, r, _ in samples if t == 300][0]
pk5 = max(r for t, r, _ in samples if t >= 300)
res = dict(simulated_s=rec.summary()["simulated_time"], stop_reason=rec.stop_reason, wall_s=round(wall, 1),
           rss_at_5min_MiB=round(at5, 1), rss_end_of_run_MiB=round(rss_run_end, 1),
           peak_rss_5min_to_end_MiB=round(pk5, 1), growth_5min_to_end=round(pk5 / at5 - 1, 4),
           rss_after_writing_outputs_MiB=round(rss_after_write, 1), process_peak_rss_MiB=round(peak, 1),
           measurements=len(rec.measurements), estimates=len(rec.estimates), steps=len(rec.traj),
           samples=[(t, round(r, 1)) for t, r, _ in samples])
print(json.dumps(res, indent=1))
