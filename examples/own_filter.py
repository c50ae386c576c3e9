"""Your own filter plugged into `beaconbot run`: an iterated EKF drives the robot.

A filter is a class of the N-row family of `beaconbot.onboard.estimation.filters`
(`BatchFilter`: state x (N, 2) m and covariance P (N, 2, 2) m^2 of a beacon in the body
frame; implement `_predict(Phi, u)`, `_innovation(alpha, sigma) -> (nu, S)` and
`_apply(alpha, sigma, mask)`), named in a scenario as "module:Class" wherever a filter
name goes: `[control] filter` (the one that drives) or `[estimate] filters`. The module
must be importable (here: PYTHONPATH=examples).

The iterated EKF relinearises the bearing model (26) alpha = atan2(y', x' + d) at its
own update, Gauss-Newton style, which helps while a fresh beacon's range is poor.

Run: PYTHONPATH=examples .venv/bin/beaconbot run examples/own_filter.toml --out out/own-filter
(or .venv/bin/python examples/own_filter.py, which does the same in-process)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from beaconbot.geometry import wrap_angle
from beaconbot.onboard.estimation.filters import EKFBatch

HERE = Path(__file__).resolve().parent


class IteratedEKF(EKFBatch):
    """EKF on (26) whose update iterates the linearisation ITERATIONS times (the
    prediction is EKFBatch's: the exact transition of (25))."""

    name = "iekf"
    ITERATIONS = 3

    def _apply(self, a, sigma, m):
        x0, P = self.x, self.P
        xi = x0
        for _ in range(self.ITERATIONS):
            H = self.camera.bearing_jacobian(xi)                        # (N, 2)
            # y = z - h(x_i) - H (x_0 - x_i): the measurement relinearised at x_i
            nu = wrap_angle(a - self.camera.bearing(xi)) - np.einsum("ni,ni->n", H, x0 - xi)
            PHt = np.einsum("nij,nj->ni", P, H)
            S = np.einsum("ni,ni->n", H, PHt) + sigma ** 2
            K = PHt / S[:, None]
            xi = x0 + K * nu[:, None]
        IKH = np.eye(2) - K[:, :, None] * H[:, None, :]
        P1 = IKH @ P @ np.swapaxes(IKH, -1, -2) + sigma ** 2 * K[:, :, None] * K[:, None, :]
        self.x = np.where(m[:, None], xi, x0)
        self.P = np.where(m[:, None, None], P1, P)


def main(out: str = "out/own-filter") -> int:
    from beaconbot.cli import main as cli
    sys.path.insert(0, str(HERE))              # so "own_filter:IteratedEKF" imports
    return cli(["run", str(HERE / "own_filter.toml"), "--out", out])


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
