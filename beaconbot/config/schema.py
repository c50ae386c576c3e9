"""A scenario and the loop's settings as frozen dataclasses (SI units).

What a scenario file holds (`beaconbot.config.load` reads and checks it) and the control
loop's settings (`ControlConfig`, overridden by the file's `[control]` table). Units:
metres, seconds, radians -- except the camera's `noise_deg` / `fov_deg` and the estimate
prior's `prior_sigma_bearing_deg`, which are degrees as their names say.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from beaconbot.config.names import FILTERS

#: rad: the least bearing noise the estimators assume (0.01 deg), see
#: CameraConfig.filter_sigma
SIGMA_FLOOR = math.radians(0.01)

WHEELS = ("left", "right")


CAMERA_MODES = ("geometric", "pixels")


MOTION_MODES = ("spin", "active")


@dataclass(frozen=True)
class RobotConfig:
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x (m), y (m), heading (rad)


@dataclass(frozen=True)
class CameraConfig:
    rate_hz: float = 5.0
    noise_deg: float = 0.5  # standard deviation of the bearing noise
    fov_deg: float = 90.0  # full horizontal field of view
    mode: str = "geometric"
    identities: bool = True
    detection_probability: float = 1.0
    clutter_rate: float = 0.0  # mean false bearings per frame
    offset_d: float = 0.0  # m; camera at x' = -offset_d (behind the axle when > 0)
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outlier_probability: float = 0.0

    @property
    def sigma(self) -> float:
        """Bearing noise standard deviation in radians."""
        return math.radians(self.noise_deg)

    @property
    def filter_sigma(self) -> float:
        """The bearing noise the robot's estimators assume (rad): `sigma`, but at least
        SIGMA_FLOOR. A noise-free camera (noise_deg = 0) is a legitimate set-up, yet a
        filter's update needs a positive measurement variance, and a real camera still
        quantises (a pixel of the 160-pixel, 90 deg image is 0.56 deg; centroids resolve
        a fiftieth of it)."""
        return max(self.sigma, SIGMA_FLOOR)

    @property
    def half_fov(self) -> float:
        """Half the field of view in radians."""
        return math.radians(self.fov_deg) / 2.0


@dataclass(frozen=True)
class Beacon:
    pos: tuple[float, float]  # world frame, m
    velocity: tuple[float, float] = (0.0, 0.0)  # m/s


@dataclass(frozen=True)
class Stage:
    beacons: tuple[int, ...]


@dataclass(frozen=True)
class MotionConfig:
    mode: str = "spin"
    v: float = 0.0  # m/s
    omega_amplitude: float = 1.0  # rad/s
    omega_frequency: float = 3.5  # rad/s

    def omega(self, t):
        """omega(t) = amplitude * cos(frequency * t) (rad/s); works on arrays."""
        if type(t) is float:      # the closed loop's every step: the C library's cos, which
            # is numpy's too where its kernels are pinned (beaconbot.kernels)
            return self.omega_amplitude * math.cos(self.omega_frequency * t)
        import numpy as np

        return self.omega_amplitude * np.cos(self.omega_frequency * np.asarray(t, float))

    def heading_change(self, t):
        """Integral of omega from 0 to t (rad), closed form; works on arrays."""
        import numpy as np

        t = np.asarray(t, float)
        if self.omega_frequency == 0.0:
            return self.omega_amplitude * t
        return self.omega_amplitude / self.omega_frequency * np.sin(self.omega_frequency * t)


@dataclass(frozen=True)
class EstimateConfig:
    filters: tuple[str, ...] = tuple(FILTERS)
    prior_sigma_range: float = 0.3  # m, along the first line of sight
    prior_sigma_bearing_deg: float = 3.0  # across it
    prior_range: float = 1.5  # m, nominal range for a prior taken from the first bearing
    gate_nis: float | None = None  # reject bearings with innovation^2/S above this
    substep_s: float = 0.01  # s, kinematic integration / prediction step

    @property
    def prior_sigma_bearing(self) -> float:
        return math.radians(self.prior_sigma_bearing_deg)


@dataclass(frozen=True)
class SlipPatch:
    """A low-friction rectangle on the floor (world frame, m): tyre friction `friction`
    while a wheel's contact point is inside [x0, x1] x [y0, y1]."""

    x0: float
    y0: float
    x1: float
    y1: float
    friction: float

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True)
class FaultsConfig:
    """Faults injected into a run (docs/robustness.md). Times in s of simulated time."""

    drop_bursts: tuple[tuple[float, float], ...] = ()   # (start, duration): camera blind
    drop_burst_rate: float = 0.0      # random blackouts per second (Poisson, seeded)
    drop_burst_s: float = 1.0         # s, length of each random blackout
    beacon_off: tuple[tuple[int, float], ...] = ()      # (beacon, t): its lamp dies at t
    slip_patches: tuple[SlipPatch, ...] = ()
    u_max: float | None = None        # V, motor voltage limit (a sagging supply) ...
    u_max_t: float = 0.0              # ... from this time on
    stuck_wheel: str | None = None    # "left" | "right": the wheel seizes ...
    stuck_t: float = 0.0              # ... at this time

    @property
    def any(self) -> bool:
        return self != FaultsConfig()


@dataclass(frozen=True)
class Scenario:
    name: str
    task: str
    duration: float
    seed: int = 0
    laps: int | None = None
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    beacons: tuple[Beacon, ...] = ()
    stages: tuple[Stage, ...] = ()
    motion: MotionConfig | None = None
    estimate: EstimateConfig | None = None
    control: dict = field(default_factory=dict)   # [control] overrides of control.ControlConfig
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    path: str = "<memory>"
    #: (dotted key, why) of what the file gives but the task does not use (warned about)
    ignored: tuple[tuple[str, str], ...] = ()


#: [control] active: information-seeking motion in the closed loop (beaconbot.active_control)
ACTIVE_MODES = ("off", "look", "blend")


@dataclass(frozen=True)
class ControlConfig:
    """Loop settings (SI). Defaults suit the shipped robot."""

    rate_hz: float = 100.0          # control rate (physics runs at the MJCF timestep)
    v_max: float = 0.7              # m/s, cruise speed v = rho omega_0
    omega_max: float = 4.0          # rad/s, turn-rate limit
    k_psi: float = 3.0              # 1/s, steering gain k in omega = k psi (36)
    accel_max: float = 1.5          # m/s^2, forward acceleration limit
    alpha_max: float = 12.0         # rad/s^2, yaw acceleration limit
    turn_in_place_deg: float = 60.0  # |psi| above this: slow down to turn (v -> 0)
    bandwidth: float = 30.0         # rad/s, wheel-speed loop bandwidth (sets Kp)
    filter: str = "mpekf"           # which estimator drives the robot (modified polar EKF)
    active: str = "off"             # active sensing: off | look | blend (active_control.py)
    active_weight: float = 10.0     # blend: nats per metre of progress toward the target
    autopilot: str = "paper"        # the robot's computer (config.names.AUTOPILOTS or a plug-in)
    associator: str = "gnn"         # anonymous bearings: the tracker's data associator
