"""The corridor's map-frame coefficients (planning/smoothing/corridor/world.py) against the
numpy steps ``_to_world`` ran before, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biastar_ms_ros.planning.smoothing.bernstein import BEZIER_TO_POWER
from biastar_ms_ros.planning.smoothing.corridor.world import world_coefficients


def _numpy_steps(ctrl, origin, res, ox, oy, yaw):
    """The former body of ``smoother._to_world`` (the reference)."""
    cells = ctrl + origin[None, None, :]
    coef_g = np.matmul(BEZIER_TO_POWER, cells) * res
    cos, sin = math.cos(yaw), math.sin(yaw)
    coef = np.empty_like(coef_g)
    coef[..., 0] = cos * coef_g[..., 0] - sin * coef_g[..., 1]
    coef[..., 1] = sin * coef_g[..., 0] + cos * coef_g[..., 1]
    coef[:, 0, 0] += ox
    coef[:, 0, 1] += oy
    return coef


@pytest.mark.parametrize("seed", range(6))
def test_world_coefficients_equal_the_numpy_steps(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.choice([1, 2, 7, 300, 4000]))
    ctrl = rng.uniform(-600.0, 600.0, (m, 8, 2)) * 10.0 ** rng.uniform(-3, 1)
    args = (rng.uniform(-50, 50, 2), float(rng.choice([0.05, 1.0, 0.031])),
            float(rng.uniform(-100, 100)), float(rng.uniform(-100, 100)),
            float(rng.uniform(-np.pi, np.pi)))
    assert np.array_equal(world_coefficients(ctrl, *args[:2], *args[2:]),
                          _numpy_steps(ctrl, *args))


def test_world_coefficients_on_hostile_input():
    """One piece at rest, yaw 0 and pi, a non-contiguous input, bad shapes (ValueError)."""
    still = np.full((1, 8, 2), 3.25)
    for yaw in (0.0, np.pi, -np.pi / 2):
        assert np.array_equal(world_coefficients(still, np.zeros(2), 0.05, 1.0, 2.0, yaw),
                              _numpy_steps(still, np.zeros(2), 0.05, 1.0, 2.0, yaw))
    rng = np.random.default_rng(4)
    wide = rng.normal(size=(5, 8, 4))[..., ::2]  # strided
    assert np.array_equal(world_coefficients(wide, np.ones(2), 1.0, 0.0, 0.0, 0.2),
                          _numpy_steps(wide, np.ones(2), 1.0, 0.0, 0.0, 0.2))
    for bad, origin in ((still[:, :7], np.zeros(2)), (still[0], np.zeros(2)),
                        (still, np.zeros(3))):
        with pytest.raises(ValueError):
            world_coefficients(bad, origin, 0.05, 0.0, 0.0, 0.0)
