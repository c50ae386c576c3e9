"""Render models/beaconbot.png offscreen (MUJOCO_GL=egl): .venv/bin/python models/render_picture.py"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco

from beaconbot import sim

m = sim.load_model()
d = mujoco.MjData(m); mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 480, 640)
cam = mujoco.MjvCamera(); cam.lookat[:] = (-0.06, 0, 0.05); cam.distance = 0.75
cam.azimuth = 140; cam.elevation = -25
opt = mujoco.MjvOption()
r.update_scene(d, cam, opt)
img = r.render()
import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
plt.imsave("models/beaconbot.png", img)
# the onboard camera view, for a quick look
r2 = mujoco.Renderer(m, 240, 320); r2.update_scene(d, "camera"); plt.imsave("/tmp/beaconbot_onboard.png", r2.render())
print("ok", img.shape)
