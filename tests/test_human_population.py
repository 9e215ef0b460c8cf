"""Population: reproducible from the seed, volunteer i independent of n, every parameter in its range."""

import math

import numpy as np
import pytest

from human_model import PARAM_SPECS, HumanModelError, Population, VolunteerParams, sample_volunteer
from human_model.params import ARM_DAMPING_RATIO_RANGE_S


def test_same_seed_same_volunteers_and_volunteer_i_does_not_change_when_n_grows() -> None:
    small, large = Population(5, seed=42), Population(40, seed=42)
    assert small.volunteers == Population(5, seed=42).volunteers
    assert large.volunteers[:5] == small.volunteers
    assert Population(5, seed=43).volunteers != small.volunteers
    assert len({v.to_dict()["arm_stiffness_N_per_m"] for v in large.volunteers}) == 40  # all different
    assert [v.volunteer_id for v in small.volunteers] == [f"s42-v{i:03d}" for i in range(5)]


def test_volunteer_i_comes_from_the_seed_sequence_of_seed_and_i() -> None:
    pop = Population(3, seed=7)
    rng = np.random.default_rng(np.random.SeedSequence([7, 2]))
    assert sample_volunteer(rng, "s7-v002") == pop.volunteers[2]
    assert Population.sample_volunteer is sample_volunteer


def test_every_sampled_parameter_lies_in_its_sampling_range_and_spreads_over_it() -> None:
    vols = Population(300, seed=3).volunteers
    for name, spec in PARAM_SPECS.items():
        x = np.array([getattr(v, name) for v in vols])
        assert np.all((x >= spec.sample_lo) & (x <= spec.sample_hi)), name
        span = spec.sample_hi - spec.sample_lo
        assert x.max() - x.min() > 0.7 * span, name  # not collapsed on one value


def test_log_uniform_parameters_have_their_median_at_the_geometric_mean() -> None:
    vols = Population(400, seed=5).volunteers
    for name, spec in PARAM_SPECS.items():
        if spec.distribution != "log-uniform":
            continue
        x = np.log([getattr(v, name) for v in vols])
        u = (x - math.log(spec.sample_lo)) / math.log(spec.sample_hi / spec.sample_lo)  # U[0, 1] if log-uniform
        assert abs(np.median(u) - 0.5) < 0.08, name
        assert abs(np.mean(u < 0.25) - 0.25) < 0.07, name


def test_damping_follows_stiffness_with_the_sampled_ratio_unless_clipped() -> None:
    lo, hi = ARM_DAMPING_RATIO_RANGE_S
    spec = PARAM_SPECS["arm_damping_Ns_per_m"]
    for v in Population(200, seed=11).volunteers:
        ratio = v.arm_damping_Ns_per_m / v.arm_stiffness_N_per_m
        clipped = v.arm_damping_Ns_per_m in (spec.sample_lo, spec.sample_hi)
        assert clipped or lo - 1e-12 <= ratio <= hi + 1e-12
    k = np.array([v.arm_stiffness_N_per_m for v in Population(200, seed=11).volunteers])
    b = np.array([v.arm_damping_Ns_per_m for v in Population(200, seed=11).volunteers])
    assert np.corrcoef(k, b)[0, 1] > 0.8


def test_sampled_volunteers_are_valid_params() -> None:
    for v in Population(50, seed=0).volunteers:
        assert isinstance(v, VolunteerParams)
        assert VolunteerParams.from_dict(v.to_dict()) == v
        assert v.peak_force_N > v.preferred_force_N


@pytest.mark.parametrize("n, seed", [(0, 1), (-1, 1), (2.0, 1), (True, 1), (3, -1), (3, 1.5), (3, None)])
def test_bad_counts_and_seeds_are_rejected(n: object, seed: object) -> None:
    with pytest.raises(HumanModelError):
        Population(n, seed)  # type: ignore[arg-type]


def test_sample_volunteer_needs_a_generator() -> None:
    with pytest.raises(HumanModelError, match="numpy.random.Generator"):
        sample_volunteer(np.random.RandomState(1))  # type: ignore[arg-type]
