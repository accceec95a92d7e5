"""
How soon a push can be seen in the estimator's readings at all: the matched-filter bound.

The push estimator detects a push from the linear momentum readings m·c(q) and p = m·v_com(q, v)
(``observer._LinearFilter``), one per sample (period T), with the covariances the joint readings'
noise gives them (``observer.momentum_reading_noise``, the position rows only where positions are
noisy, as in the filter).  The feet's measured force is a known input, so a push of force F (3,)
from its onset adds exactly F a(τ) to p and F b(τ) to m·c, τ s after it: a(τ) = min(τ, D) and
b(τ) = ∫₀^τ a for a push of duration D.

A detector told the push's onset and force, deciding from the samples up to a delay d whether it
is there, does best with the matched filter: its statistic is Gaussian, of unit variance and mean
SNR(d) = √(Σ_j b_j² FᵀR_c⁻¹F + a_j² FᵀR_p⁻¹F) over the samples j of (0, d].
:func:`earliest_detection` is the smallest d at which that mean reaches the threshold z(d) that
keeps the false alarms below ``false_alarm_probability`` over ``false_alarm_time`` s of standing
(one-sided, spread over the false_alarm_time / d disjoint windows): such a detector then sees the
push half the time.  A real detector knows neither the onset nor the force, so none on these
readings sees the push sooner with those error rates.  Other channels are outside the bound (the
feet's wrenches and the efforts through the constrained dynamics read the push without the
velocities' derivative, but under config/profiles/realistic.yaml the F/T noise reaches them
amplified to 7.9 N per sample for a sagittal head push).
"""

from __future__ import annotations

import math

from balance_ros.core.dynamics.contact import ContactDynamics
from balance_ros.core.errors import ConfigError
from balance_ros.core.estimation.observer import (
    EstimatorSettings, joint_noise, momentum_reading_noise,
)
from balance_ros.core.model.contact_robot import ContactRobot
import numpy as np
from scipy.stats import norm

FALSE_ALARM_TIME = 60.0
"""Standing time (s) over which the false alarms are counted: issue 9's undisturbed minute."""
FALSE_ALARM_PROBABILITY = 0.05
"""Chance of a false alarm over FALSE_ALARM_TIME that the bound's detector is allowed."""
RESOLUTION = 1e-6
"""The delay (s) is found to this resolution (bisection)."""


class DetectionBound:
    """The matched-filter bound of a model's push estimator (see the module docstring)."""

    def __init__(self, model: ContactRobot, settings: EstimatorSettings,
                 false_alarm_time: float = FALSE_ALARM_TIME,
                 false_alarm_probability: float = FALSE_ALARM_PROBABILITY) -> None:
        if not false_alarm_time > 0 or not 0 < false_alarm_probability < 1:
            raise ConfigError(
                f'a detection bound needs a positive false_alarm_time ({false_alarm_time} s) and '
                f'a false_alarm_probability between 0 and 1 ({false_alarm_probability})')
        variances = joint_noise(model, settings)
        position, momentum = momentum_reading_noise(model, ContactDynamics(model), variances,
                                                    model.spec.push_contact)
        self.period = settings.control_period
        self._information = tuple(
            np.linalg.pinv(covariance) if np.any(variance) else None
            for covariance, variance in ((position, variances[0]), (momentum, variances[1])))
        self._false_alarm_time = false_alarm_time
        self._false_alarm_probability = false_alarm_probability

    def snr(self, force: np.ndarray, delay: float, duration: float = math.inf) -> float:
        """Mean of the matched filter's statistic (σ) at ``delay`` s after a push's onset."""
        elapsed = delay - self.period * np.arange(math.floor(delay / self.period) + 1)
        elapsed = elapsed[elapsed > 0]
        rate = np.minimum(elapsed, duration)  # a(τ)
        integral = rate**2 / 2  # b(τ)
        if math.isfinite(duration):
            integral = integral + duration * np.maximum(elapsed - duration, 0.0)
        total = 0.0
        for signal, information in zip((integral, rate), self._information):
            if information is not None:
                total += float(np.sum(signal**2)) * float(force @ information @ force)
        return math.sqrt(total)

    def threshold(self, delay: float) -> float:
        """Statistic (σ) a detection at ``delay`` needs: the false alarms spread over windows."""
        windows = max(1.0, self._false_alarm_time / delay)
        return float(norm.isf(self._false_alarm_probability / windows))

    def earliest_detection(self, force: np.ndarray, duration: float = math.inf) -> float:
        """
        Smallest delay (s) after its onset at which a push of ``force`` (N, world; 3,) can be seen.

        Lasting ``duration`` s; 0 with exact readings, inf for a push the readings never reveal
        within ``false_alarm_time``.
        """
        force = np.asarray(force, dtype=float)
        if all(information is None for information in self._information):
            return 0.0 if np.any(force) else math.inf

        def seen(delay: float) -> bool:
            return self.snr(force, delay, duration) >= self.threshold(delay)

        early, late = 0.0, self._false_alarm_time
        if not seen(late):
            return math.inf
        while late - early > RESOLUTION:
            middle = 0.5 * (early + late)
            early, late = (early, middle) if seen(middle) else (middle, late)
        return late
