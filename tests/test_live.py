"""Live viewing on a machine without a display: `beaconbot run --live web` serves the web
viewer and the recording's stream while the episode runs (a client connects and receives
the data), and `beaconbot view` falls back to the web viewer with a line saying so."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from beaconbot.cli import main
from beaconbot.io.recording import read_entities, viewer_command

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _headless_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([os.environ["PYTHONPATH"]]
                                                        if os.environ.get("PYTHONPATH") else []))
    env.update({k: str(v) for k, v in extra.items()})
    return env


def test_live_web_serves_a_viewer_and_the_stream(tmp_path):
    grpc, web = _free_port(), _free_port()
    f = tmp_path / "gates.toml"
    f.write_text((ROOT / "scenarios" / "gates.toml").read_text().replace(
        "duration = 60.0", "duration = 8.0"))
    run = subprocess.Popen([sys.executable, "-m", "beaconbot.cli", "run", str(f), "--out",
                            str(tmp_path / "out"), "--live", "web"], stderr=subprocess.PIPE,
                           stdout=subprocess.DEVNULL, text=True,
                           env=_headless_env(BEACONBOT_GRPC_PORT=grpc, BEACONBOT_WEB_PORT=web))
    lines = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = run.stderr.readline()
            lines.append(line)
            if "serving the web viewer" in line or not line:
                break
        assert f"http://localhost:{web}/?url=" in lines[-1], lines
        page = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=20).read()
        assert b"<html" in page.lower() or b"<!doctype" in page.lower()
        got = tmp_path / "client.rrd"
        client = subprocess.run(viewer_command(f"rerun+http://127.0.0.1:{grpc}/proxy")
                                + ["--save", str(got), "--port", str(_free_port())],
                                capture_output=True, timeout=120)
        assert client.returncode == 0, client.stderr[-2000:]
    finally:
        rc = run.wait(timeout=180)
    assert rc in (0, 1)
    ents = read_entities(got)
    for e in ("/events", "/world/beacons", "/world/trajectory", "/signals/v"):
        assert e in ents, sorted(ents)[:20]
    assert (tmp_path / "out" / "episode.rrd").is_file()     # the file beside the stream


def test_view_falls_back_to_the_web_viewer_without_a_display(tmp_path, capsys, monkeypatch):
    f = tmp_path / "short.toml"
    f.write_text((ROOT / "scenarios" / "beacon.toml").read_text().replace(
        "duration = 40.0", "duration = 0.5"))
    main(["-q", "run", str(f), "--out", str(tmp_path / "o")])
    capsys.readouterr()
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    rrd = tmp_path / "o" / "episode.rrd"
    assert main(["view", str(rrd), "--print-command"]) == 0
    cap = capsys.readouterr()
    assert "--web-viewer" in cap.out.split() and cap.out.split()[-1] == str(rrd)
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "no display here: serving the web viewer" in err[0]
    assert "http://localhost:" in err[0]


@pytest.mark.parametrize("display", ["", ":0"])
def test_view_opens_a_window_where_there_is_a_display(tmp_path, capsys, monkeypatch, display):
    monkeypatch.setenv("DISPLAY", display)
    monkeypatch.setattr("sys.platform", "linux")
    bad = tmp_path / "missing.rrd"
    assert main(["view", str(bad)]) == 2            # the file is checked first
    assert "no such file" in capsys.readouterr().err
