"""What the episode video draws over MuJoCo's picture (with Pillow): the story of the
episode at each frame.

- beacon numbers at the lamps, in a box coloured by state (red lit, grey dark, green
  touched), in the main view and in the onboard inset (where a distant beacon is a few
  pixels, the box says where it is);
- a status line: the scenario, simulated time, the stage (for tasks that light one stage
  at a time) and the events so far;
- a banner for 1.5 s after each judges' event (touch, gate, lap, collision);
- in the overhead view, each filter's latest estimate of each beacon (a dot) with its
  95 % ellipse, clipped to the arena;
- a result card over the last frames.

Points are projected with the scene's OpenGL camera (`mjvGLCamera`: eye, forward and up
vectors and the frustum, the way `mjr_render` sets up its projection), so the labels sit
on what MuJoCo drew. Pixel coordinates: u right, v down, origin top left.
"""

from __future__ import annotations

import numpy as np

from beaconbot.config.arena import LAMP_HEIGHT
from beaconbot.io import drawing
from beaconbot.io.story import result_card, short_text

LIT, DARK, DONE = (230, 30, 20), (90, 90, 98), (30, 160, 70)
BANNER = {"touch": (30, 160, 70), "gate": (40, 110, 220), "lap": (150, 70, 200),
          "collision": (220, 30, 30)}
FILTER_RGB = {"paper": (230, 160, 20), "ekf": (40, 120, 230), "ukf": (40, 180, 90),
              "mpekf": (170, 60, 200)}
BANNER_S = 1.5        # s a banner stays up


def _font(size: int):
    from PIL import ImageFont
    return ImageFont.load_default(size=size)


def project(glcam, points, width: int, height: int):
    """(uv (n, 2) pixels, visible (n,) bool) of world points (n, 3) seen by an
    `mjvGLCamera` on a width x height viewport (in front of the camera and inside it)."""
    p = np.asarray(points, float).reshape(-1, 3)
    pos, fwd, up = (np.array(glcam.pos), np.array(glcam.forward), np.array(glcam.up))
    right = np.cross(fwd, up)
    d = p - pos
    x, y, z = d @ right, d @ up, d @ fwd
    near, bottom, top = glcam.frustum_near, glcam.frustum_bottom, glcam.frustum_top
    half_h = 0.5 * (top - bottom)
    half_w = glcam.frustum_width or half_h * width / height
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = (near * x / z - glcam.frustum_center) / half_w
        yn = (near * y / z - 0.5 * (top + bottom)) / half_h
    uv = np.stack([(xn + 1) * 0.5 * width, (1 - yn) * 0.5 * height], -1)
    ok = (z > near) & (np.abs(xn) <= 1.05) & (np.abs(yn) <= 1.05)
    return uv, ok


class Story:
    """What the record says at each time: lamps, touches, events, estimates."""

    def __init__(self, rec, summary: dict | None):
        self.rec, self.summary = rec, summary or rec.summary()
        r = rec.referee
        self.events = list(r.events) if r is not None else []
        self.staged = bool(getattr(r, "relights", False) and rec.scenario.stages)
        self.n_stages = len(rec.scenario.stages)
        self.box = drawing.arena_box([b.pos for b in rec.scenario.beacons] or np.zeros((0, 2)),
                                     rec.scenario.robot.start)
        self._estimates(rec)

    def _estimates(self, rec) -> None:
        """Each (filter, beacon)'s estimates in the world frame, by time."""
        from beaconbot.io.estimate_csv import record_tables
        _m, est, names = record_tables(rec)
        self.est = {}
        if not len(est):
            return
        rows = drawing.rows_at(rec.traj[:, 0], est[:, 0])
        mean, cov = drawing.body_to_world_many(
            rec.traj[rows, 1:4], est[:, 3:5], drawing.covariances(est[:, 5], est[:, 6], est[:, 7]))
        for key in {(int(f), int(b)) for f, b in est[:, [2, 1]]}:
            sel = (est[:, 2] == key[0]) & (est[:, 1] == key[1])
            self.est[(names[key[0]], key[1])] = (est[sel, 0], mean[sel], cov[sel])

    def touched(self, t: float) -> np.ndarray:
        out = np.zeros(len(self.rec.scenario.beacons), bool)
        for e in self.events:
            if e.t <= t + 1e-9 and e.kind == "touch":
                out[list(e.beacons)] = True
        return out

    def status(self, t: float) -> str:
        n = sum(e.t <= t + 1e-9 for e in self.events)
        stage = ""
        if self.staged:
            done = sum(e.t <= t + 1e-9 and e.kind in ("touch", "gate") for e in self.events)
            stage = f"   stage {min(done + 1, self.n_stages)}/{self.n_stages}"
        return f"{self.rec.scenario.name}   t = {t:6.2f} s{stage}   events {n}"

    def banner(self, t: float):
        """(text, colour) of the event shown at t, or None."""
        shown = [e for e in self.events if 0.0 <= t - e.t < BANNER_S]
        if not shown:
            return None
        e = shown[-1]
        return short_text(e), BANNER.get(e.kind, (60, 60, 60))

    def estimates_at(self, t: float):
        """[(filter, mean (2,), cov (2, 2))]: each latest estimate at or before t."""
        out = []
        for (name, _b), (ts, mean, cov) in sorted(self.est.items()):
            j = int(np.searchsorted(ts, t + 1e-9)) - 1
            if j >= 0:
                out.append((name, mean[j], cov[j]))
        return out


def _label(draw, uv, text, fill, font) -> None:
    x, y = float(uv[0]), float(uv[1])
    l, t_, r, b = draw.textbbox((0, 0), text, font=font)
    w, h = r - l + 6, b - t_ + 4
    box = (x - w / 2, y - h - 6, x + w / 2, y - 6)
    draw.rectangle(box, fill=fill, outline=(255, 255, 255))
    draw.text((box[0] + 3, box[1] + 2 - t_), text, fill=(255, 255, 255), font=font)
    draw.line([(x, y - 6), (x, y - 1)], fill=fill, width=2)


def draw_overlays(img, story: Story, k: int, glcam, view_rect, *, pip_cam=None, pip_rect=None,
                  estimates: bool = False, card: bool = False):
    """Draw frame k's overlays on the PIL image `img` (in place). view_rect / pip_rect:
    (left, top, width, height) pixels of the main view and of the inset."""
    from PIL import ImageDraw
    rec = story.rec
    t = float(rec.traj[k, 0])
    W, H = img.size
    draw = ImageDraw.Draw(img, "RGBA")
    small, big = _font(max(11, H // 40)), _font(max(16, H // 18))
    bw = rec.beacons_world[k if len(rec.beacons_world) > 1 else 0]
    lit = rec.lit[k] if rec.lit is not None else np.zeros(len(bw), bool)
    touched = story.touched(t)
    tops = np.column_stack([bw, np.full(len(bw), LAMP_HEIGHT + 0.05)])
    states = [DONE if d else LIT if a else DARK for a, d in zip(lit.tolist(), touched.tolist())]
    inset = None
    if pip_rect is not None:       # the main view's drawings stay off the inset
        x, y, w, h = pip_rect
        inset = img.crop((x - 2, y - 2, x + w + 2, y + h + 2))
    if estimates:
        _draw_estimates(draw, story, t, glcam, view_rect)
    for cam, rect in ((glcam, view_rect), (pip_cam, pip_rect)):
        if cam is None:
            continue
        if rect is pip_rect and inset is not None:
            img.paste(inset, (rect[0] - 2, rect[1] - 2))
        uv, ok = project(cam, tops, rect[2], rect[3])
        for i in np.flatnonzero(ok):
            _label(draw, uv[i] + rect[:2], str(i), states[i], small)
    draw.rectangle((0, 0, W, small.size + 8), fill=(0, 0, 0, 150))
    draw.text((6, 3), story.status(t), fill=(255, 255, 255), font=small)
    ban = story.banner(t)
    if ban is not None:
        text, color = ban
        l, tt, r, b = draw.textbbox((0, 0), text, font=big)
        free = W - (pip_rect[2] + 12 if pip_rect is not None else 0)   # left of the inset
        x0, y0 = max(4, (free - (r - l)) / 2 - 14), small.size + 14
        draw.rectangle((x0, y0, x0 + r - l + 28, y0 + b - tt + 14), fill=color + (225,))
        draw.text((x0 + 14, y0 + 7 - tt), text, fill=(255, 255, 255), font=big)
    if card:
        _draw_card(draw, story, W, H, big, small)
    return img


def _draw_estimates(draw, story, t, glcam, rect) -> None:
    for name, mean, cov in story.estimates_at(t):
        poly, _beyond = drawing.clip_to_box(drawing.ellipse_polygons([mean], [cov], n=40),
                                            story.box)
        pts = np.column_stack([poly[0], np.full(len(poly[0]), 0.01)])
        uv, ok = project(glcam, pts, rect[2], rect[3])
        color = FILTER_RGB.get(name, (200, 80, 80))
        if ok.all():
            draw.line([tuple(p) for p in uv + rect[:2]], fill=color + (230,), width=2)
        c, okc = project(glcam, [[*np.clip(mean, *np.array(story.box)), 0.01]], rect[2], rect[3])
        if okc[0]:
            x, y = c[0] + rect[:2]
            draw.ellipse((x - 3, y - 3, x + 3, y + 3), fill=color + (255,))


def _draw_card(draw, story, W, H, big, small) -> None:
    lines = result_card(story.summary)
    ok = bool(story.summary.get("success"))
    w, h = int(W * 0.7), int(H * 0.32)
    x0, y0 = (W - w) // 2, (H - h) // 2
    draw.rectangle((x0, y0, x0 + w, y0 + h), fill=(20, 20, 20, 210),
                   outline=(40, 180, 80) if ok else (220, 50, 40), width=4)
    y = y0 + 14
    for i, line in enumerate(lines):
        f = big if i == 0 else small
        draw.text((x0 + 18, y), line, fill=(255, 255, 255), font=f)
        y += f.size + 10


__all__ = ["project", "Story", "draw_overlays"]
