"""LiDAR range noise: Gaussian with the configured sigma, from 16-bit draws."""

import jax
import numpy as np

from morlnav.sim import core
from morlnav.sim.params import make_params


def test_standard_normal_moments_and_tails():
    keys = jax.random.split(jax.random.key(0), 4000)
    z = np.asarray(jax.vmap(lambda k: core._normal16(k, 40))(keys)).ravel()  # 160k draws
    assert abs(z.mean()) < 0.01
    assert abs(z.std() - 1.0) < 0.01
    assert abs(np.mean(np.abs(z) > 1.96) - 0.05) < 0.003  # two-sided 5% tail
    assert np.abs(z).max() <= 4.45  # 16-bit inverse CDF: the tails stop near 4.4
    assert len(np.unique(z)) > 10_000


def test_lidar_noise_has_the_configured_sigma():
    noisy, exact = make_params("empty", lidar_noise=0.05), make_params("empty", lidar_noise=0.0)
    pos, heading, movers = np.array([0.3, -0.2], np.float32), 0.4, np.zeros((0, 2), np.float32)
    truth = np.asarray(core.lidar_ranges(None, exact, pos, heading, movers))
    keys = jax.random.split(jax.random.key(1), 2000)
    reads = np.asarray(jax.vmap(lambda k: core.lidar_ranges(k, noisy, pos, heading, movers))(keys))
    inside = truth < noisy.lidar_max - 0.3  # beams whose noise the range clip cannot touch
    assert inside.sum() >= 30
    err = (reads - truth[None])[:, inside]
    assert abs(err.mean()) < 0.002
    assert abs(err.std() - 0.05) < 0.002
    assert np.all(reads >= noisy.lidar_min) and np.all(reads <= noisy.lidar_max)
