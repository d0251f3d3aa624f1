"""docs/BENCHMARK.md §4 scenarios: initial conditions, plant densities and durations.

- ``nominal`` (S1): ``theta(0) = [-10, 70, -90, -70] deg``, ``dtheta(0) = 0``, exact model, 60 s.
- ``adaptive-minus10`` / ``adaptive-plus10`` (S2): ``theta(0) = theta^d(0)``, every link's
  density scaled by 0.9 / 1.1 in the plant while the controller keeps the nominal model, 60 s
  (the ``||L_hat_i||`` histories use 120 s).
- ``nominal-minus10`` / ``nominal-plus10``: S1's start with S2's plants (not in the paper; the
  case AMGC's bounded law is for, docs/ADAPTATION.md). Any scenario's plant density can also be
  replaced with :func:`with_plant_density` (``--plant-density``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amgc.errors import UnknownNameError


@dataclass(frozen=True)
class Scenario:
    """Initial state, plant density scale and duration of one case of the study."""

    name: str
    q0_deg: tuple[float, ...] | None  # None: start on the desired trajectory
    density_scale: float
    duration: float
    description: str

    def initial_state(self, reference) -> tuple[np.ndarray, np.ndarray]:
        """``(q0, dq0)`` (n,) for this scenario and reference."""
        q_d, dq_d, _ = reference.joint(0.0)
        if self.q0_deg is None:
            return q_d.copy(), dq_d.copy()
        if len(self.q0_deg) != reference.robot.dof:
            raise UnknownNameError(
                f"scenario {self.name!r}: defined for a {len(self.q0_deg)}-joint robot,"
                f" got {reference.robot.dof} joints"
            )
        return np.deg2rad(np.array(self.q0_deg)), np.zeros(reference.robot.dof)


SCENARIOS: dict[str, Scenario] = {
    "nominal": Scenario("nominal", (-10.0, 70.0, -90.0, -70.0), 1.0, 60.0,
                        "S1: large initial error, exact model"),
    "adaptive-minus10": Scenario("adaptive-minus10", None, 0.9, 60.0,
                                 "S2: start on the reference, plant densities x0.9"),
    "adaptive-plus10": Scenario("adaptive-plus10", None, 1.1, 60.0,
                                "S2: start on the reference, plant densities x1.1"),
    "tracking": Scenario("tracking", None, 1.0, 60.0, "start on the reference, exact model (any robot)"),
    # #12: S1's start with S2's plants (not in the paper; AMGC's bounded law)
    "nominal-minus10": Scenario("nominal-minus10", (-10.0, 70.0, -90.0, -70.0), 0.9, 60.0,
                                "S1's large initial error, plant densities x0.9"),
    "nominal-plus10": Scenario("nominal-plus10", (-10.0, 70.0, -90.0, -70.0), 1.1, 60.0,
                               "S1's large initial error, plant densities x1.1"),
}


def with_plant_density(scenario: Scenario, density) -> Scenario:
    """``scenario`` with every link's plant density scaled by ``density`` (a finite number > 0)
    instead of the scenario's own scale (CLI ``--plant-density``, study ``run.plant_density``)."""
    import dataclasses

    from amgc.control.gains import scalar_validator

    rho = scalar_validator("positive")("plant_density", density)
    return dataclasses.replace(scenario, density_scale=rho,
                               description=f"{scenario.description}; plant densities x{rho:g}")


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise UnknownNameError(f"scenario: expected one of {list(SCENARIOS)}, got {name!r}") from None
