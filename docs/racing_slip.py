"""How far the racer's odometry slips: the heading error each 0.2 s window adds.

    python docs/racing_slip.py [TASKS] [FIRST] [LAST]      (default: gates,beacon 0 5)

Runs the racer on the seeded layouts (`studies.racing.race_scenario`, identities on) and,
every 0.2 s (a camera frame at 5 Hz), compares the odometry's heading change over the
window with the true one. Prints the rms of that error by how far the window turned,
with the window's mean speed, and that rms over turn times speed -- docs/racing.md's
figure: about 0.1 s/m on turns of 0.05-0.5 rad at 0.7-0.9 m/s, more on slow sharp
turns, the wheels slipping sideways in a turn at speed (the encoders do not see it); a
turn in place adds little.
"""

from __future__ import annotations

import math
import sys

import beaconbot  # noqa: F401  (first: it pins numpy's kernels)
import numpy as np

from beaconbot.episode.loop import Episode
from beaconbot.studies.racing import race_scenario

WINDOW = 0.2                 # s: a camera frame at 5 Hz


def windows(task: str, seed: int) -> list[tuple[float, float, float]]:
    """(|turn| rad, path m, heading error added rad) of each window of one run."""
    ep = Episode(race_scenario(task, True, "racer", seed), filters=())
    odo, task_ = ep.autopilot.odometry, ep.task
    every = int(round(WINDOW / task_.dt))
    out, turn, path, prev, err0 = [], 0.0, 0.0, None, None
    while ep.step():
        ox, oy, oth = odo.pose
        if prev is not None:
            turn += abs(math.remainder(oth - prev[2], 2 * math.pi))
            path += math.hypot(ox - prev[0], oy - prev[1])
        prev = (ox, oy, oth)
        if task_.k % every == 0:
            err = math.remainder(oth - task_.pose[2], 2 * math.pi)
            if err0 is not None:
                out.append((turn, path, math.remainder(err - err0, 2 * math.pi)))
            err0, turn, path = err, 0.0, 0.0
    return out


def main(argv: list[str]) -> None:
    tasks = (argv[0] if argv else "gates,beacon").split(",")
    first, last = (int(argv[1]), int(argv[2])) if len(argv) > 2 else (0, 5)
    rows = np.array([w for t in tasks for s in range(first, last + 1) for w in windows(t, s)])
    turn, path, dth = rows.T
    speed = path / WINDOW
    print(f"{len(rows)} windows of {WINDOW} s ({','.join(tasks)}, layouts {first}-{last})")
    print("turn (rad)   windows  mean turn  mean speed (m/s)  rms error added (deg)  "
          "rms / (turn x speed) (s/m)")
    for lo, hi in [(0.0, 0.05), (0.05, 0.2), (0.2, 0.5), (0.5, 1.0), (1.0, 3.0)]:
        m = (turn >= lo) & (turn < hi)
        if not m.any():
            continue
        rms = math.sqrt(float(np.mean(dth[m] ** 2)))
        k = rms / max(float(np.mean(turn[m])) * float(np.mean(speed[m])), 1e-9)
        print(f"{lo:4.2f}-{hi:4.2f}   {int(m.sum()):7d}  {np.mean(turn[m]):9.3f}  "
              f"{np.mean(speed[m]):16.2f}  {math.degrees(rms):21.2f}  {k:10.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
