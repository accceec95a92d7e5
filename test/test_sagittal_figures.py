"""
Nothing regresses: the shipped sagittal tables still reach the README's recovery figures.

To within the benchmark's bisection step, after the contact-core redesign.
"""
from __future__ import annotations

from balance_ros.core.optimization.benchmark import case_limits, CASES, load_bench, RESOLUTION
from factory import REPO
import pytest

# README "Results": fixed upright LQR and scheduled tables, paper / physical foot
README_FIGURES = {
    'impulse_forward': {'lqr_upright': (10.2, 10.2), 'scheduled': (13.0, 12.8)},
    'impulse_backward': {'lqr_upright': (10.2, 10.2), 'scheduled': (11.9, 11.9)},
    'constant_forward': {'lqr_upright': (30.0, 30.0), 'scheduled': (49.5, 39.0)},
    'constant_backward': {'lqr_upright': (30.0, 30.0), 'scheduled': (35.0, 35.0)},
}


@pytest.fixture(scope='module')
def bench():
    return load_bench(REPO / 'config' / 'optimize_sagittal.yaml')


@pytest.mark.parametrize('case', list(README_FIGURES))
def test_sagittal_recovery_figures_hold(bench, case: str) -> None:
    step = RESOLUTION[CASES[case][0]]
    for controller, (paper, physical) in README_FIGURES[case].items():
        found = case_limits(bench, case, controller)
        assert found['paper'] == pytest.approx(paper, abs=step + 1e-9), (controller, found)
        assert found['physical'] == pytest.approx(physical, abs=step + 1e-9), (controller, found)
