"""What every rerun recording of beaconbot shares: the timeline, the stream (a file written
under a temporary name, and optionally a live viewer beside it), and data sent as columns.

The episode recording (`beaconbot.io.recording`) and the validation recording
(`beaconbot.io.validation_recording`) both write through `recording_file`; rerun is
imported by the recording modules of io/ and nowhere else in the package, and only when
a recording is written (importing this module does not import rerun).

Everything timed is sent with rerun's columnar API (`send_columns`: one call per entity
and block of rows), not one `log` call per row: a row-by-row recording of a ten-minute
run was 45,000 calls and half the run's wall time.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from beaconbot.io.files import unique_temp

TIMELINE = "sim_time"
#: live viewing: the ports of the gRPC server and of the web viewer (`run --live web`)
GRPC_PORT, WEB_PORT = 9876, 9090


def rr():
    """The rerun module (imported on first use)."""
    import rerun
    return rerun


class LiveViewError(Exception):
    """A live viewer that cannot be started (wrapped by the command line)."""


@contextmanager
def recording_file(path, application_id: str, recording_id, blueprint, *, live=None,
                   announce=None, tmp=None):
    """A rerun RecordingStream saving to `path` (its folder made), yielded to log into.

    Simulated time is the only timeline (rerun's wall-clock and tick timelines are off,
    so the same run gives the same content). The file is written under a temporary name
    and renamed into place once the stream is flushed and closed; on an error the
    stream is closed and nothing is renamed.

    live: None (the file only), "spawn" (also stream to a native viewer started here) or
    "web" (also serve the data over gRPC and the web viewer over HTTP, for a machine
    without a display); announce: callable(str) told the viewer's address. tmp: the
    temporary name (default a fresh `unique_temp` beside path).
    """
    rerun = rr()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = unique_temp(path) if tmp is None else Path(tmp)
    rs = rerun.RecordingStream(application_id, recording_id=recording_id)
    rs.set_log_time_enabled(False)       # simulated time is the only timeline
    rs.set_log_tick_enabled(False)
    try:
        try:
            if live is None:
                rs.save(tmp, default_blueprint=blueprint)
            else:
                _live_sinks(rs, tmp, blueprint, live, announce)
            yield rs
            rs.flush()
        finally:
            rs.disconnect()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _live_sinks(rs, tmp: Path, blueprint, live: str, announce) -> None:
    """The file sink and the live one side by side (rerun's `set_sinks` tee)."""
    rerun = rr()
    if live == "spawn" and not has_display():
        if announce:
            announce("no display here: serving the web viewer instead of starting one")
        live = "web"
    if live == "spawn":
        try:
            rerun.spawn(port=GRPC_PORT, connect=False, recording=rs)
        except Exception as err:      # no viewer executable, no display: one line
            raise LiveViewError(f"cannot start the rerun viewer ({' '.join(str(err).split())}); "
                                "try --live web") from None
        url = f"rerun+http://127.0.0.1:{GRPC_PORT}/proxy"
        rs.set_sinks(rerun.FileSink(str(tmp)), rerun.GrpcSink(url), default_blueprint=blueprint)
        if announce:
            announce(f"streaming to the rerun viewer at {url}")
        return
    if live != "web":
        raise ValueError(f"live must be None, 'spawn' or 'web', got {live!r}")
    grpc_port = int(os.environ.get("BEACONBOT_GRPC_PORT", GRPC_PORT))
    web_port = int(os.environ.get("BEACONBOT_WEB_PORT", WEB_PORT))
    try:
        rs.set_sinks(rerun.FileSink(str(tmp)), rerun.GrpcServerSink(port=grpc_port),
                     default_blueprint=blueprint)
    except Exception as err:          # the port is taken, ...
        raise LiveViewError(f"cannot serve the recording on port {grpc_port} "
                            f"({' '.join(str(err).split())})") from None
    url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    try:
        rerun.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=url)
    except Exception as err:
        raise LiveViewError(f"cannot serve the web viewer on port {web_port} "
                            f"({' '.join(str(err).split())})") from None
    if announce:
        announce(f"serving the web viewer: open {web_address(web_port, grpc_port)} (from "
                 f"another machine: this one's address, ports {web_port} and {grpc_port})")


def has_display() -> bool:
    """A native window can open here (always off Linux; on Linux, an X or Wayland display)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def web_address(web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT, host: str = "localhost") -> str:
    """The address to open in a browser for the web viewer served by `run --live web`."""
    from urllib.parse import quote
    url = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={quote(url, safe='')}"


def times(t) -> list:
    """The index of a block of rows: its simulated times (s) on the `sim_time` timeline."""
    return [rr().TimeColumn(TIMELINE, duration=np.asarray(t, float))]


def send(rs, path: str, index, columns) -> None:
    """One block of rows of entity `path`: index from `times(...)`, columns a
    ComponentColumnList (or a list of them); nothing for an empty index."""
    if len(index[0].as_arrow_array()) == 0:
        return
    cols = []
    for c in columns if isinstance(columns, (list, tuple)) else [columns]:
        cols.extend(c)
    rs.send_columns(path, indexes=index, columns=cols)


def log_series(rs, path, t, values, *, color=None, name=None, style: bool = True):
    """One scalar time series at entity `path`: its style (static; style=False: already
    sent), then every (t (s), value) pair on the `sim_time` timeline in one send.
    Nothing for an empty series."""
    rerun = rr()
    values = np.asarray(values, float)
    if len(values) == 0:
        return
    if style:
        rs.log(path, rerun.SeriesLines(colors=None if color is None else [color],
                                       names=None if name is None else [name]), static=True)
    rs.send_columns(path, indexes=times(t), columns=rerun.Scalars.columns(scalars=values))


def announce_stderr(line: str) -> None:
    print(f"beaconbot: {line}", file=sys.stderr, flush=True)
