"""
Reference limits: the largest push that ANY controller within the model's limits recovers from.

A controller's recovery limit means little without the limit of the robot itself.  Here the
question "is there some effort trajectory that recovers from this push?" is one nonlinear
programme (direct transcription, trapezoidal collocation, IPOPT), and the reference limit is
the largest push size for which it is feasible, found by bisection (docs/reference_limit.md).

The transcription (:class:`TrajectoryProblem`):

- nodes t_k = k·h, k = 0..N (N = horizon / h); decision variables per node: the full state
  q_k (nq,), v_k (nv,) and the efforts u_k (nu,) divided by the effort limits (piecewise
  linear between nodes); per evaluation point the accelerations a (nv,) and weld forces λ;
- dynamics: every foot welded to its upright ground placement, the dynamics of
  :meth:`ContactRolloutFactory.accelerations` (exact against Pinocchio's constrained dynamics,
  Baumgarte terms included) with efforts, springs, dampers and the push J_pᵀ f
  (:meth:`ContactRolloutFactory._generalized_force`), written as residuals
  (:class:`WeldedDynamics`), one SX ``Function`` mapped over the evaluation points;
- trapezoidal collocation q_{k+1} = q_k + h/2 (v_k + v_{k+1}), v_{k+1} = v_k + h/2 (a_k + a_{k+1});
  the push is a known force, constant over each interval (an impulse lasts 0.1 s, a whole
  number of intervals), so a node where the force jumps is evaluated once with each side's
  force, and both must meet the foot conditions;
- start at upright rest (:attr:`Statics.upright`), the push from t = 0; every node inside the
  joint limits and the effort limits; at the end at rest: v_N = 0 and a_N = 0 (a static
  posture; for an impulse the upright one, for a constant push an equilibrium with zero joint
  torques, u_N = u_d: the paper's "equilibrium position which leans into the push and has zero
  joint torques"; with any efforts the robot could fold until its head is near the ground, see
  :func:`static_bound`);
- ``physical``: at every evaluation point and foot, normal force ≥ 0, |f_t| ≤ μ f_z and the
  centre of pressure on the sole (linear in the wrench); ``paper_bound``: the same problem
  without the foot conditions (feet bolted, the ground may pull);
- objective: Σ h ((u − u_d)/u_max)², a small regulariser (and −size when maximising).
  A size is feasible when IPOPT returns a point that meets every constraint to
  FEASIBILITY_TOLERANCE: the point itself is the certificate.  An infeasible verdict is
  IPOPT's, a local one.

The search (:func:`largest_feasible`): NLPs with the size as a variable maximise it from
several starts (the NLP has local optima) and seed the bracket; fixed-size feasibility solves
then step and bisect, on multiples of the resolution, until v is feasible and v + resolution
is not.

The static bound (:func:`static_bound`) is one more NLP: the largest constant push for which
some posture at rest (a = 0, v = 0) within the joint limits has zero joint torques (efforts u_d),
with or without the foot conditions; it bounds the ``constant_*`` figures from above (their final
state is such a posture).  With any efforts within the effort limits instead, the lateral robot
holds μ·W (friction) by folding until its head is 0.3 m above the ground: reported as
``static_any_posture``, not a standing posture.

Generic over contact models: the feet, their weld rows and limits come from ``robot.contacts``;
the model must have nq = nv (one-degree-of-freedom joints, as :class:`SymbolicModel` requires).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
import json
import math
from pathlib import Path
import time
from typing import Any

from balance_ros.core.errors import ConfigError, EquilibriumError, ModelError
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import (
    direction_vector, force_profile, IMPULSE_DURATION, Push, PushKind,
)
from balance_ros.core.model.robot import PushPoint
from balance_ros.core.optimization.contact_benchmark import CASES
from balance_ros.core.optimization.contact_rollout import (
    ContactRolloutFactory, ContactRolloutSettings, weld_rows,
)
from balance_ros.core.optimization.statics import Statics
import casadi as ca
import numpy as np
import pinocchio as pin

CRITERIA = ('physical', 'paper_bound')
"""``physical``: feet flat, every physical-foot condition met; ``paper_bound``: feet bolted."""
RESOLUTION = {PushKind.IMPULSE: 0.1, PushKind.CONSTANT: 0.5}
"""Bisection resolution: N·s for impulses, N for constant pushes."""
FEASIBILITY_TOLERANCE = 1e-6
"""Largest constraint violation of a feasible point, in NLP units: m, rad, m/s, rad/s (state
defects), m/s² and rad/s² (weld rows), body weights (dynamics residuals and foot conditions)."""
FOOT_CHECKS = ('lift_off', 'slip', 'cop_x', 'cop_y')
"""Names of the physical-foot margins, in the order :func:`foot_margins` reports them."""
SEED_VIOLATION = 1e-3
"""A size-maximising solve that stopped (iteration limit) this close to feasible still seeds the
bracket."""


@dataclass(frozen=True)
class ReferenceSettings:
    """Transcription and solver settings: node spacing ``step`` and ``horizon`` (s)."""

    step: float = 0.05
    horizon: float = 3.0
    max_iterations: int = 1500
    regularisation: float = 1.0e-3
    """Weight of Σ h ((u − u_d)/u_max)² in the objective."""
    seed_step: float | None = None
    """Step of a cheap coarse search per case whose limiting trajectory, interpolated, is one more
    start of the size-maximising solves (the NLP has local optima); None: no coarse search."""

    @property
    def intervals(self) -> int:
        """Return the number of collocation intervals N."""
        return int(round(self.horizon / self.step))

    def validate(self) -> None:
        """Raise ConfigError unless the step divides the horizon and the impulse duration."""
        if not (self.step > 0 and self.horizon > 0):
            raise ConfigError(
                f'reference limit: step {self.step} s and horizon {self.horizon} s must be '
                'positive'
            )
        for step in (self.step,) if self.seed_step is None else (self.step, self.seed_step):
            for name, span in (('horizon', self.horizon), ('impulse duration', IMPULSE_DURATION)):
                units = span / step
                if step <= 0 or abs(units - round(units)) > 1e-9 or round(units) < 1:
                    raise ConfigError(
                        f'reference limit: step {step} s must divide the {name} ({span} s)')


@dataclass(frozen=True)
class Solve:
    """
    One solve: the push size, the verdict, and the trajectory found.

    ``q`` (nq × N+1), ``v`` (nv × N+1), ``u`` (nu × N+1, N·m or N) at the nodes ``time``
    (N+1,); ``wrenches`` (n_feet × 6 × n_eval, foot frames) at the evaluation points whose nodes
    are ``eval_nodes`` (n_eval,); ``margins`` (n_feet × 4) each foot's worst (lift-off, slip,
    CoP x, CoP y) excess over them (≤ 0 is fine; N, N·m); ``violation`` the largest constraint
    violation in NLP units (feasible: ≤ FEASIBILITY_TOLERANCE) of the solve's criterion.
    """

    size: float
    direction: float
    criterion: str
    feasible: bool
    status: str
    iterations: int
    seconds: float
    violation: float
    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    wrenches: np.ndarray
    eval_nodes: np.ndarray
    margins: np.ndarray
    x: np.ndarray = field(repr=False)


class WeldedDynamics:
    """
    The welded-feet dynamics as implicit residuals, cheap to differentiate twice.

    With every foot welded, the accelerations a (nv,) and the weld forces λ (n_λ,: each foot's
    wrench rows of :func:`weld_rows`, foot frame) solve the KKT system of
    :meth:`ContactRolloutFactory.accelerations`: M a − J_cᵀ λ = τ − b and J_c a = −K_p e − K_d J_c
    v − J̇_c v (the same Baumgarte terms).  As NLP constraints they are written as residuals,
    RNEA(q, v, a) + armature·a − τ(q, v, u, f) − J_cᵀ λ = 0 and J_c a − (−K_p e − K_d J_c v − J̇_c
    v) = 0, with (a, λ) decision variables: the same solution, without a symbolic KKT solve inside
    the NLP's second derivatives (measured on the lateral model: 1 777 instructions against 7 915,
    and a Hessian of the Lagrangian ≈ 100 times cheaper).  Tests check them against
    ``accelerations``.
    """

    def __init__(self, factory: ContactRolloutFactory, point: PushPoint) -> None:
        self.factory, self.robot, self.point = factory, factory.robot, point
        robot = self.robot
        self.rows = {c.name: np.asarray(r, dtype=int) for c, r in
                     ((c, weld_rows(robot)[c.name]) for c in robot.contacts)}
        self.n_lambda = int(sum(r.size for r in self.rows.values()))
        q, v, a = ca.SX.sym('q', robot.nv), ca.SX.sym('v', robot.nv), ca.SX.sym('a', robot.nv)
        lam, u, force = ca.SX.sym('lam',
                                  self.n_lambda), ca.SX.sym('u', robot.nu), ca.SX.sym('force', 3)
        tau = factory._generalized_force(q, v, u, force, point.joint_id, ca.SX(point.local_point))
        jacobian, wanted, _ = factory.welds(q, v)
        armature = ca.DM(np.array(robot.pin_model.armature, dtype=float))
        inverse = factory._sym.rnea(q, v, a, True)[0] + armature * a
        self.residual_scale = np.concatenate(
            [np.full(robot.nv, robot.weight),
             np.ones(self.n_lambda)])
        """Divisors of the residual rows in the NLP: body weight (forces), 1 (weld
        accelerations)."""
        self.residual = ca.Function(
            'welded_residual', [q, v, a, lam, u, force],
            [ca.vertcat(inverse - tau - jacobian.T @ lam, jacobian @ a - wanted)])
        """(q, v, a, λ, u, force) -> residual (nv + n_λ,): zero on the welded dynamics."""

    def wrenches(self, lam: np.ndarray) -> np.ndarray:
        """Each foot's wrench (n_feet × 6 × n, foot frame) from weld forces λ (n_λ × n)."""
        lam = np.asarray(lam, dtype=float).reshape(self.n_lambda, -1)
        out = np.zeros((len(self.robot.contacts), 6, lam.shape[1]))
        offset = 0
        for c, contact in enumerate(self.robot.contacts):
            rows = self.rows[contact.name]
            out[c, rows] = lam[offset: offset + rows.size]
            offset += rows.size
        return out

    def foot_rows(self, lam: ca.MX | ca.SX) -> ca.MX | ca.SX:
        """
        Return the physical-foot conditions, each ≥ 0 when met (per column of λ).

        Divided by body weight: per foot f_z, then μ f_z ∓ f_t for each tangential row it has, then
        the half-length and half-width times f_z ∓ the moments that tip the sole (rows the weld
        has).
        """
        conditions = []
        offset = 0
        for contact in self.robot.contacts:
            rows = self.rows[contact.name].tolist()
            spec = contact.spec
            if 2 not in rows:
                raise ModelError(
                    f'{self.robot.spec.path}: contact {contact.name!r} carries no normal force')

            def row(r: int) -> Any:
                return lam[offset + rows.index(r), :]

            fz = row(2)
            conditions.append(fz)
            tangential = [r for r in (0, 1) if r in rows]
            if len(tangential
                   ) == 2:  # the friction cone, smooth: μ² f_z² − f_x² − f_y² ≥ 0 with f_z ≥ 0
                conditions.append(spec.friction ** 2 * fz ** 2 - row(0) ** 2 - row(1) ** 2)
            for r in tangential if len(tangential) == 1 else ():
                conditions += [spec.friction * fz - row(r), spec.friction * fz + row(r)]
            for r, lever in ((4, spec.half_length), (3, spec.half_width)):
                if r in rows:
                    conditions += [lever * fz - row(r), lever * fz + row(r)]
            offset += len(rows)
        return ca.vertcat(*conditions) / self.robot.weight

    def accelerations(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                      force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Explicit (a (nv,), λ (n_λ,)) at a state, by ``ContactRolloutFactory.accelerations``."""
        function = self.factory.acceleration_function(self.point.joint_id)
        a, wrench = function(q, v, u, force, self.point.local_point)
        wrench = np.array(wrench)
        lam = np.concatenate(
            [wrench[self.rows[c.name], i] for i, c in enumerate(self.robot.contacts)])
        return np.array(a).ravel(), lam


class TrajectoryProblem:
    """
    The transcribed NLP of one push kind (impulse or constant): any direction, either criterion.

    Built once (one IPOPT solver, ≈ 0.2 s of construction per interval): the push direction and
    the maximisation weight are parameters, the size is a variable (fixed by its bounds in a
    feasibility solve), and the criterion only changes constraint bounds, so left, right, both
    criteria and the maximisation share the solver.
    """

    def __init__(self, robot: ContactRobot, kind: PushKind,
                 settings: ReferenceSettings = ReferenceSettings(),
                 factory: ContactRolloutFactory | None = None) -> None:
        settings.validate()
        if robot.nq != robot.nv:
            raise ModelError(
                f'{robot.spec.path}: the reference limit needs nq = nv (one-degree-of-freedom '
                'joints)'
            )
        self.robot, self.kind, self.settings = robot, kind, settings
        self.factory = factory or ContactRolloutFactory(robot, ContactRolloutSettings())
        self.upright = Statics(robot).upright
        self.point = robot.push_point(robot.head_height())
        self.welded = WeldedDynamics(self.factory, self.point)
        n, h = settings.intervals, settings.step
        self.n = n
        self.time = np.arange(n + 1) * h
        unit = Push(kind, 1.0 if kind is PushKind.CONSTANT else IMPULSE_DURATION,
                    robot.head_height(), 0.0)
        self.shape = force_profile([unit], h, n)[0]
        """Per interval (N,): the push force as a fraction of the force while it acts."""
        self.force_per_size = 1.0 / IMPULSE_DURATION if kind is PushKind.IMPULSE else 1.0
        """Force (N) while the push acts, per unit of size (N·s or N)."""
        self._build()

    # --- construction ----------------------------------------------------------------------------
    def _evaluations(self) -> tuple[list[tuple[int, float]], np.ndarray, np.ndarray]:
        """
        Return evaluation points (node, force fraction).

        And each interval's left and right point.
        """
        points: list[tuple[int, float]] = []
        index: dict[tuple[int, float], int] = {}

        def at(node: int, fraction: float) -> int:
            key = (node, float(fraction))
            if key not in index:
                index[key] = len(points)
                points.append(key)
            return index[key]

        left = np.array([at(j, self.shape[j]) for j in range(self.n)])
        right = np.array([at(j + 1, self.shape[j]) for j in range(self.n)])
        return points, left, right

    def _build(self) -> None:
        robot, st, n, h = self.robot, self.settings, self.n, self.settings.step
        nq, nv, nu, nl = robot.nq, robot.nv, robot.nu, self.welded.n_lambda
        points, left, right = self._evaluations()
        self.eval_nodes = np.array([p[0] for p in points])
        self.eval_fraction = np.array([p[1] for p in points])
        self._left, self._right = left, right
        m = len(points)
        limit, weight = robot.effort_limit, robot.weight
        Q, V, S = ca.MX.sym('Q', nq, n + 1), ca.MX.sym('V', nv, n + 1), ca.MX.sym('S', nu, n + 1)
        A, L, size = ca.MX.sym('A', nv, m), ca.MX.sym('L', nl, m), ca.MX.sym('size')
        direction, maximise = ca.MX.sym('direction', 3), ca.MX.sym('maximise')
        nodes = self.eval_nodes.tolist()
        U = ca.repmat(ca.DM(limit), 1, n + 1) * S
        force = (self.force_per_size * size * direction) @ ca.DM(self.eval_fraction).T
        residual = self.welded.residual.map(m)(Q[:, nodes], V[:, nodes], A, weight * L,
                                               U[:, nodes], force)
        defects_q = Q[:, 1:] - Q[:, :-1] - h / 2 * (V[:, 1:] + V[:, :-1])
        defects_v = V[:, 1:] - V[:, :-1] - h / 2 * (A[:, left.tolist()] + A[:, right.tolist()])
        terminal = A[:, int(right[-1])]
        scale = ca.DM(self.welded.residual_scale)
        equalities = ca.vertcat(ca.vec(defects_q), ca.vec(defects_v), ca.vec(residual / scale),
                                terminal)
        foot = ca.vec(self.welded.foot_rows(weight * L))
        self._n_eq, self._n_foot = equalities.shape[0], foot.shape[0]
        weights = np.full(n + 1, h)
        weights[[0, -1]] = h / 2
        du = S - ca.repmat(ca.DM(self.upright.efforts / limit), 1, n + 1)
        objective = st.regularisation * ca.sum2(
            ca.sum1(du**2) * ca.DM(weights).T) - maximise * size
        x = ca.vertcat(ca.vec(Q), ca.vec(V), ca.vec(S), ca.vec(A), ca.vec(L), size)
        self._sizes = (nq * (n + 1), nv * (n + 1), nu * (n + 1), nv * m, nl * m, 1)
        g = ca.vertcat(equalities, foot)
        p = ca.vertcat(direction, maximise)
        options = {
            'ipopt.print_level': 0, 'print_time': False, 'ipopt.sb': 'yes', 'expand': True,
            'ipopt.max_iter': st.max_iterations, 'ipopt.tol': 1e-8, 'ipopt.constr_viol_tol':
            FEASIBILITY_TOLERANCE / 10, 'ipopt.mu_strategy': 'adaptive', 'ipopt.acceptable_tol':
            1e-4, 'ipopt.acceptable_iter': 10, 'ipopt.acceptable_constr_viol_tol':
            FEASIBILITY_TOLERANCE / 10
        }
        self.solver = ca.nlpsol('reference', 'ipopt', {'x': x, 'p': p, 'f': objective, 'g': g},
                                options)
        self._constraints = ca.Function('constraints', [x, p], [g]).expand()
        self._bounds()

    def _split(self, x: np.ndarray) -> list[np.ndarray]:
        """Return x cut into (Q, V, S, A, L, size), each flat."""
        parts, offset = [], 0
        for size in self._sizes:
            parts.append(x[offset: offset + size])
            offset += size
        return parts

    def _bounds(self) -> None:
        robot, n = self.robot, self.n
        nq, nv = robot.nq, robot.nv
        start = self.upright.state
        lbq, ubq = np.full((nq, n + 1), -np.inf), np.full((nq, n + 1), np.inf)
        lbq[robot.q_index, :], ubq[
            robot.q_index, :] = robot.position_lower[:, None], robot.position_upper[:, None]
        lbq[:, 0] = ubq[:, 0] = start.q
        if self.kind is PushKind.IMPULSE:  # back upright at the end
            lbq[robot.q_index, -1] = ubq[robot.q_index, -1] = start.q[robot.q_index]
        lbv, ubv = np.full((nv, n + 1), -np.inf), np.full((nv, n + 1), np.inf)
        lbv[:, 0] = ubv[:, 0] = start.v
        lbv[:, -1] = ubv[:, -1] = 0.0
        lbs, ubs = -np.ones((robot.nu, n + 1)), np.ones((robot.nu, n + 1))
        # the paper's end: an equilibrium with zero joint torques (u_d)
        if self.kind is PushKind.CONSTANT:
            lbs[:, -1] = ubs[:, -1] = self.upright.efforts / robot.effort_limit
        free = np.full(self._sizes[3] + self._sizes[4], np.inf)
        self.lbx = np.concatenate([lbq.ravel('F'), lbv.ravel('F'), lbs.ravel('F'), -free, [0.0]])
        self.ubx = np.concatenate([ubq.ravel('F'), ubv.ravel('F'), ubs.ravel('F'), free, [np.inf]])

    def constraint_bounds(self, criterion: str) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg) of a criterion: the equalities, and the foot rows ≥ 0 only for 'physical'."""
        if criterion not in CRITERIA:
            raise ConfigError(f'criterion must be one of {CRITERIA}, not {criterion!r}')
        low = 0.0 if criterion == 'physical' else -np.inf
        return (np.concatenate([np.zeros(self._n_eq), np.full(self._n_foot, low)]),
                np.concatenate([np.zeros(self._n_eq), np.full(self._n_foot, np.inf)]))

    # --- guesses and solves ----------------------------------------------------------------------
    def rest_guess(self) -> np.ndarray:
        """
        Return a guess (n_x,): upright at rest, the upright efforts and weld forces throughout.

        Size 0.
        """
        robot, n, m = self.robot, self.n, len(self.eval_nodes)
        upright = self.upright
        lam = np.concatenate(
            [upright.wrenches[c.name][self.welded.rows[c.name]] for c in robot.contacts])
        return np.concatenate([
            np.tile(upright.state.q, n + 1),
            np.zeros(robot.nv * (n + 1)),
            np.tile(upright.efforts / robot.effort_limit, n + 1),
            np.zeros(robot.nv * m),
            np.tile(lam / robot.weight, m), [0.0]
        ])

    def posture_guess(self, bound: StaticBound, ramp: float = 1.0) -> np.ndarray:
        """
        Return a guess (n_x,): from upright.

        To a static posture (a :class:`StaticBound`'s q, u, wrenches) linearly over ``ramp``
        seconds, then held; velocities and accelerations zero, size 0.
        """
        robot, n = self.robot, self.n
        upright = self.upright
        weights = np.clip(self.time / ramp, 0.0, 1.0)[:, None]
        lam_up = np.concatenate(
            [upright.wrenches[c.name][self.welded.rows[c.name]] for c in robot.contacts])
        lam_end = np.concatenate(
            [bound.wrenches[i, self.welded.rows[c.name]] for i, c in enumerate(robot.contacts)])
        q = (1 - weights) * upright.state.q + weights * bound.q
        u = ((1 - weights) * upright.efforts + weights * bound.u) / robot.effort_limit
        lam = ((1 - weights) * lam_up + weights * lam_end)[self.eval_nodes] / robot.weight
        return np.concatenate([q.ravel(), np.zeros(robot.nv * (n + 1)), u.ravel(),
                               np.zeros(robot.nv * len(self.eval_nodes)), lam.ravel(), [0.0]])

    def interpolate(self, solve: Solve, source: TrajectoryProblem) -> np.ndarray:
        """
        Return a guess (n_x,) on this grid from a solve.

        Of ``source`` (another step or horizon, same kind): states and efforts linear in time (held
        after the source's horizon), accelerations and weld forces from the source's evaluation
        points of the same force fraction.
        """
        robot = self.robot
        q, v, s, a, lam, size = source._split(solve.x)
        times = source.time

        def along(values: np.ndarray, width: int, at: np.ndarray, known: np.ndarray) -> np.ndarray:
            table = values.reshape(-1, width)
            return np.column_stack([np.interp(at, known, table[:, i]) for i in range(width)])

        parts = [along(q, robot.nq, self.time, times), along(v, robot.nv, self.time, times),
                 along(s, robot.nu, self.time, times)]
        eval_times = self.time[self.eval_nodes]
        source_times = times[source.eval_nodes]
        for values, width in ((a, robot.nv), (lam, self.welded.n_lambda)):
            table = values.reshape(-1, width)
            out = np.zeros((len(self.eval_nodes), width))
            for fraction in np.unique(self.eval_fraction):
                mine = self.eval_fraction == fraction
                theirs = np.isclose(source.eval_fraction, fraction)
                if not np.any(theirs):
                    theirs = np.ones_like(theirs)
                order = np.argsort(source_times[theirs])
                known = source_times[theirs][order]
                out[mine] = np.column_stack([
                    np.interp(eval_times[mine], known, table[theirs][order][:, i])
                    for i in range(width)
                ])
            parts.append(out)
        return np.concatenate([p.ravel() for p in parts] + [size])

    def force(self, size: float, direction: float) -> np.ndarray:
        """World force, (3,) in N, while a head push of ``size`` in ``direction`` acts."""
        return direction_vector(direction) * self.force_per_size * size

    def solve(self, size: float, direction: float, criterion: str,
              guess: Solve | np.ndarray | None = None) -> Solve:
        """
        Whether some effort trajectory recovers from a head push of ``size`` (N·s or N).

        In ``direction`` (rad) by ``criterion``; warm-started from ``guess`` (default: upright
        rest).
        """
        return self._run(direction, criterion, guess, size, size, 0.0)

    def maximise(self, direction: float, criterion: str, guess: Solve | np.ndarray | None = None,
                 upper: float = math.inf) -> Solve:
        """
        Return the largest size (up to ``upper``) IPOPT finds feasible in ``direction``.

        By ``criterion``, the size a variable of the NLP; a local maximum.
        """
        return self._run(direction, criterion, guess, 0.0, upper, 1.0)

    def _run(self, direction: float, criterion: str, guess: Solve | np.ndarray | None, low: float,
             high: float, maximise: float) -> Solve:
        lbg, ubg = self.constraint_bounds(criterion)
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        lbx[-1], ubx[-1] = low, high
        if guess is None:
            x0 = self.rest_guess()
        else:
            x0 = (guess.x if isinstance(guess, Solve) else np.asarray(guess, dtype=float)).copy()
        x0[-1] = min(max(x0[-1], low), high)
        p = np.concatenate([direction_vector(direction), [maximise]])
        began = time.perf_counter()
        out = self.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        seconds = time.perf_counter() - began
        stats = self.solver.stats()
        x = np.array(out['x']).ravel()
        g = np.array(self._constraints(x, p)).ravel()
        violation = max(float(np.max(np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0))),
                        float(np.max(np.maximum(lbx - x, 0) + np.maximum(x - ubx, 0))))
        if not np.all(np.isfinite(x)) or not np.isfinite(violation):
            violation = math.inf
        return self._solution(x, direction, criterion, violation, str(stats['return_status']),
                              int(stats['iter_count']), seconds)

    def _solution(self, x: np.ndarray, direction: float, criterion: str, violation: float,
                  status: str, iterations: int, seconds: float) -> Solve:
        robot, n = self.robot, self.n
        q, v, s, _, lam, size = self._split(x)
        wrenches = self.welded.wrenches(lam.reshape(-1, self.welded.n_lambda).T * robot.weight)
        return Solve(float(size[0]), direction, criterion, violation <= FEASIBILITY_TOLERANCE,
                     status, iterations, seconds, violation, self.time,
                     q.reshape(n + 1, robot.nq).T,
                     v.reshape(n + 1, robot.nv).T,
                     s.reshape(n + 1, robot.nu).T * robot.effort_limit[:, None], wrenches,
                     self.eval_nodes, foot_margins(robot, wrenches), x)

    # --- checks ----------------------------------------------------------------------------------
    def accelerations(self, solve: Solve) -> np.ndarray:
        """Return the accelerations, (nv × n_eval), of a solve at its evaluation points."""
        return self._split(solve.x)[3].reshape(-1, self.robot.nv).T

    def forces(self, solve: Solve) -> np.ndarray:
        """Return the world push force (3 × n_eval, N) of a solve at its evaluation points."""
        return np.outer(self.force(solve.size, solve.direction), self.eval_fraction)

    def equality_residuals(self, solve: Solve) -> np.ndarray:
        """
        Return the equality residuals (collocation, dynamics, terminal) of a solve.

        In NLP units.
        """
        p = np.concatenate([direction_vector(solve.direction), [0.0]])
        return np.array(self._constraints(solve.x, p)).ravel()[: self._n_eq]


def foot_margins(robot: ContactRobot, wrenches: np.ndarray) -> np.ndarray:
    """
    Each foot's worst (lift-off, slip, CoP x, CoP y) excess (n_feet × 4; N, N·m) over wrenches.

    (n_feet × 6 × n, foot frames, about the sole centre); ≤ 0 meets the physical criterion.
    """
    wrenches = np.asarray(wrenches, dtype=float).reshape(len(robot.contacts), 6, -1)
    out = np.zeros((len(robot.contacts), len(FOOT_CHECKS)))
    for c, contact in enumerate(robot.contacts):
        w, spec = wrenches[c], contact.spec
        fz = w[2]
        out[c] = [
            np.max(-fz),
            np.max(np.hypot(w[0], w[1]) - spec.friction * fz),
            np.max(np.abs(w[4]) - spec.half_length * fz),
            np.max(np.abs(w[3]) - spec.half_width * fz)
        ]
    return out


# --- the static bound ---------------------------------------------------------------------------
@dataclass(frozen=True)
class StaticBound:
    """
    The largest constant head push (N) some posture holds at rest, and that posture.

    ``q`` (nq,), ``u`` (nu,), ``wrenches`` (n_feet × 6, foot frames); ``feasible`` False when no
    start converged to a point within FEASIBILITY_TOLERANCE (then size is 0).
    """

    size: float
    direction: float
    criterion: str
    q: np.ndarray
    u: np.ndarray
    wrenches: np.ndarray
    feasible: bool
    starts: int
    seconds: float


class StaticProblem:
    """
    max s over (q, u/u_max, λ/weight, s).

    The welded residuals at v = a = 0 under the head push s·d (which also puts every foot on its
    anchor), every foot within 90° of its anchor's orientation (the residuals allow a half turn),
    joint and effort limits, and for 'physical' the foot conditions. One solver for every
    direction and criterion.
    """

    def __init__(self, robot: ContactRobot, factory: ContactRolloutFactory | None = None) -> None:
        self.robot = robot
        factory = factory or ContactRolloutFactory(robot, ContactRolloutSettings())
        self.statics = Statics(robot)
        self.point = robot.push_point(robot.head_height())
        self.welded = WeldedDynamics(factory, self.point)
        nq, nu, nl, weight = robot.nq, robot.nu, self.welded.n_lambda, robot.weight
        q, s_u, lam, size = ca.SX.sym('q', nq), ca.SX.sym('u',
                                                          nu), ca.SX.sym('lam',
                                                                         nl), ca.SX.sym('size')
        direction = ca.SX.sym('direction', 3)
        zero = ca.SX.zeros(robot.nv)
        residual = self.welded.residual(q, zero, zero, weight * lam,
                                        ca.DM(robot.effort_limit) * s_u, size * direction)
        foot = self.welded.foot_rows(weight * lam)
        self._n_eq, self._n_foot = residual.shape[0], foot.shape[0]
        # every foot the right way up on its anchor (the weld error alone allows a half turn)
        self.alignment = ca.Function('foot_alignment', [q], [factory.foot_alignment(q)])
        g = ca.vertcat(residual / ca.DM(self.welded.residual_scale), self.alignment(q), foot)
        self._n_aligned = len(robot.contacts)
        self.solver = ca.nlpsol(
            'static_bound', 'ipopt',
            {'x': ca.vertcat(q, s_u, lam, size), 'p': direction, 'f': -size, 'g': g}, {
                'ipopt.print_level': 0, 'print_time': False, 'ipopt.sb': 'yes', 'ipopt.max_iter':
                3000, 'ipopt.tol': 1e-10, 'ipopt.constr_viol_tol': FEASIBILITY_TOLERANCE / 10
            })
        lbq, ubq = np.full(nq, -np.inf), np.full(nq, np.inf)
        lbq[robot.q_index], ubq[robot.q_index] = robot.position_lower, robot.position_upper
        self.lbx = np.concatenate([lbq, -np.ones(nu), np.full(nl, -np.inf), [0.0]])
        self.ubx = np.concatenate([ubq, np.ones(nu), np.full(nl, np.inf), [np.inf]])

    def guesses(
            self, direction: float,
            sizes: Iterable[float] = (0.0, 20.0, 40.0, 60.0, 80.0)) -> list[np.ndarray]:
        """
        Return the starts: the zero-torque leans under head pushes of these sizes (N).

        The leans are :meth:`Statics.lean`'s, where they exist within the joint limits.
        """
        robot, starts = self.robot, []
        for size in sizes:
            try:
                found = (self.statics.upright if size == 0 else
                         self.statics.lean(direction_vector(direction) * size, self.point))
            except EquilibriumError:
                continue
            lam = np.concatenate(
                [found.wrenches[c.name][self.welded.rows[c.name]] for c in robot.contacts])
            starts.append(
                np.concatenate([
                    found.state.q, found.efforts / robot.effort_limit, lam / robot.weight, [size]
                ]))
        return starts

    def solve(self, direction: float, criterion: str, zero_torque: bool = True) -> StaticBound:
        """
        Return the best feasible maximum over :meth:`guesses`; ``zero_torque``.

        The efforts are fixed at u_d (the paper's equilibrium, zero joint torques), else any within
        the effort limits.
        """
        if criterion not in CRITERIA:
            raise ConfigError(f'criterion must be one of {CRITERIA}, not {criterion!r}')
        robot = self.robot
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        if zero_torque:
            lbx[robot.nq: robot.nq + robot.nu] = ubx[robot.nq: robot.nq + robot.nu] = (
                self.statics.upright.efforts / robot.effort_limit)
        low = 0.0 if criterion == 'physical' else -np.inf
        lbg = np.concatenate([np.zeros(self._n_eq), np.zeros(self._n_aligned),
                              np.full(self._n_foot, low)])
        ubg = np.concatenate([np.zeros(self._n_eq), np.full(self._n_aligned + self._n_foot,
                                                            np.inf)])
        d = direction_vector(direction)
        began = time.perf_counter()
        best: np.ndarray | None = None
        starts = self.guesses(direction)
        for x0 in starts:
            x0 = np.clip(x0, lbx, ubx)
            out = self.solver(x0=x0, p=d, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            x, g = np.array(out['x']).ravel(), np.array(out['g']).ravel()
            violation = max(float(np.max(np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0))),
                            float(np.max(np.maximum(lbx - x, 0) + np.maximum(x - ubx, 0))))
            if np.isfinite(violation) and violation <= FEASIBILITY_TOLERANCE and (
                    best is None or x[-1] > best[-1]):
                best = x
        seconds = time.perf_counter() - began
        if best is None:
            upright = self.statics.upright
            return StaticBound(0.0, direction, criterion, upright.state.q, upright.efforts,
                               np.zeros((len(robot.contacts), 6)), False, len(starts), seconds)
        nq, nu = robot.nq, robot.nu
        lam = best[nq + nu: -1] * robot.weight
        return StaticBound(float(best[-1]), direction, criterion, best[:nq],
                           best[nq:nq + nu] * robot.effort_limit,
                           self.welded.wrenches(lam)[:, :, 0], True, len(starts), seconds)


def static_bound(robot: ContactRobot, direction: float, criterion: str, zero_torque: bool = True,
                 factory: ContactRolloutFactory | None = None) -> StaticBound:
    """
    Return the largest constant head push in ``direction`` that some posture holds.

    By ``criterion``, with zero joint torques (efforts u_d) or, without ``zero_torque``, any
    efforts.
    """
    return StaticProblem(robot, factory).solve(direction, criterion, zero_torque)


# --- the search ---------------------------------------------------------------------------------
@dataclass
class Search:
    """
    The largest feasible size of one case and criterion.

    ``size`` is feasible, ``size + resolution`` (``infeasible_above``) is not; ``direct`` the
    size-maximising solve that seeded the bracket (None when a hint did); every solve it took.
    """

    case: str
    criterion: str
    size: float
    infeasible_above: float
    direct: Solve | None
    best: Solve | None
    solves: list[Solve]

    @property
    def seconds(self) -> float:
        """Solver time of all its solves (s)."""
        return float(sum(s.seconds for s in self.solves))


def largest_feasible(problem: TrajectoryProblem, case: str, direction: float, criterion: str,
                     resolution: float, hint: float | None = None,
                     guesses: Iterable[Solve | np.ndarray | None] = (None, ),
                     progress: Callable[[Solve], None] = lambda solve: None) -> Search:
    """
    Return the largest feasible push size on multiples of ``resolution``, bisected.

    Seed: ``hint`` or, without one, the best :meth:`TrajectoryProblem.maximise` over ``guesses``
    (None: upright rest; used when within SEED_VIOLATION of feasible), rounded down to the
    resolution.  From the seed, steps doubling from one resolution go down while infeasible or
    up while feasible, until the bracket [feasible, infeasible] is found; it is then bisected.
    Size 0 (standing still) is feasible.

    One size's verdict: a fixed-size solve warm-started from the certified (feasible) solve of the
    nearest size (before there is one: the first guess that is not None); if that fails and a
    certified size lies above, a maximisation capped at the size from it (feasible when it reaches
    the cap); if that fails too, a fixed-size solve from upright rest.  Every feasible point,
    capped or not, joins the certificates.  Feasibility need not be monotonic in size: the result v
    is feasible and v + resolution is not (by IPOPT).
    """
    solves: list[Solve] = []
    certified: list[Solve] = []
    verdicts: dict[int, Solve | None] = {}
    guesses = list(guesses)
    fallback = next((g for g in guesses if g is not None), None)

    def size_of(k: int) -> float:
        return round(k * resolution, 9)

    def record(solve: Solve) -> Solve:
        solves.append(solve)
        progress(solve)
        if solve.feasible:
            certified.append(solve)
        return solve

    def reached(solve: Solve, size: float) -> bool:
        return solve.feasible and solve.size >= size * (1 - 1e-6) - 1e-9

    def feasible(k: int) -> bool:
        size = size_of(k)
        start = min(certified, key=lambda c: abs(c.size - size)) if certified else fallback
        solve = record(problem.solve(size, direction, criterion, start))
        above = [c for c in certified if c.size > size]
        if not solve.feasible and above:
            capped = record(
                problem.maximise(direction, criterion, min(above, key=lambda c: c.size),
                                 upper=size))
            solve = capped if reached(capped, size) else solve
        if not solve.feasible and start is not None:
            solve = record(problem.solve(size, direction, criterion, None))
        verdicts[k] = solve if solve.feasible else None
        return solve.feasible

    direct = None
    if hint is None:
        for guess in guesses:
            found = record(problem.maximise(direction, criterion, guess))
            if direct is None or (found.violation <= SEED_VIOLATION and
                                  (direct.violation > SEED_VIOLATION or found.size > direct.size)):
                direct = found
        hint = direct.size if direct is not None and direct.violation <= SEED_VIOLATION else 0.0
    success, failure = 0, None
    seed = int(math.floor(hint / resolution + 1e-6))
    if seed > 0:
        if feasible(seed):
            success = seed
        else:
            failure, step = seed, 1
            while success == 0 and failure - step > 0:
                if feasible(failure - step):
                    success = failure - step
                else:
                    failure, step = failure - step, 2 * step
    step = 1
    while failure is None:
        if feasible(success + step):
            success, step = success + step, 2 * step
            if size_of(success) > 1e5:
                raise ConfigError(
                    f'reference limit {case}/{criterion}: still feasible at {size_of(success)}')
        else:
            failure = success + step
    while failure - success > 1:
        middle = (success + failure) // 2
        if feasible(middle):
            success = middle
        else:
            failure = middle
    return Search(case, criterion, size_of(success), size_of(failure), direct,
                  verdicts.get(success), solves)


def binding_constraints(problem: TrajectoryProblem, solve: Solve,
                        tolerance: float = 1e-3) -> list[str]:
    """
    Return the limits a solve's trajectory reaches.

    Joint positions and efforts within ``tolerance`` of their range; a foot's lift-off when its
    normal force comes within ``tolerance`` body weights of zero, its other conditions where it
    carries more than that and their margin is that small.
    """
    robot = problem.robot
    touched = []
    joints = solve.q[robot.q_index]
    span = robot.position_upper - robot.position_lower
    for j, name in enumerate(robot.joint_names):
        if np.any(joints[j, 1:-1] >= robot.position_upper[j] - tolerance * span[j]):
            touched.append(f'{name} upper position')
        if np.any(joints[j, 1:-1] <= robot.position_lower[j] + tolerance * span[j]):
            touched.append(f'{name} lower position')
        if np.any(np.abs(solve.u[j]) >= robot.effort_limit[j] * (1 - tolerance)):
            touched.append(f'{name} effort')
    small = tolerance * robot.weight
    for c, contact in enumerate(robot.contacts):
        w = solve.wrenches[c]
        if np.min(w[2]) <= small:
            touched.append(f'{contact.name} lift_off')
        carrying = w[:, w[2] > small]
        if carrying.size:
            margins = foot_margins(robot, np.repeat(carrying[None], len(robot.contacts),
                                                    axis=0))[c]
            touched += [
                f'{contact.name} {check}' for check, m in zip(FOOT_CHECKS[1:], margins[1:])
                if m >= -small
            ]
    return touched


def head_height(robot: ContactRobot, q: np.ndarray, point: PushPoint) -> float:
    """Height (m) of the push point at configuration q (nq,)."""
    data = robot.pin_model.createData()
    pin.forwardKinematics(robot.pin_model, data, q)
    return float(data.oMi[point.joint_id].act(point.local_point)[2])


def push_point_heights(problem: TrajectoryProblem, solve: Solve) -> np.ndarray:
    """Height (m, N+1) of the push point (the head) at each node of a solve."""
    return np.array([
        head_height(problem.robot, solve.q[:, k], problem.point) for k in range(solve.q.shape[1])
    ])


# --- the whole table ----------------------------------------------------------------------------
class ReferenceLimits:
    """
    The NLPs of one robot and settings (built on first use).

    The searches over the cases and their results (``searches``: case → criterion →
    :class:`Search`).
    """

    def __init__(self, robot: ContactRobot,
                 settings: ReferenceSettings = ReferenceSettings()) -> None:
        self.robot, self.settings = robot, settings
        self.factory = ContactRolloutFactory(robot, ContactRolloutSettings())
        self._problems: dict[PushKind, TrajectoryProblem] = {}
        self._static: StaticProblem | None = None
        self._bounds: dict[tuple[str, str, bool], StaticBound] = {}
        self.searches: dict[str, dict[str, Search]] = {}
        seed = settings.seed_step
        self.seed = (ReferenceLimits(robot, replace(settings, step=seed, seed_step=None))
                     if seed is not None and seed > settings.step + 1e-12 else None)
        """The coarse searches that seed this one's (None without a coarser seed step)."""

    def problem(self, kind: PushKind) -> TrajectoryProblem:
        """Return the trajectory NLP of a push kind."""
        if kind not in self._problems:
            self._problems[kind] = TrajectoryProblem(self.robot, kind, self.settings, self.factory)
        return self._problems[kind]

    def static(self, case: str, criterion: str, zero_torque: bool = True) -> StaticBound:
        """
        Return the static bound of a case's direction by a criterion (cached).

        See :meth:`StaticProblem.solve`.
        """
        if case not in CASES:
            raise ConfigError(f'unknown reference-limit case {case!r}; known: {list(CASES)}')
        if (case, criterion, zero_torque) not in self._bounds:
            if self._static is None:
                self._static = StaticProblem(self.robot, self.factory)
            self._bounds[case, criterion,
                         zero_torque] = self._static.solve(CASES[case][1], criterion, zero_torque)
        return self._bounds[case, criterion, zero_torque]

    def case(
            self, case: str, criteria: Iterable[str] = CRITERIA,
            hints: dict[str, float] | None = None,
            guesses: dict[str, list[Solve | np.ndarray | None]] | None = None,
            progress: Callable[[str, Solve],
                               None] = lambda label, solve: None) -> dict[str, Search]:
        """
        Return the searches of one case by each criterion, kept in ``searches``.

        Without ``hints`` each is seeded by maximisations from upright rest, for a constant push
        from a ramp to the posture of its static bound, and from the limiting trajectory of the
        coarse search (:attr:`seed`) interpolated; ``guesses`` replace those starts.
        """
        if case not in CASES:
            raise ConfigError(f'unknown reference-limit case {case!r}; known: {list(CASES)}')
        kind, direction = CASES[case]
        problem = self.problem(kind)
        hints, guesses = hints or {}, guesses or {}
        out = self.searches.setdefault(case, {})
        for criterion in criteria:
            if criterion not in CRITERIA:
                raise ConfigError(f'criterion must be one of {CRITERIA}, not {criterion!r}')
            starts = guesses.get(criterion)
            if starts is None:
                starts = [None]
                if kind is PushKind.CONSTANT:
                    bound = self.static(case, criterion)
                    if bound.feasible:
                        starts.append(problem.posture_guess(bound))
                if self.seed is not None:
                    coarse = self.seed.case(
                        case, [criterion],
                        progress=lambda label, solve: progress(f'seed {label}', solve))[criterion]
                    if coarse.best is not None:
                        starts.append(problem.interpolate(coarse.best, self.seed.problem(kind)))
            out[criterion] = largest_feasible(
                problem, case, direction, criterion, RESOLUTION[kind], hints.get(criterion),
                starts, progress=lambda solve, label=f'{case} {criterion}': progress(label, solve))
        return out

    def run(
        self, cases: Iterable[str] = tuple(CASES),
        progress: Callable[[str, Solve | None],
                           None] = lambda label, solve: None) -> dict[str, Any]:
        """Return the figures of :func:`reference_limits`."""
        cases = list(cases)
        unknown = set(cases) - set(CASES)
        if unknown:
            raise ConfigError(
                f'unknown reference-limit case(s) {sorted(unknown)}; known: {list(CASES)}')
        result: dict[str, Any] = {'static_bound': {}, 'static_any_posture': {}}
        for case in cases:
            kind = CASES[case][0]
            if kind is PushKind.CONSTANT:
                for key, zero_torque in (('static_bound', True), ('static_any_posture', False)):
                    bounds = {}
                    for criterion in CRITERIA:
                        found = self.static(case, criterion, zero_torque)
                        bounds[criterion] = round(found.size, 3)
                        if not zero_torque:
                            bounds[f'{criterion}_head_height'] = round(
                                float(head_height(self.robot, found.q,
                                                  self.problem(kind).point)), 4)
                        progress(f'{case} {key} {criterion}', None)
                    result[key][case] = bounds
            result[case] = summarise(self.problem(kind), self.case(case, progress=progress))
            if self.seed is not None:
                result[case]['seed'] = {'step': self.seed.settings.step,
                                        **{c: s.size for c, s in self.seed.searches[case].items()}}
        return result


def reference_limits(
        robot: ContactRobot, settings: ReferenceSettings = ReferenceSettings(),
        cases: Iterable[str] = tuple(CASES),
        progress: Callable[[str, Solve | None],
                           None] = lambda label, solve: None) -> dict[str, Any]:
    """
    Return the reference limits as a dictionary.

    ``{case: {"physical": size, "paper_bound": size, ...},
    "static_bound": {case: {"physical": N, "paper_bound": N}}}``.

    Per case also: the size-maximising solves that seeded each bisection (``direct``), the
    smallest size found infeasible, solve counts, solver seconds, the limits the limiting
    trajectory reaches (``binding``) and how low the head went (``head_height``).
    """
    return ReferenceLimits(robot, settings).run(cases, progress)


def summarise(problem: TrajectoryProblem, searches: dict[str, Search]) -> dict[str, Any]:
    """Return a case's JSON entry from its searches."""
    entry: dict[str, Any] = {criterion: search.size for criterion, search in searches.items()}
    entry['infeasible_above'] = {c: s.infeasible_above for c, s in searches.items()}
    entry['direct'] = {
        c: (round(s.direct.size, 4) if s.direct is not None and s.direct.feasible else None)
        for c, s in searches.items()
    }
    entry['solves'] = {c: len(s.solves) for c, s in searches.items()}
    entry['solver_seconds'] = {c: round(s.seconds, 1) for c, s in searches.items()}
    entry['binding'] = {c: (binding_constraints(problem, s.best) if s.best is not None else [])
                        for c, s in searches.items()}
    entry['head_height'] = {}
    for criterion, search in searches.items():
        if search.best is not None:
            heights = push_point_heights(problem, search.best)
            entry['head_height'][criterion] = {'lowest': round(float(heights.min()), 4),
                                               'final': round(float(heights[-1]), 4)}
    return entry


# --- the refinement check, the shipped document --------------------------------------------------
def refinement_check(coarse: ReferenceLimits, settings: ReferenceSettings, result: dict[str, Any],
                     cases: Iterable[str], progress: Callable[[str, Solve | None],
                                                              None] = lambda label, solve: None,
                     prefix: str = 'check') -> dict[str, Any]:
    """
    Return the limits again with finer (or otherwise changed) ``settings``.

    And their change from ``result``: each search is seeded by one maximisation started from the
    coarse limiting trajectory interpolated onto the new grid, then bisected as usual.
    """
    limits = ReferenceLimits(coarse.robot, settings)
    out: dict[str, Any] = {'step': settings.step, 'horizon': settings.horizon, 'cases': {}}
    for case in cases:
        kind = CASES[case][0]
        problem, source = limits.problem(kind), coarse.problem(kind)
        guesses = {}
        for criterion, search in coarse.searches.get(case, {}).items():
            guesses[criterion] = [
                problem.interpolate(search.best, source) if search.best is not None else None
            ]
        searches = limits.case(case, guesses=guesses,
                               progress=lambda label, solve: progress(f'{prefix} {label}', solve))
        entry: dict[str, Any] = {c: s.size for c, s in searches.items()}
        entry['change'] = {c: round(s.size - result[case][c], 9) for c, s in searches.items()}
        entry['solves'] = {c: len(s.solves) for c, s in searches.items()}
        entry['solver_seconds'] = {c: round(s.seconds, 1) for c, s in searches.items()}
        out['cases'][case] = entry
    return _judge_check(out)


def _judge_check(check: dict[str, Any]) -> dict[str, Any]:
    """Return a check's ``max_change`` (per push kind) and ``within_resolution`` from its cases."""
    worst: dict[str, float] = {}
    within = True
    for case, entry in check['cases'].items():
        kind = CASES[case][0]
        for change in entry['change'].values():
            worst[kind.value] = max(worst.get(kind.value, 0.0), abs(change))
            within &= abs(change) <= RESOLUTION[kind] + 1e-9
    return {**check, 'max_change': worst, 'within_resolution': within}


def merge_runs(runs: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """
    One :meth:`ReferenceLimits.run` result.

    From runs over disjoint cases (in parallel workers).
    """
    merged: dict[str, Any] = {'static_bound': {}, 'static_any_posture': {}}
    for run in runs:
        for key, value in run.items():
            if key in ('static_bound', 'static_any_posture'):
                merged[key].update(value)
            else:
                merged[key] = value
    return merged


def merge_checks(checks: Iterable[dict[str, Any] | None]) -> dict[str, Any] | None:
    """One :func:`refinement_check` result from checks of disjoint cases with the same settings."""
    checks = [c for c in checks if c is not None]
    if not checks:
        return None
    cases = {case: entry for check in checks for case, entry in check['cases'].items()}
    return _judge_check(
        {'step': checks[0]['step'], 'horizon': checks[0]['horizon'], 'cases': cases})


DOCUMENT_FORMAT = 'balance_ros reference limits'
DOCUMENT_VERSION = 1
UNITS = {PushKind.IMPULSE: 'N·s', PushKind.CONSTANT: 'N'}
CRITERION_TEXT = {
    'physical':
    'largest push for which some effort trajectory within the effort limits keeps every joint '
    'inside its limits, both feet flat with normal force >= 0, |f_t| <= mu f_z and the centre of '
    'pressure on the sole at every evaluation point, and ends at rest (v = 0, a = 0; upright for '
    'an impulse, an equilibrium with zero joint torques (efforts u_d) for a constant push)',
    'paper_bound':
    'the same with the feet bolted (no foot conditions: the ground may pull): an upper bound of '
    'the paper criterion (joint limits throughout, at rest at the end) for motions that keep the '
    'feet in place',
}


def reference_document(robot: ContactRobot, settings: ReferenceSettings, result: dict[str, Any],
                       refinement: dict[str, Any] | None, seconds: float, command: str,
                       model_path: str, urdf_path: str,
                       horizon_check: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    Return the self-describing JSON document of a :func:`reference_limits` result.

    ``refinement`` and ``horizon_check`` are :func:`refinement_check` results with a finer step and
    a longer horizon.
    """
    limits: dict[str, Any] = {}
    for case, (kind, direction) in CASES.items():
        if case in result:
            limits[case] = {
                'kind': kind.value, 'direction': direction, 'units': UNITS[kind], **result[case]
            }
    symmetry: dict[str, Any] = {}
    within = True
    for kind in PushKind:
        left, right = f'{kind.value}_left', f'{kind.value}_right'
        if left in result and right in result:
            diffs = {c: round(abs(result[left][c] - result[right][c]), 9) for c in CRITERIA}
            if left in result['static_bound'] and right in result['static_bound']:
                diffs.update({
                    f'static_{c}':
                    round(abs(result['static_bound'][left][c] - result['static_bound'][right][c]),
                          6)
                    for c in CRITERIA
                })
            symmetry[kind.value] = diffs
            within &= all(d <= RESOLUTION[kind] + 1e-9 for d in diffs.values())
    symmetry['within_resolution'] = within
    solver_seconds = sum(sum(entry['solver_seconds'].values()) for entry in limits.values())
    for check in (refinement, horizon_check):
        if check is not None:
            solver_seconds += sum(
                sum(entry['solver_seconds'].values()) for entry in check['cases'].values())
    return {
        'format':
        DOCUMENT_FORMAT, 'version':
        DOCUMENT_VERSION, 'description':
        'Reference limits of the lateral model: the largest head push that ANY controller within '
        'the same limits recovers from (trajectory optimisation, no stepping), by criterion; '
        'report controller figures as a percentage of them (docs/reference_limit.md).', 'model': {
            'name': robot.name, 'file': model_path, 'sha256': robot.spec_checksum, 'urdf':
            urdf_path, 'urdf_sha256': robot.checksum
        }, 'push': {
            'frame':
            robot.spec.push_frame, 'height':
            round(robot.head_height(), 6), 'impulse_duration':
            IMPULSE_DURATION, 'starts':
            0.0, 'direction':
            'alpha: 0 forward, clockwise from above positive; -pi/2 pushes towards +y (left)'
        }, 'criteria':
        CRITERION_TEXT, 'method': {
            'transcription':
            'direct transcription, trapezoidal collocation of the full state (q, v) with '
            'efforts per node (piecewise linear) and accelerations and weld forces per '
            "evaluation point; both feet welded (ContactRolloutFactory.accelerations' dynamics, "
            'Baumgarte terms included, as implicit residuals); push force piecewise constant per '
            "interval, a node where it jumps evaluated with each side's force", 'step':
            settings.step, 'horizon':
            settings.horizon, 'nodes':
            settings.intervals + 1, 'start':
            'upright rest (Statics.upright), the push from t = 0', 'end':
            'v = 0 and a = 0 at the last node; joints upright for an impulse; for a constant push '
            "efforts u_d (an equilibrium with zero joint torques, as the paper's constant-push "
            'end)',
            'resolution': {k.value: RESOLUTION[k]
                           for k in PushKind}, 'units': {k.value: UNITS[k]
                                                         for k in PushKind},
            'feasibility_tolerance':
            FEASIBILITY_TOLERANCE, 'objective':
            f'{settings.regularisation:g} * sum h ((u - u_d)/u_max)^2 (a regulariser)', 'search':
            'size-maximising NLPs (the size a variable) started from upright rest, for a constant '
            'push from a ramp to its static-bound posture, and from the limiting trajectory of a '
            'coarse search (seed_step) seed the bracket; fixed-size feasibility solves '
            '(warm-started from the certified solve of the nearest size, then a maximisation '
            'capped at the size, then from upright rest) step and bisect on multiples of the '
            'resolution: the figure is feasible, figure + resolution is not (by IPOPT, a local '
            'solver)', 'seed_step':
            settings.seed_step, 'max_iterations':
            settings.max_iterations,
        }, 'solver':
        {'nlp': 'IPOPT (CasADi nlpsol, exact Hessian, MUMPS)', 'casadi': ca.__version__}, 'limits':
        limits, 'static_bound': {
            'description':
            'largest constant head push (N) for which an equilibrium with zero joint '
            "torques (efforts u_d, the paper's end posture of a constant push) lies "
            'within the joint limits: physical with every foot condition, paper_bound '
            'with the feet bolted; bounds constant_* from above', **result['static_bound']
        }, 'static_any_posture': {
            'description':
            'the same with any efforts within the effort limits: the robot '
            'folds until the push line nears the feet (head height at that '
            'posture given); not standing, so not used as the reference',
            **result['static_any_posture']
        }, 'symmetry':
        symmetry, 'refinement':
        refinement, 'horizon_check':
        horizon_check, 'not_done':
        'the tighter paper-criterion figure with a foot allowed to lift and land '
        '(double -> single -> double support) was not computed; see docs/reference_limit.md',
        'seconds':
        round(seconds, 1), 'solver_seconds':
        round(solver_seconds, 1), 'generated':
        time.strftime('%Y-%m-%dT%H:%M:%S%z'), 'command':
        command,
    }


def load_reference_limits(path: str | Path, robot: ContactRobot | None = None) -> dict[str, Any]:
    """
    Read and validate a reference-limits document.

    With ``robot``, its checksums must match the robot's model file and URDF (else the file is
    stale: regenerate it with its command).
    """
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f'{path}: cannot read reference limits: {exc}') from exc
    if not isinstance(document, dict) or document.get('format') != DOCUMENT_FORMAT:
        raise ConfigError(f'{path}: not a reference-limits document')
    if document.get('version') != DOCUMENT_VERSION:
        raise ConfigError(
            f"{path}: reference-limits version {document.get('version')!r}, expected "
            f'{DOCUMENT_VERSION}'
        )
    for key in ('model', 'method', 'limits', 'static_bound', 'command'):
        if key not in document:
            raise ConfigError(f'{path}: reference limits have no {key!r}')
    for case, entry in document['limits'].items():
        if case not in CASES:
            raise ConfigError(f'{path}: unknown case {case!r}')
        for criterion in CRITERIA:
            value = entry.get(criterion)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(
                    f'{path}: {case}.{criterion} must be a non-negative number, not {value!r}')
    if robot is not None:
        model = document['model']
        for key, actual, what in (('sha256', robot.spec_checksum, robot.spec.path),
                                  ('urdf_sha256', robot.checksum, robot.spec.urdf)):
            if model.get(key) != actual:
                raise ConfigError(
                    f'{path}: computed for another {what} ({key} {str(model.get(key))[:12]}…, '
                    f"now {actual[:12]}…); regenerate: {document['command']}")
    return document


def percent_of_reference(document: dict[str, Any], case: str, criterion: str,
                         size: float) -> float:
    """
    Return a controller's figure as a percentage of the reference limit of its case.

    A 'paper' figure is taken against 'paper_bound' (an upper bound, so the percentage is a lower
    bound).
    """
    reference = document['limits'][case]['paper_bound' if criterion in (
        'paper', 'paper_bound') else criterion]
    if reference <= 0:
        raise ConfigError(f'reference limit of {case}/{criterion} is {reference}: no percentage')
    return 100.0 * size / reference


def format_table(document: dict[str, Any]) -> str:
    """Return the figures as a plain-text table."""
    lines = [
        f"{'case':<16}{'physical':>12}{'paper_bound':>14}{'static phys.':>14}{'static bolted':>15}"
    ]
    for case, entry in document['limits'].items():
        static = document['static_bound'].get(case, {})
        unit = entry['units']
        cells = [f"{entry['physical']:g} {unit}", f"{entry['paper_bound']:g} {unit}"]
        cells += [f'{static[c]:.1f} N' if c in static else '-' for c in CRITERIA]
        lines.append(f'{case:<16}{cells[0]:>12}{cells[1]:>14}{cells[2]:>14}{cells[3]:>15}')
    return '\n'.join(lines)
