"""Posterior Cramer-Rao lower bound for a fixed beacon seen by bearings (no process noise).

With the body-frame state s_k = (x', y')_k (m) and the exact transition s_k = Phi_k s_{k-1}
+ u_k of (25) (core.transition), the Fisher information follows (Tichavsky et al. 1998,
no process noise):

    J_0 = P_0^-1,
    J_k = Phi_k^-T J_{k-1} Phi_k^-1 + m_k h_k h_k^T / sigma^2,
    h_k = [-y'_k, x'_k + d] / ((x'_k + d)^2 + y'_k^2)      (gradient of (26), 1/m)

at the TRUE states s_k, with m_k = 1 where a bearing was taken (0 otherwise). The bound on
the error covariance of any estimator is J_k^-1; the headline number is
sqrt(trace(J_k^-1)) (m), the smallest achievable position RMSE.
"""

from __future__ import annotations

import numpy as np


def posterior_crlb(P0, phis, states, sigma, offset_d: float, measured=None) -> np.ndarray:
    """Bound covariances (..., K, 2, 2) after each of K measurement times.

    P0 (..., 2, 2): the prior covariance at the time of the first measurement (m^2).
    phis (..., K, 2, 2): transition from the previous measurement time to time k (phis[0]
        maps the prior's time to the first measurement; identity when they coincide).
    states (..., K, 2): true body-frame beacon positions (m). sigma: bearing noise (rad),
        scalar or (..., K). measured (..., K) bool: whether a bearing was used at k.
    Leading dimensions (...) are vectorised (e.g. many configurations of a sweep).
    """
    P0 = np.asarray(P0, float)
    return information_steps(np.linalg.inv(P0), phis, states, sigma, offset_d, measured)[0]


def information_steps(J0, phis, states, sigma, offset_d: float, measured=None):
    """The recursion of `posterior_crlb` from the Fisher information J0 (..., 2, 2) (1/m^2)
    instead of a prior covariance: (bound covariances (..., K, 2, 2), the information
    after the last step (..., 2, 2)), so that a long series can be fed in pieces (each
    piece from the last one's information: the same numbers as in one call)."""
    states = np.asarray(states, float)
    phis = np.asarray(phis, float)
    J0 = np.asarray(J0, float)
    K = states.shape[-2]
    shapes = [states.shape[:-2], J0.shape[:-2], phis.shape[:-3]]
    if measured is not None:
        measured = np.asarray(measured, bool)
        shapes.append(measured.shape[:-1])
    lead = np.broadcast_shapes(*shapes)
    states = np.broadcast_to(states, lead + (K, 2))
    sigma = np.broadcast_to(np.asarray(sigma, float), lead + (K,))
    m = np.ones(lead + (K,), bool) if measured is None else np.broadcast_to(measured, lead + (K,))
    cx = states[..., 0] + offset_d
    cy = states[..., 1]
    r2 = cx * cx + cy * cy
    h = np.stack([-cy / r2, cx / r2], -1)  # (..., K, 2)
    info = np.where(m[..., None, None], h[..., :, None] * h[..., None, :], 0.0) / (sigma ** 2)[..., None, None]
    phis = np.broadcast_to(phis, lead + (K, 2, 2))
    phinv = np.linalg.inv(phis)
    J = np.broadcast_to(J0, lead + (2, 2)).copy()
    out = np.empty(lead + (K, 2, 2))
    for k in range(K):  # the recursion is sequential in time, vectorised over (...)
        Pi = phinv[..., k, :, :]
        J = np.swapaxes(Pi, -1, -2) @ J @ Pi + info[..., k, :, :]
        out[..., k, :, :] = np.linalg.inv(J)
    return out, J


def crlb_rmse(bound_cov) -> np.ndarray:
    """sqrt(trace) of bound covariances (..., 2, 2) -> (...) m."""
    return np.sqrt(np.trace(bound_cov, axis1=-2, axis2=-1))
