"""Shared fixtures and helpers for the test suite."""

import os

import numpy as np
import pytest

#: SPHCVT_NUM_THREADS as the test run found it
THREADS_ENV_AT_START = os.environ.get("SPHCVT_NUM_THREADS")
if "PYTEST_XDIST_WORKER" in os.environ and THREADS_ENV_AT_START is None:
    # several test processes share the cores: one kernel thread each (tests/test_threads.py
    # sets its own counts; results do not depend on them)
    os.environ["SPHCVT_NUM_THREADS"] = "1"
#: SPHCVT_NUM_THREADS during the tests
THREADS_ENV = os.environ.get("SPHCVT_NUM_THREADS")


def assert_same_evaluation(ev, ref) -> None:
    """Two evaluations agree bit for bit: energy, gradient, moments, areas, rounding noise."""
    assert ev.energy == ref.energy
    assert np.array_equal(ev.gradient, ref.gradient)
    assert np.array_equal(ev.moments.mass, ref.moments.mass)
    assert np.array_equal(ev.moments.first_moment, ref.moments.first_moment)
    assert np.array_equal(ev.moments.energy, ref.moments.energy)
    assert np.array_equal(ev.areas, ref.areas)
    assert ev.energy_noise == ref.energy_noise


def random_sphere(n, seed=0, radius=1.0):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3))
    return radius * x / np.linalg.norm(x, axis=1)[:, None]


def random_rotation(seed=0):
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# hypothesis profiles of the reliability suite (issue 17): "ci" (default), "quick", "long";
# choose with HYPOTHESIS_PROFILE
try:
    from _reliability import register_profiles
except ImportError:  # hypothesis not installed: the property tests are not collected either
    pass
else:
    register_profiles()
