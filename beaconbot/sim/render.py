"""Offscreen OpenGL for MuJoCo's renderer: the context the pixel camera and the video use.

`offscreen_context(model, w, h, font)` makes the context current and binds the offscreen
framebuffer; `gl_available()` says whether one can be made here. MuJoCo's MUJOCO_GL
backend is used, except that on a Linux machine with no display its GLFW default is
replaced by EGL (headless). No context: one `RenderError` line.
"""

from __future__ import annotations

import os
import sys

import mujoco

from beaconbot.errors import BeaconbotError

SHADOW_SIZE = 1024      # px, shadow map when shadows are on (MuJoCo's default 4096 is slow)


class RenderError(BeaconbotError):
    """No OpenGL context for offscreen rendering (or the encoder failed)."""


def _gl_context(width: int, height: int):
    """An offscreen OpenGL context: the backend MuJoCo picked at import (MUJOCO_GL), except
    that on a Linux machine with no display its GLFW default is replaced by EGL (headless),
    so rendering works even if MUJOCO_GL was not set before mujoco was first imported."""
    headless = (sys.platform.startswith("linux") and not os.environ.get("DISPLAY")
                and not os.environ.get("WAYLAND_DISPLAY"))
    backend = getattr(mujoco.GLContext, "__module__", "")
    if headless and "glfw" in backend:
        from mujoco.egl import GLContext
        return GLContext(width, height)
    return mujoco.GLContext(width, height)


def offscreen_context(model, width: int, height: int, font_scale):
    """(gl, MjrContext) for offscreen rendering of `model` at width x height: grows the
    model's offscreen buffer if needed, makes the context current and binds the offscreen
    framebuffer. Raises RenderError with one clear line when no OpenGL is available."""
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    try:
        gl = _gl_context(vis.offwidth, vis.offheight)
        gl.make_current()
        ctx = mujoco.MjrContext(model, font_scale)
    except Exception as err:   # no GL: MuJoCo and PyOpenGL raise plain exceptions
        raise RenderError(f"cannot render offscreen ({type(err).__name__}: "
                          f"{' '.join(str(err).split())}); set MUJOCO_GL=egl on a "
                          "headless machine") from None
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
    return gl, ctx


def gl_available() -> bool:
    """True if an offscreen context can be made and MuJoCo can render into it."""
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/>"
                                               "</worldbody></mujoco>")
        ctx = _gl_context(64, 48)
        ctx.make_current()
        mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mjr.free()
        ctx.free()
        return True
    except Exception:
        return False
