"""How fast hostile inputs are refused: each class of docs/robustness.md through a real
`beaconbot run` process (interpreter start-up included), its exit status, its stderr
lines and its wall time. Prints a markdown table.

    python docs/robustness_refusals.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GATES = (ROOT / "scenarios" / "gates.toml").read_text()


def _cases(tmp: Path) -> dict[str, list[str]]:
    def file(name: str, text: str) -> str:
        p = tmp / name
        p.write_text(text)
        return str(p)

    fifo = tmp / "fifo.toml"
    os.mkfifo(fifo)
    zero = tmp / "zero.toml"
    zero.symlink_to("/dev/zero")
    huge = tmp / "huge.toml"
    with open(huge, "wb") as f:
        f.truncate(64 * 2**20)
    run = lambda f: ["run", f, "--out", str(tmp / "out")]  # noqa: E731
    return {
        "300-digit integer": run(file("big.toml", GATES.replace("duration = 60.0",
                                                                 "duration = " + "9" * 300))),
        "robot.start 1e300": run(file("far.toml", GATES.replace("start = [0.0, 0.0, 0.0]",
                                                                 "start = [1e300, 0.0, 0.0]"))),
        "duration 1e7": run(file("long.toml", GATES.replace("duration = 60.0", "duration = 1e7"))),
        "1000 nested arrays": run(file("deep.toml", GATES + "x = " + "[" * 1000 + "]" * 1000)),
        "3 KB header of spaces": run(file("spaces.toml", GATES.replace(
            "[camera]", "[camera" + " " * 3000 + "]").replace("rate_hz = 5.0", "rate_hz = -1.0"))),
        "escape sequence in a key": run(file("esc.toml", GATES + "\n\"\x1b[31mred\" = 1\n")),
        "a FIFO": run(str(fifo)),
        "a link to /dev/zero": run(str(zero)),
        "64 MiB file": run(str(huge)),
        "--seed -3": run(file("ok.toml", GATES)) + ["--seed", "-3"],
        "--out under a file": ["run", file("ok2.toml", GATES), "--out", file("f", "x") + "/o"],
        "layouts --camera '{\"noise\":1}'": ["layouts", "--tasks", "gates", "--n", "1",
                                            "--camera", '{"noise": 1}', "--out", str(tmp / "l")],
    }


def main() -> int:
    rows = ["| input | exit | stderr lines | wall (s) |", "|---|---|---|---|"]
    worst = 0.0
    with tempfile.TemporaryDirectory() as d:
        for name, argv in _cases(Path(d)).items():
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "beaconbot.cli", *argv], cwd=ROOT,
                               capture_output=True, text=True, timeout=120)
            wall = time.perf_counter() - t0
            worst = max(worst, wall)
            rows.append(f"| {name} | {p.returncode} | {len(p.stderr.splitlines())} | {wall:.2f} |")
    print("\n".join(rows))
    print(f"\nslowest refusal: {worst:.2f} s (interpreter start-up included)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
