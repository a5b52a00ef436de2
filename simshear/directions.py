"""Directions in the plane, as the whole project measures them: the one place of the angle convention.

Angles are counterclockwise from the vertical (+y) axis: the unit direction at theta is
u(theta) = (-sin theta, cos theta) (:func:`direction`), and the angle of a unit vector n is
atan2(-n_x, n_y) (:func:`contact_angles`). An axial quantity (a principal direction, a fabric direction:
period pi) is wrapped to (-pi/2, pi/2] (:func:`wrap_axial`). A contact's tangent is its normal rotated
by +90 deg, t = (-n_y, n_x) (:func:`tangent`), so that t points toward increasing theta (t = du/dtheta);
the tangential force ft of a contact is its component along t.

The run's per-record measurements (`simshear.measure`) and the analysis (`simshear.analysis`) both use
these; angles are in radians.
"""

from __future__ import annotations

import numpy as np

__all__ = ["contact_angles", "direction", "tangent", "wrap_axial"]

_TWO_PI = 2.0 * np.pi


def wrap_axial(angle) -> np.ndarray:
    """Wrap an axial angle [rad] (period pi) to (-pi/2, pi/2]."""
    a = np.asarray(angle, dtype=float)
    w = np.mod(a + 0.5 * np.pi, np.pi) - 0.5 * np.pi  # in [-pi/2, pi/2)
    return np.where(np.isclose(w, -0.5 * np.pi, rtol=0.0, atol=1e-15), 0.5 * np.pi, w)


def contact_angles(normal) -> np.ndarray:
    """Angle [rad] of each unit normal (M, 2), counterclockwise from +y, in [0, 2pi)."""
    n = np.asarray(normal, dtype=float)
    if n.ndim != 2 or n.shape[1] != 2:
        raise ValueError(f"normal must have shape (M, 2), got {n.shape}")
    return np.mod(np.arctan2(-n[:, 0], n[:, 1]), _TWO_PI)


def direction(theta) -> np.ndarray:
    """Unit vector(s) (-sin theta, cos theta) for angle(s) theta [rad]; shape (..., 2)."""
    theta = np.asarray(theta, dtype=float)
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def tangent(normal) -> np.ndarray:
    """t = n rotated by +90 deg (counterclockwise): (n_x, n_y) -> (-n_y, n_x). Shape (M, 2)."""
    n = np.asarray(normal, dtype=float)
    return np.stack([-n[..., 1], n[..., 0]], axis=-1)
