"""The default layout of an episode's recording (a rerun blueprint).

Tab "episode": the map looked at from straight above (z up, so it is not mirrored as in
rerun's image-style 2D view) with the event log under it; on the right the onboard camera
(the camera's own image in pixels mode, else the scene projected through its pinhole),
the estimation error against the CRLB, and the signals (heading error, speeds, voltages,
currents, wheel speeds, traction) as tabs. The path and the event pins show their whole
history up to the time cursor (a visible time range on those entities only); everything
else shows its latest state. Tab "tracker" (runs with anonymous detections): the
robot's tracks with the course slot each is bound to (runs written by `beaconbot run`),
the detections with the beacon each came from or "clutter" (the truth, world side), and
their counts per frame.
"""

from __future__ import annotations

from beaconbot.io.rerun_stream import TIMELINE

#: entities that keep their history in the map view (a trail, not the latest state)
TRAILS = ("world/trajectory", "world/events")


def _history():
    import rerun.blueprint as rrb
    return rrb.VisibleTimeRanges([rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative())])


def map_view(box, name: str = "map (top-down)", contents="$origin/**"):
    """A 3D view of `world` looked at from straight above the arena box."""
    import rerun.blueprint as rrb
    (x0, y0), (x1, y1) = box
    cx, cy, size = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0)
    eye = rrb.EyeControls3D(position=[cx, cy - 1e-3, max(2.0, 1.1 * size)],
                            look_target=[cx, cy, 0.0], eye_up=[0.0, 1.0, 0.0])
    return rrb.Spatial3DView(origin="world", contents=contents, name=name, eye_controls=eye,
                             line_grid=False, overrides={p: _history() for p in TRAILS})


def episode_blueprint(box, *, anonymous: bool = False):
    """The blueprint of an episode drawn in arena `box` ((x0, y0), (x1, y1)) m."""
    import rerun.blueprint as rrb
    onboard = rrb.Spatial2DView(
        origin="world/robot/camera/view", name="onboard camera",
        contents=["$origin/**", "world/beacons", "world/arena", "world/robot/camera/rays",
                  "world/estimates/**"])
    signals = rrb.Tabs(
        rrb.TimeSeriesView(origin="signals/psi", name="heading error psi (rad)"),
        rrb.TimeSeriesView(contents=["signals/v", "signals/omega"], name="v (m/s), omega (rad/s)"),
        rrb.TimeSeriesView(origin="signals/voltage", name="motor voltage (V)"),
        rrb.TimeSeriesView(origin="signals/current", name="motor current (A)"),
        rrb.TimeSeriesView(origin="signals/wheel", name="wheel speed (rad/s)"),
        rrb.TimeSeriesView(origin="signals/traction", name="traction |F_t|/(mu F_n)"))
    episode = rrb.Horizontal(
        rrb.Vertical(map_view(box), rrb.TextLogView(origin="events", name="events"),
                     row_shares=[3, 1]),
        rrb.Vertical(onboard,
                     rrb.TimeSeriesView(origin="errors", name="estimation error (m) vs CRLB"),
                     signals, row_shares=[2, 2, 2]),
        column_shares=[3, 2], name="episode")
    if not anonymous:
        return rrb.Blueprint(episode, collapse_panels=False)
    tracker = rrb.Horizontal(
        map_view(box, "tracks (T id -> slot) and detections: beacon or clutter (truth)",
                 contents=["world/**", "- world/estimates/**"]),
        rrb.Vertical(rrb.TimeSeriesView(origin="tracker/tracks", name="tracks"),
                     rrb.TimeSeriesView(origin="tracker/detections", name="detections per frame"),
                     rrb.TextLogView(origin="events", name="events")),
        column_shares=[3, 2], name="tracker")
    return rrb.Blueprint(rrb.Tabs(episode, tracker, active_tab=0), collapse_panels=False)


__all__ = ["episode_blueprint", "map_view", "TRAILS"]
