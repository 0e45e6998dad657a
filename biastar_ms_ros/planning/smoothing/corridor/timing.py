"""Time allocation of the corridor smoother (seconds, metres)."""

from __future__ import annotations

import numpy as np

from ...polyline import cumulative_arc_length
from ...trajectory import Limits
from ..min_snap.time_allocation import profile_segment_times


def path_trapezoid_times(points: np.ndarray, limits: Limits) -> np.ndarray:
    """Durations (s) of the segments of a polyline (K, 2) metres under ONE rest-to-rest
    trapezoidal speed profile over its whole length (no stops or slow-downs at vertices)."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    s = cumulative_arc_length(points)
    total = s[-1]
    a, v = limits.max_acceleration, limits.max_velocity
    speed = np.minimum(v, np.sqrt(2.0 * a * np.minimum(s, total - s)))
    return np.maximum(profile_segment_times(seg, speed, limits), 1e-9)
