"""Shared test configuration and fixtures.

- makes ``tests/strategies.py`` importable (``from strategies import ...``);
- a hypothesis profile without per-example deadline (first calls into scipy/pinocchio are
  slow), derandomised so that failures reproduce; ``HYPOTHESIS_PROFILE`` overrides it;
- ``robot``: the benchmark heavy-duty 4R and ``ref``: its circle reference, per module (a
  module that needs another robot defines its own ``robot``);
- ``rng``: a seeded numpy generator; ``panda_urdf``, ``ur5_urdf``: URDFs shipped by the
  ``example-robot-data`` test extra (a test that needs them fails with an install hint when the extra is missing).
"""

from __future__ import annotations

import os
import site
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

sys.path.insert(0, os.path.dirname(__file__))

settings.register_profile("amgc", deadline=None, max_examples=50, derandomize=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "amgc"))


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded random generator (fresh per test)."""
    return np.random.default_rng(20240613)


def _example_robot_data_file(relative: str) -> Path:
    """A file of the ``example-robot-data`` test extra (cmeel prefix), else fail with a hint."""
    rel = Path("cmeel.prefix/share/example-robot-data/robots") / relative
    for root in [*site.getsitepackages(), site.getusersitepackages(), *sys.path]:
        candidate = Path(root) / rel
        if candidate.is_file():
            return candidate
    pytest.fail(f"example-robot-data (the test extra) is not installed: no {relative};"
                " install it with python -m pip install -e '.[test]'")


@pytest.fixture(scope="session")
def panda_urdf() -> Path:
    """Path of the Panda URDF from ``example-robot-data``."""
    return _example_robot_data_file("panda_description/urdf/panda.urdf")


@pytest.fixture(scope="session")
def ur5_urdf() -> Path:
    """Path of the UR5 URDF from ``example-robot-data``."""
    return _example_robot_data_file("ur_description/urdf/ur5_robot.urdf")


@pytest.fixture(scope="module")
def robot():
    """The benchmark heavy-duty 4R (docs/BENCHMARK.md §3)."""
    import amgc

    return amgc.robots.heavy_duty_4r()


@pytest.fixture(scope="module")
def ref(robot):
    """The circle reference of the benchmark (docs/BENCHMARK.md §2)."""
    from amgc.sim.references import make_reference

    return make_reference("circle", robot)
