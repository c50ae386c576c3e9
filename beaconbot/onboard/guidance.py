"""Guidance laws of the paper, (34)-(40): the heading error psi that the steering law
omega = k psi (36) turns to zero.

Pure geometry in the body frame (origin O' at the axle midpoint, x forward, y left); no
MuJoCo, no estimator. Angles in rad, positions in m.
"""

from __future__ import annotations

import math

import numpy as np


def psi_to_point(p) -> float:
    """Go to a beacon: the programmed path is the segment O'->p, so psi is p's bearing
    seen from O' (the paper assumes the camera at O' here; we use the estimated position
    instead of the raw camera bearing, which removes the camera offset)."""
    return float(np.arctan2(p[1], p[0]))


def gate_circle_centre(r_a, r_b, *, eps: float = 1e-9):
    """(38): centre r_O of the circle through O' that meets line AB at its midpoint C at a
    right angle. Returns None in the degenerate case |r_A|^2 = |r_B|^2 (the arc becomes the
    straight segment O'C; see `psi_through_gate`).

    lambda = ((r_A - r_B)^2 / 4 - r_B^2) / (r_A^2 - r_B^2),  r_O = lambda r_A + (1-lambda) r_B.
    Plain float arithmetic (this runs every control step); returns a (2,) array.
    """
    ax, ay = float(r_a[0]), float(r_a[1])
    bx, by = float(r_b[0]), float(r_b[1])
    a2, b2 = ax * ax + ay * ay, bx * bx + by * by
    den = a2 - b2
    if abs(den) <= eps * max(a2, b2, 1e-300):
        return None
    dx, dy = ax - bx, ay - by
    lam = (0.25 * (dx * dx + dy * dy) - b2) / den
    return np.array([lam * ax + (1.0 - lam) * bx, lam * ay + (1.0 - lam) * by])


def gate_direction_vector(r_a, r_b):
    """(40), corrected (errata 3): a vector u proportional to r_O without the division,
    u = [(r_A + r_B).(r_A - 3 r_B)] r_A + [(r_A + r_B).(3 r_A - r_B)] r_B.
    (The paper prints r_A at the end of both terms.) u = 4 (r_A^2 - r_B^2) r_O."""
    r_a, r_b = np.asarray(r_a, float), np.asarray(r_b, float)
    s = r_a + r_b
    return (s @ (r_a - 3 * r_b)) * r_a + (s @ (3 * r_a - r_b)) * r_b


def psi_through_gate(r_a, r_b) -> float:
    """(39) with (38): heading error to follow the arc through O' that crosses the gate AB
    at its midpoint at a right angle.

    The tangent of the circle at O' is perpendicular to r_O, so tan psi = -x_O / y_O (39).
    Of the two tangent directions we take the one that reaches C going forward along the
    arc -- the one pointing to C's side of the line through O' and r_O. Degenerate cases:
    - r_A^2 = r_B^2 (the arc is the segment O'C; the paper's limit tan psi -> y_C/x_C):
      drive at the midpoint C;
    - the gate behind or beside the robot (f'_y(0,0) = 0, y_O = 0): psi = +-pi/2, turn
      towards C, never a division by zero.
    Returns psi in (-pi, pi].
    """
    cx = 0.5 * (float(r_a[0]) + float(r_b[0]))
    cy = 0.5 * (float(r_a[1]) + float(r_b[1]))
    return psi_on_arc(gate_circle_centre(r_a, r_b), cx, cy)


def psi_on_arc(r_o, cx: float, cy: float) -> float:
    """(39): heading error along the circle of centre r_o through O' towards C = (cx, cy);
    r_o None (degenerate, r_A^2 = r_B^2) means the straight segment O'C."""
    if r_o is None:
        return math.atan2(cy, cx)
    # Tangent at O': perpendicular to r_O. Choose the sign whose direction has a positive
    # component towards C along the circle: t . c > 0 (C lies ahead along the arc from O').
    tx, ty = -float(r_o[1]), float(r_o[0])
    if tx * cx + ty * cy < 0:
        tx, ty = -tx, -ty
    return math.atan2(ty, tx)
