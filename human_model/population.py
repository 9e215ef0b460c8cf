"""A reproducible population of synthetic volunteers.

Volunteer i is drawn from `np.random.SeedSequence([seed, i])`, so it does not change when the
population grows. Each parameter takes one draw, in the fixed order of `PARAM_SPECS`.
"""

from __future__ import annotations

import math

import numpy as np

from human_model.errors import HumanModelError, check
from human_model.params import ARM_DAMPING_RATIO_RANGE_S, PARAM_SPECS, VolunteerParams

MAX_VOLUNTEERS = 100_000


def sample_volunteer(rng: np.random.Generator, volunteer_id: str = "") -> VolunteerParams:
    """Draw one volunteer: uniform or log-uniform within each sampling range of `PARAM_SPECS`."""
    if not isinstance(rng, np.random.Generator):
        raise HumanModelError(f"rng={rng!r} must be a numpy.random.Generator (np.random.default_rng(seed))")
    u = rng.random(len(PARAM_SPECS)).tolist()  # one draw per parameter, in table order
    values: dict[str, float] = {}
    for (name, spec), ui in zip(PARAM_SPECS.items(), u):
        if spec.distribution == "uniform":
            values[name] = spec.sample_lo + ui * (spec.sample_hi - spec.sample_lo)
        elif spec.distribution == "log-uniform":
            values[name] = math.exp(math.log(spec.sample_lo) + ui * math.log(spec.sample_hi / spec.sample_lo))
        else:  # "derived": the damping follows the stiffness, B = beta·K
            values[name] = ui
    beta_lo, beta_hi = ARM_DAMPING_RATIO_RANGE_S
    beta_s = beta_lo + values["arm_damping_Ns_per_m"] * (beta_hi - beta_lo)
    damping = PARAM_SPECS["arm_damping_Ns_per_m"]
    values["arm_damping_Ns_per_m"] = min(max(beta_s * values["arm_stiffness_N_per_m"], damping.sample_lo),
                                         damping.sample_hi)
    return VolunteerParams(**values, volunteer_id=volunteer_id)


class Population:
    """`n` volunteers from `seed`; volunteer i depends only on (seed, i)."""

    sample_volunteer = staticmethod(sample_volunteer)

    def __init__(self, n: int, seed: int) -> None:
        check.integer_in("n", n, 1, MAX_VOLUNTEERS)
        check.integer_in("seed", seed, 0)
        self.n = n
        self.seed = seed
        self._volunteers = tuple(
            sample_volunteer(np.random.default_rng(np.random.SeedSequence([seed, i])), f"s{seed}-v{i:03d}")
            for i in range(n)
        )

    @property
    def volunteers(self) -> tuple[VolunteerParams, ...]:
        return self._volunteers
