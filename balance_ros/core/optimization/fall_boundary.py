"""
The fall boundary of a contact model: the largest head push recovered in each direction (Fig. 10).

For each push kind and each of ``count`` directions evenly around the circle, the largest head
push that each controller recovers from by the physical criterion (the contact benchmark's
:func:`push_limit`, from upright rest, on the simulation where feet lift and land), beside a
reference ``limit``:

- constant pushes: the static bound, the largest constant head push that some posture holds at
  rest with every effort and joint within its limits and every foot within the physical criterion
  (:class:`StaticProblem`, any efforts), null where the solution fails a check against the feet's
  friction (:func:`is_physical`);
- impulses: none (null).  No posture bounds an impulse, and a trajectory-optimisation bound of the
  3-D model is not computed.

A mirror-symmetric model (its model file's ``mirror``, the head on the mirror plane) is measured
on the directions 0 ≤ α ≤ π only; each α < 0 is the mirror image of −α, and its row says so
(``mirrored_from``).  The work is split into :class:`BoundaryJob` s that run anywhere
(:func:`run_boundary_job`, e.g. on Dask) and are put together by :func:`assemble_boundary`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
import functools
import math
from pathlib import Path
from typing import Any, Protocol

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.mirror import mirror_sources
from balance_ros.core.model.push import PushKind
from balance_ros.core.optimization.benchmark import UPPER
from balance_ros.core.optimization.contact_benchmark import (
    ContactBench, CONTROLLERS, load_contact_bench, push_limit, SUITE,
)
from balance_ros.core.optimization.reference_limit import (
    foot_margins, StaticBound, StaticProblem,
)
import numpy as np

CRITERION = 'physical'
"""The criterion of every boundary figure: no lift, no slip, centre of pressure on the sole."""
COUNT = 16
"""Directions around the circle (every π/8, the issue's grid)."""
RESOLUTION = {PushKind.IMPULSE: 0.25, PushKind.CONSTANT: 1.0}
"""Bisection resolution of the boundary (N·s, N): 16 directions × 2 kinds × 3 controllers."""
LIMIT = 'limit'
"""The reference column (the static bound for constant pushes)."""
COLUMNS = (*CONTROLLERS, SUITE)
"""The controller columns of a boundary, in the order they are reported."""
FRICTION_TOLERANCE = 1e-4
"""How far a static bound may exceed its feet's friction, or a foot the physical criterion (N or
N·m), in body weights."""
LIMIT_METHODS = {
    PushKind.CONSTANT: 'static bound: the largest constant head push some posture holds at rest, '
                       'efforts and joints within limits, every foot within the physical '
                       'criterion (reference_limit.StaticProblem, any efforts); null where the '
                       "solution fails a check against the feet's friction",
    PushKind.IMPULSE: None,
}
"""How each kind's ``limit`` is computed; None: not computed (see the module docstring)."""


class Ticks(Protocol):
    """Where a job reports its progress: ``(advance, label)``."""

    def put(self, tick: tuple[int, str | None]) -> None:
        """Advance the progress bar."""


@dataclass(frozen=True)
class BoundaryJob:
    """One figure of a boundary: a kind, a direction (rad) and a column (a controller or LIMIT)."""

    kind: PushKind
    direction: float
    column: str

    @property
    def label(self) -> str:
        """Return the job's name for a progress bar."""
        return f'{self.kind.value} {math.degrees(self.direction):+.1f}° {self.column}'


def boundary_directions(count: int = COUNT) -> tuple[float, ...]:
    """Return ``count`` directions (rad) evenly around the circle, −π < α ≤ π, ascending."""
    if count < 1:
        raise ConfigError(f'a fall boundary needs at least one direction, not {count}')
    return tuple(2.0 * math.pi * k / count for k in range(count // 2 - count + 1, count // 2 + 1))


def boundary_jobs(robot: ContactRobot, directions: Iterable[float], kinds: Iterable[PushKind],
                  columns: Iterable[str]) -> list[BoundaryJob]:
    """
    Return the jobs a boundary needs, the longest first (the suite's, then constant pushes').

    Mirrored directions (:func:`mirror_sources` at the head) get no jobs of their own.
    """
    columns, kinds, directions = list(columns), list(kinds), list(directions)
    unknown = set(columns) - {*COLUMNS, LIMIT}
    if unknown:
        raise ConfigError(f'unknown fall-boundary column(s) {sorted(unknown)}; '
                          f"known: {', '.join((*COLUMNS, LIMIT))}")
    mirrored = mirror_sources(robot, robot.head_height(), directions)
    order = {SUITE: 0, LIMIT: 2}
    jobs = [BoundaryJob(kind, direction, column) for column in columns for kind in kinds
            for direction in directions if direction not in mirrored
            and not (column == LIMIT and LIMIT_METHODS[kind] is None)]
    return sorted(jobs, key=lambda job: (order.get(job.column, 1), job.kind is PushKind.IMPULSE))


@functools.cache
def _bench(config_path: str, cop_margin: float | None | str, with_tables: bool) -> ContactBench:
    return load_contact_bench(config_path, cop_margin, with_tables)


def run_boundary_job(config_path: str, cop_margin: float | None | str, job: BoundaryJob,
                     ticks: Ticks) -> float | None:
    """
    Return one figure of a boundary (N·s or N; None: a static bound that failed its check).

    And tick once.

    The bench (and its tables, unless only ``lqr_upright`` and LIMIT run) is loaded once per
    process.
    """
    if job.column == LIMIT:
        value = _static_bound(_bench(str(config_path), cop_margin, False).problems.model,
                              job.direction)
    else:
        bench = _bench(str(config_path), cop_margin, job.column != 'lqr_upright')
        value = push_limit(bench, job.kind, job.direction, job.column, CRITERION,
                           RESOLUTION[job.kind])
    ticks.put((1, job.label))
    return value


def _static_bound(robot: ContactRobot, direction: float) -> float | None:
    """Return the static bound (N) in ``direction``, or None when it fails :func:`is_physical`."""
    bound = StaticProblem(robot).solve(direction, CRITERION, zero_torque=False)
    if not bound.feasible:
        return 0.0
    return bound.size if is_physical(robot, bound) else None


def is_physical(robot: ContactRobot, bound: StaticBound) -> bool:
    """
    Whether a static bound is one the feet can bear.

    The push is at most the feet's friction (Σ μ·f_z), the normal forces are at most the weight,
    and every foot meets the physical criterion.  Before :class:`StaticProblem` kept each foot
    within 90° of its anchor's orientation (the weld error allows a foot upside down on its
    anchor), IPOPT returned a 'feasible' point of the 3-D model that failed it: 9325 N at π/8,
    on normal forces summing to 7501 N, fifteen times the weight; with it, 490.2 N that passes.
    """
    normals = np.maximum(np.asarray(bound.wrenches, dtype=float)[:, 2], 0.0)
    friction = float(sum(c.spec.friction * n for c, n in zip(robot.contacts, normals)))
    tolerance = FRICTION_TOLERANCE * robot.weight
    return bool(bound.size <= friction + tolerance
                and normals.sum() <= robot.weight + tolerance
                and np.max(foot_margins(robot, bound.wrenches)) <= tolerance)


def assemble_boundary(robot: ContactRobot, directions: Iterable[float],
                      kinds: Iterable[PushKind], results: dict[BoundaryJob, float]
                      ) -> dict[str, Any]:
    """
    Return the boundary document from the jobs' results.

    ``{"fall_boundary_<kind>": [{"direction", <column>..., "limit", "mirrored_from"}], ...}``, a
    list over ``directions`` per kind; a column not run is null, as is LIMIT where none is
    computed; ``mirrored_from`` is the direction a row was measured at, or null.
    """
    directions, kinds = list(directions), list(kinds)
    mirrored = mirror_sources(robot, robot.head_height(), directions)
    document: dict[str, Any] = {
        'model': robot.name, 'criterion': CRITERION, 'height': robot.head_height(),
        'resolution': {kind.value: RESOLUTION[kind] for kind in kinds},
        'upper': {kind.value: UPPER[kind] for kind in kinds},
        'limit_method': {kind.value: LIMIT_METHODS[kind] for kind in kinds},
    }
    for kind in kinds:
        rows = []
        for direction in directions:
            source = mirrored.get(direction, direction)
            row: dict[str, Any] = {'direction': direction}
            for column in (*COLUMNS, LIMIT):
                row[column] = results.get(BoundaryJob(kind, source, column))
            row['mirrored_from'] = source if direction in mirrored else None
            rows.append(row)
        document[f'fall_boundary_{kind.value}'] = rows
    return document


def boundary_rows(document: dict[str, Any], kind: PushKind,
                  path: str | Path = '<document>') -> list[dict[str, Any]]:
    """
    Return a boundary document's rows of one kind, checked.

    ConfigError naming ``path`` when they are missing or malformed.
    """
    rows = document.get(f'fall_boundary_{kind.value}') if isinstance(document, dict) else None
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f'{path}: no fall_boundary_{kind.value} list (make one with: python '
                          f'benchmarks/recovery.py --model 3d --json)')
    for index, row in enumerate(rows):
        where = f'{path}: fall_boundary_{kind.value}[{index}]'
        if not isinstance(row, dict) or not _finite(row.get('direction')):
            raise ConfigError(f'{where}: needs a finite direction')
        for column in (*COLUMNS, LIMIT):
            value = row.get(column)
            if value is not None and not (_finite(value) and value >= 0.0):
                raise ConfigError(f'{where}.{column}: must be null or a size >= 0, not {value!r}')
    return rows


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(
        value)
