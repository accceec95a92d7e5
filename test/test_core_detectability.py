"""
The matched-filter detection bound (core/estimation/detectability.py), over every model.

Its scaling (the bound depends on force over noise only), its impulses, its matched filter checked
by simulation, and the estimator never seeing a push sooner than the bound lets it (under the
realistic profile: test_core_estimation's profiled bags).
"""

from __future__ import annotations

from dataclasses import replace
import math

from balance_ros.core.dynamics.contact import ContactDynamics
from balance_ros.core.dynamics.profile import load_profile
from balance_ros.core.errors import ConfigError
from balance_ros.core.estimation.detectability import DetectionBound, RESOLUTION
from balance_ros.core.estimation.observer import (
    EstimatorSettings, joint_noise, momentum_reading_noise, sensor_settings,
)
from balance_ros.core.model.push import direction_vector, IMPULSE_DURATION
from balance_ros.core.parameters import node_settings
from factory import CASES, ModelCase, REPO, robot
import numpy as np
import pytest

NOISE_FIELDS = ('position_noise_revolute', 'position_noise_prismatic', 'velocity_noise_revolute',
                'velocity_noise_prismatic')


def settings(case: ModelCase, noise_scale: float = 1.0) -> EstimatorSettings:
    """Return the case's estimator set for the realistic profile's sensors, its noise scaled."""
    model = robot(case.name)
    exact = node_settings(EstimatorSettings, 'push_estimator', model, str(model.spec.path))
    noisy = sensor_settings(exact, load_profile(REPO / 'config' / 'profiles' / 'realistic.yaml'))
    return replace(noisy, **{f: noise_scale * getattr(noisy, f) for f in NOISE_FIELDS})


@pytest.mark.parametrize('case', CASES, ids=[c.name for c in CASES])
def test_the_bound_depends_on_force_over_noise(case: ModelCase) -> None:
    """
    Twice the force under twice the noise is seen as soon; twice the force alone sooner.

    With exact readings at once.
    """
    model = robot(case.name)
    force = 15.0 * direction_vector(case.push_direction)
    base, doubled = (DetectionBound(model, settings(case, scale)) for scale in (1.0, 2.0))
    delay = base.earliest_detection(force)
    assert 0 < delay < 0.1
    assert doubled.earliest_detection(2 * force) == pytest.approx(delay, abs=2 * RESOLUTION)
    assert base.earliest_detection(2 * force) < delay
    exact = node_settings(EstimatorSettings, 'push_estimator', model, str(model.spec.path))
    assert DetectionBound(model, exact).earliest_detection(force) == 0.0


@pytest.mark.parametrize('case', CASES, ids=[c.name for c in CASES])
def test_an_impulse_is_seen_no_sooner_than_its_constant_push(case: ModelCase) -> None:
    """
    An impulse adds to the readings what its constant push does until it ends, then less.

    A strong one is seen before it ends, as soon as its constant push; a weak one later.
    """
    bound = DetectionBound(robot(case.name), settings(case))
    unit = direction_vector(case.push_direction)
    strong = bound.earliest_detection(100.0 * unit)
    assert strong < IMPULSE_DURATION
    assert bound.earliest_detection(100.0 * unit, IMPULSE_DURATION) == strong
    weak = 0.1 * unit
    assert IMPULSE_DURATION < bound.earliest_detection(weak) < bound.earliest_detection(
        weak, IMPULSE_DURATION)


@pytest.mark.parametrize('case', CASES, ids=[c.name for c in CASES])
def test_the_matched_filter_statistic_by_simulation(case: ModelCase) -> None:
    """
    Readings drawn with the estimator's noise: the matched filter's mean is ``snr``, its std 1.

    5000 runs of the samples up to 30 ms after a 10 N push's onset.
    """
    model, estimator = robot(case.name), settings(case)
    bound = DetectionBound(model, estimator)
    force, delay = 10.0 * direction_vector(case.push_direction), 0.03
    variances = joint_noise(model, estimator)
    position, momentum = momentum_reading_noise(model, ContactDynamics(model), variances,
                                                model.spec.push_contact)
    elapsed = delay - bound.period * np.arange(round(delay / bound.period) + 1)
    elapsed = elapsed[elapsed > 1e-12]
    rng = np.random.default_rng(3)
    runs = 5000
    statistic = np.zeros(runs)
    for tau in elapsed:
        for signal, covariance in ((tau**2 / 2 * force, position), (tau * force, momentum)):
            reading = signal + rng.multivariate_normal(np.zeros(3), covariance, runs)
            statistic += reading @ np.linalg.pinv(covariance) @ signal
    snr = bound.snr(force, delay)
    statistic /= snr  # the filter's output in units of its noise
    assert np.mean(statistic) == pytest.approx(snr, abs=4 / math.sqrt(runs))
    assert np.std(statistic) == pytest.approx(1.0, rel=0.05)


def test_a_bound_needs_false_alarm_rates() -> None:
    """A false-alarm time that is no time, or a probability outside (0, 1), is refused."""
    case = CASES[0]
    for time, probability in ((0.0, 0.05), (60.0, 0.0), (60.0, 1.0), (math.nan, 0.05)):
        with pytest.raises(ConfigError, match='false_alarm'):
            DetectionBound(robot(case.name), settings(case), time, probability)
