"""
Gain tables that hold the upright LQR at every push: a baseline scheduler input, not optimised.

Where no optimised tables exist yet for a model (``balance-optimize`` makes them), the suite can
still run on the upright LQR (:func:`constrained_lqr.lqr_gains` at :attr:`Statics.upright`): every
grid point carries the same K (nu × nx), x_d = 0 and u_d = the upright efforts, so the scheduler
hands the controller the fixed LQR whatever the push.  Directions span the circle (three of them:
any direction interpolates to the same gains) and sizes run from 0 to :data:`SIZE_SPAN`.  Only the
no-push entries are marked as recovering (the linearised upright loop is stable); every other
entry is marked unverified, and the tables' provenance says what they are.
"""

from __future__ import annotations

import math

from balance_ros.core.control.gain_table import GainTable, ModelSpecFile, TableEntry
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import PushKind
from balance_ros.core.optimization.constrained_lqr import linearize, lqr_gains, spectral_radius
from balance_ros.core.optimization.statics import Statics
import numpy as np

SIZE_SPAN = {PushKind.IMPULSE: 100.0, PushKind.CONSTANT: 500.0}
"""Largest push size (N·s, N) of the grid; larger pushes are clamped to it (the same gains
anyway)."""
DIRECTIONS = (-2.0 * math.pi / 3.0, 0.0, 2.0 * math.pi / 3.0)
"""Three directions around the circle, so that a lookup in any direction interpolates, never
clamps."""
PROVENANCE = 'upright LQR at every push (balance_ros.core.control.lqr_tables): not optimised'


def upright_lqr(robot: ContactRobot) -> tuple[np.ndarray, np.ndarray, bool]:
    """
    Return the upright LQR of a robot.

    K (nu × nx), the upright efforts u_d (nu,) and whether the linearised closed loop is stable (a
    few seconds for 7 joints).
    """
    statics = Statics(robot)
    upright = statics.upright
    gains = lqr_gains(statics.dynamics, upright, np.zeros(3), None)
    spec = robot.spec
    stable = spectral_radius(
        linearize(statics.dynamics, upright, np.zeros(3), None, spec.physics_dt, spec.substeps),
        gains) < 1.0
    return gains, upright.efforts, bool(stable)


def upright_lqr_tables(robot: ContactRobot) -> dict[PushKind, GainTable]:
    """
    Return the impulse and constant tables of the upright LQR.

    For a robot (a few seconds for 7 joints).
    """
    gains, efforts, stable = upright_lqr(robot)
    spec = robot.spec
    heights = np.array(sorted(set(robot.table_heights())))
    tables = {}
    for kind in PushKind:
        sizes = np.array([0.0, SIZE_SPAN[kind]])
        entries = tuple(
            TableEntry(
                size=float(size), height=float(height), direction=direction, gains=gains,
                desired=np.zeros(robot.nx), u_desired=efforts, cost=0.0, converged=False,
                recovered_paper=stable and size == 0.0, recovered_physical=stable and size == 0.0,
                note='upright LQR' if size == 0.0 else 'upright LQR, not verified at this push')
            for size in sizes for height in heights for direction in DIRECTIONS)
        tables[kind] = GainTable(
            kind=kind, model_name=robot.name, urdf=str(spec.urdf), urdf_sha256=robot.checksum,
            joints=robot.joint_names, states=robot.state_names, sizes=sizes, heights=heights,
            directions=np.array(DIRECTIONS), control_period=spec.control_period,
            state_weight=spec.state_weight, torque_weight=spec.effort_weight,
            provenance={'generator': PROVENANCE, 'spectral_radius_below_one': stable},
            entries=entries, model_spec=ModelSpecFile(str(spec.path), robot.spec_checksum))
    return tables
