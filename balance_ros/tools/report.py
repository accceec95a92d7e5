"""
balance-report: the paper's figures from the shipped gain tables.

Sagittal (default): as PNG, the constant-push gains against signed push size (paper Fig. 2), the
scheduled controller's responses to impulses and to constant pushes at the head (Figs. 3
and 4), and the fall boundary for constant head pushes forward and backward (the sagittal
counterpart of Fig. 10), by the scheduled controller and the upright LQR.

Lateral (``--model lateral``): the scheduled controller's left-leg joints and torso against time
for impulses (paper Fig. 7) and constant pushes (Fig. 8) at the head, at the paper's sizes where
the robot recovers from them and, where it does not, at sizes spread up to the largest it does.

3-D fall boundary (``--fall-boundary FILE``, instead of the figures above): paper Fig. 10 from
the JSON of ``python benchmarks/recovery.py --model 3d --json``, as fig10_fall_boundary.png: the
largest head push recovered in each direction (a top view, forward up, the robot's right to the
right), one curve per controller and the reference limit, constant pushes and impulses side by
side.

Mass-error sweep (``--mass-sweep``, sagittal, instead of the figures above): the largest head push
recovered (physical criterion) by the fixed upright LQR, the oracle scheduled and the node suite
in the suite's simulator against a signed error of every link's mass, as mass_sweep.png and the
data as mass_sweep.json.  Coarse bisection (0.5 N·s, 2.5 N), 30 limits of about 7 closed-loop runs
each, one after the other: measured 31 min on the shared 2-core machine at load 8 to 13; an idle
core should take about 6 min (1 to 3 s a run, estimated).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from balance_ros.core.control.contact_loop import judge_contact_run, run_contact_loop
from balance_ros.core.control.gain_table import GainTable
from balance_ros.core.dynamics.profile import find_profile, NOMINAL, RobotProfile
from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization import contact_benchmark
from balance_ros.core.optimization.benchmark import (
    Bench, case_limits, CASES, CLOSED_LOOP, CRITERIA, load_bench, mass_error_sweep, MASS_ERRORS,
    run_push, SETTLE_HORIZON, SWEEP_CASES,
)
from balance_ros.core.optimization.contact_benchmark import ContactBench, load_contact_bench
from balance_ros.core.optimization.evaluation import judge
from balance_ros.core.optimization.fall_boundary import boundary_rows, COLUMNS, LIMIT
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
import numpy as np
from tqdm import tqdm

IMPULSE_SIZES = (2.5, 5.0, 8.0, 10.0, 11.0)
"""Impulses (N·s) of paper Fig. 3."""
CONSTANT_SIZES = (10.0, 20.0, 30.0, 35.0, 40.0)
"""Constant pushes (N) of paper Fig. 4."""
LATERAL_PAPER_SIZES = {PushKind.IMPULSE: (15.0, 30.0, 45.0, 60.0, 75.0),
                       PushKind.CONSTANT: (15.0, 30.0, 45.0, 60.0, 75.0, 90.0)}
"""Head pushes (N·s, N) of paper Figs. 7 and 8 (lateral model)."""
LATERAL_JOINTS = ('left_ankle', 'left_knee', 'left_hip', 'waist')
"""What paper Figs. 7 and 8 show: the left leg's joints and the torso (the waist joint)."""
UNITS = {PushKind.IMPULSE: 'N·s', PushKind.CONSTANT: 'N'}
BOUNDARY_CONTROLLERS = {'scheduled': 'scheduled', 'lqr_upright': 'upright LQR'}
KIND_NAMES = {PushKind.IMPULSE: 'impulses', PushKind.CONSTANT: 'constant pushes'}
BOUNDARY_LABELS = {'lqr_upright': 'upright LQR', 'scheduled': 'scheduled (push known)',
                   'suite': 'node suite (push estimated)', LIMIT: 'limit'}
SWEEP_LABELS = {'lqr_upright': 'fixed upright LQR', 'scheduled': 'scheduled (true push)',
                'suite': 'node suite (estimated push)'}
DPI = 120


def _symbol(state: str) -> str:
    """Mathtext symbol of a state name such as 'ankle.position' or 'hip.velocity'."""
    joint, quantity = state.rsplit('.', 1)
    theta = r'\dot{\theta}' if quantity == 'velocity' else r'\theta'
    return rf'${theta}_\mathrm{{{joint}}}$'


def _save(figure: Figure, path: Path) -> Path:
    FigureCanvasAgg(figure)
    figure.savefig(path, dpi=DPI)
    return path


def _row_index(axis: np.ndarray, value: float, periodic: bool = False) -> int:
    distance = [
        abs(math.remainder(a - value, 2 * math.pi)) if periodic else abs(a - value) for a in axis
    ]
    return int(np.argmin(distance))


def gains_figure(table: GainTable, height: float) -> Figure:
    """
    Each gain against signed push size at ``height`` (backward negative); hollow.

    No recovery.
    """
    height_index = _row_index(table.heights, height)
    points = []
    for direction, sign in ((0.0, 1.0), (math.pi, -1.0)):
        direction_index = _row_index(table.directions, direction, periodic=True)
        for size_index, size in enumerate(table.sizes):
            if sign < 0 and size == 0:
                continue  # the no-push point is shown once, from the forward row
            entry = table.entry(size_index, height_index, direction_index)
            points.append((sign * size, entry.gains, entry.recovered_paper))
    points.sort(key=lambda p: p[0])
    signed = np.array([p[0] for p in points])
    gains = np.array([p[1] for p in points])
    recovered = np.array([p[2] for p in points])
    n_rows, n_cols = gains.shape[1:]
    figure = Figure(figsize=(4.0 * n_cols, 3.4 * n_rows), layout='constrained')
    axes = figure.subplots(n_rows, n_cols, sharex=True, squeeze=False)
    for row in range(n_rows):
        for col in range(n_cols):
            ax = axes[row, col]
            values = gains[:, row, col]
            ax.plot(signed[recovered], values[recovered], color='tab:blue', lw=1.0, alpha=0.6)
            ax.plot(signed[recovered], values[recovered], 'o', color='tab:blue', ms=5,
                    label='recovers')
            ax.plot(signed[~recovered], values[~recovered], 'o', mfc='none', color='tab:red', ms=5,
                    label='does not recover')
            ax.axhline(0.0, color='0.7', lw=0.6)
            ax.set_title(f'K{row * n_cols + col + 1}: {_symbol(table.states[col])} → '
                         rf'$\tau_\mathrm{{{table.joints[row]}}}$')
            per_second = '·s' if table.states[col].endswith('velocity') else ''
            ax.set_ylabel(f'gain (N·m{per_second}/rad)')
            if row == n_rows - 1:
                ax.set_xlabel(f'push at the head ({UNITS[table.kind]}), backward < 0 < forward')
            ax.grid(alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, [f'{label} (paper criterion)' for label in labels],
                  loc='outside lower center', ncols=2)
    figure.suptitle(
        f'Optimised gains for constant pushes at the head ({table.heights[height_index]:.2f} m)')
    return figure


def _inside_limits(model: RobotModel, positions: np.ndarray) -> int:
    """Return the number of leading samples with every joint inside its limits."""
    outside = np.any((positions <= model.position_lower[:, None]) |
                     (positions >= model.position_upper[:, None]), axis=0)
    return int(np.argmax(outside)) if np.any(outside) else outside.size


def trajectories_figure(bench: Bench, kind: PushKind, sizes: tuple[float, ...]) -> Figure:
    """
    Joint angles and torques of the scheduled controller for forward head pushes of ``sizes``.

    A push the robot does not recover from (paper criterion) is drawn until a joint leaves
    its limits (×).
    """
    model, factory = bench.factory.model, bench.factory
    n = model.nq
    figure = Figure(figsize=(5.0 * n, 7.0), layout='constrained')
    axes = figure.subplots(2, n, sharex=True, squeeze=False)
    for index, size in enumerate(sizes):
        colour = f'C{index}'
        push = Push(kind, size, bench.head, 0.0)
        trajectory = run_push(factory, bench.controllers['scheduled'], push)
        verdict = judge(model, trajectory)
        end = _inside_limits(model, trajectory.states[:n])
        held = min(end, trajectory.torques.shape[1])
        time = trajectory.time
        label = f'{size:g} {UNITS[kind]}'
        if not verdict.paper:
            label += (f' (leaves the joint limits at {time[end]:.2f} s)' if end < time.size
                      else ' (not at rest)')
        for joint in range(n):
            angle = axes[0, joint]
            angle.plot(time[:end + 1], trajectory.states[joint, :end + 1], color=colour,
                       label=label)
            torque = axes[1, joint]
            torque.step(time[:held], trajectory.torques[joint, :held], where='post', color=colour)
            if end < time.size:
                angle.plot(time[end], trajectory.states[joint, end], 'x', color=colour, ms=9,
                           mew=2)
    for joint, name in enumerate(model.joint_names):
        axes[0, joint].set_title(f'{name} angle')
        axes[0, joint].set_ylabel(rf'$\theta_\mathrm{{{name}}}$ (rad)')
        axes[1, joint].set_title(f'{name} torque')
        axes[1, joint].set_ylabel(rf'$\tau_\mathrm{{{name}}}$ (N·m)')
        axes[1, joint].set_xlabel('time since the push began (s)')
        for ax in axes[:, joint]:
            ax.axhline(0.0, color='0.7', lw=0.6)
            ax.grid(alpha=0.3)
    what = 'impulses' if kind is PushKind.IMPULSE else 'constant pushes'
    figure.legend(*axes[0, 0].get_legend_handles_labels(), title='push size',
                  loc='outside lower center', ncols=len(sizes))
    figure.suptitle(f'Scheduled controller: forward {what} at the head, from upright rest')
    return figure


def fall_boundary_figure(bench: Bench) -> Figure:
    """Largest recovered constant head push forward (right) and backward (left), as bars."""
    rows = [(c, k) for c in BOUNDARY_CONTROLLERS for k in CRITERIA]
    forward = {c: case_limits(bench, 'constant_forward', c) for c in BOUNDARY_CONTROLLERS}
    backward = {c: case_limits(bench, 'constant_backward', c) for c in BOUNDARY_CONTROLLERS}
    figure = Figure(figsize=(8.5, 4.2), layout='constrained')
    ax = figure.subplots()
    positions = np.arange(len(rows))[::-1]
    colours = {c: f'C{i}' for i, c in enumerate(BOUNDARY_CONTROLLERS)}
    for y, (controller, criterion) in zip(positions, rows):
        hatch = '//' if criterion == 'physical' else None
        for value in (forward[controller][criterion], -backward[controller][criterion]):
            ax.barh(y, value, color=colours[controller], hatch=hatch, edgecolor='white',
                    height=0.7)
            ax.text(value, y, f' {abs(value):.1f} N ', va='center',
                    ha='left' if value >= 0 else 'right')
    ax.set_yticks(positions, [f'{BOUNDARY_CONTROLLERS[c]}\n{k} criterion' for c, k in rows])
    ax.axvline(0.0, color='k', lw=0.8)
    limit = 1.3 * max(max(v.values()) for v in (*forward.values(), *backward.values()))
    ax.set_xlim(-limit, limit)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f'{abs(value):g}'))
    ax.set_xlabel('largest recovered constant push at the head (N): ← backward | forward →')
    ax.grid(axis='x', alpha=0.3)
    ax.set_title('Sagittal fall boundary for constant pushes at the head')
    return figure


def lateral_sizes(bench: ContactBench, kind: PushKind) -> tuple[tuple[float, ...], str]:
    """
    Return the paper's sizes the scheduled controller recovers from (paper criterion).

    Where fewer than three do, five sizes spread up to the largest recovered one. Also a note
    saying which of the paper's sizes do not recover.
    """
    direction = contact_benchmark.CASES[f'{kind.value}_left'][1]
    controller = bench.controllers['scheduled']
    paper = LATERAL_PAPER_SIZES[kind]
    recovered = [
        size for size in paper if contact_benchmark.recovers(
            bench, controller, Push(kind, size, bench.head, direction), 'paper')
    ]
    failed = [size for size in paper if size not in recovered]
    note = (f"paper sizes not recovered: {', '.join(f'{s:g}' for s in failed)} {UNITS[kind]}"
            if failed else 'every paper size recovers')
    if len(recovered) >= 3:
        return tuple(recovered), note
    top = contact_benchmark.case_limits(bench, f'{kind.value}_left', 'scheduled')['paper']
    return tuple(round(top * f, 1) for f in (0.2, 0.4, 0.6, 0.8, 1.0)), note


def lateral_trajectories_figure(bench: ContactBench, kind: PushKind, sizes: tuple[float, ...],
                                note: str) -> Figure:
    """
    Left-leg joints and the torso (waist) under the scheduled controller for leftward head pushes.

    Of ``sizes`` (paper Figs. 7 and 8); a push the robot does not recover from is dashed.
    """
    robot = bench.problems.model
    dynamics, upright = bench.problems.statics.dynamics, bench.problems.statics.upright.state
    direction = contact_benchmark.CASES[f'{kind.value}_left'][1]
    joints = [robot.joint_names.index(j) for j in LATERAL_JOINTS if j in robot.joint_names]
    figure = Figure(figsize=(4.5 * len(joints), 4.2), layout='constrained')
    axes = figure.subplots(1, len(joints), sharex=True, squeeze=False)[0]
    periods = int(round(SETTLE_HORIZON / robot.spec.control_period))
    for index, size in enumerate(sizes):
        push = Push(kind, size, bench.head, direction)
        gains, desired, effort = bench.controllers['scheduled'](push)
        run = run_contact_loop(dynamics, gains, desired, effort,
                               force_profile([push], robot.spec.control_period, periods),
                               robot.push_point(push.height), upright, bench.cop_margin,
                               bench.load_response)
        verdict = judge_contact_run(robot, run)
        lifts = sum(event.startswith('lift_off') for _, event in run.events)
        label = f'{size:g} {UNITS[kind]}' + ('' if verdict.paper else
                                             ' (falls)') + (f', {lifts} lift-off' if lifts else '')
        for ax, joint in zip(axes, joints):
            ax.plot(run.time, run.states[joint], color=f'C{index}',
                    ls='-' if verdict.paper else '--', label=label)
    for ax, joint in zip(axes, joints):
        name = robot.joint_names[joint]
        prismatic = name.endswith('knee')
        ax.set_title(name.replace('_', ' '))
        ax.set_ylabel(f"{'d' if prismatic else 'θ'} ({'m' if prismatic else 'rad'})")
        ax.set_xlabel('time since the push began (s)')
        ax.axhline(0.0, color='0.7', lw=0.6)
        ax.grid(alpha=0.3)
    what = 'impulses' if kind is PushKind.IMPULSE else 'constant pushes'
    figure.legend(*axes[0].get_legend_handles_labels(), title='push to the left at the head',
                  loc='outside lower center', ncols=len(sizes))
    figure.suptitle(f'Lateral model, scheduled controller: {what} at the head ({note})')
    return figure


def polar_boundary_figure(document: dict, path: str | Path = '<document>') -> Figure:
    """
    Paper Fig. 10: one polar panel per push kind of a fall-boundary document.

    Each controller's largest recovered head push against its direction, seen from above with
    forward up; the limit too where it fits the scale of the controllers (otherwise its range is
    named in the legend).
    """
    figure = Figure(figsize=(11.0, 5.6), layout='constrained')
    kinds = (PushKind.CONSTANT, PushKind.IMPULSE)
    axes = [figure.add_subplot(1, len(kinds), i + 1, projection='polar')
            for i in range(len(kinds))]
    for ax, kind in zip(axes, kinds):
        rows = sorted(boundary_rows(document, kind, path), key=lambda row: row['direction'])
        angles = np.array([row['direction'] for row in rows] + [rows[0]['direction']])
        drawn = [c for c in COLUMNS if any(row[c] is not None for row in rows)]
        scale = 1.2 * max((row[c] for c in drawn for row in rows if row[c] is not None),
                          default=1.0)
        for index, column in enumerate((*drawn, LIMIT)):
            values = [row[column] for row in rows]
            if any(v is None for v in values):
                if column == LIMIT:
                    continue
                raise ConfigError(f'{path}: fall_boundary_{kind.value} has {column} for some '
                                  f'directions only')
            label = BOUNDARY_LABELS[column]
            style = ({'color': 'k', 'ls': '--'} if column == LIMIT else
                     {'color': f'C{index}', 'marker': 'o', 'ms': 3})
            if column == LIMIT and max(values) > scale:
                span = (f'{max(values):.0f} {UNITS[kind]} in every direction'
                        if max(values) - min(values) < 0.5 else
                        f'{min(values):.0f}–{max(values):.0f} {UNITS[kind]}')
                ax.plot([], [], label=f'{label}: {span}, off this scale', **style)
                continue
            ax.plot(angles, values + values[:1], label=label, **style)
        ax.set_theta_zero_location('N')
        ax.set_theta_direction(-1)
        ax.set_rlim(0.0, scale)
        ax.set_xticks(np.radians(np.arange(0, 360, 45)),
                      ['forward', '', 'right', '', 'backward', '', 'left', ''])
        ax.set_title(f'{KIND_NAMES[kind]} at the head ({UNITS[kind]})')
        ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.08), fontsize='small')
    figure.suptitle(f"Fall boundary of the {document.get('model', '?')} model, "
                    f"{document.get('criterion', '?')} criterion (largest head push recovered)")
    return figure


def write_lateral_figures(bench: ContactBench, output_dir: Path) -> list[Path]:
    """
    Paper Figs.

    7 and 8 for the lateral model; returns the paths written.
    """
    output_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind, name in ((PushKind.IMPULSE, 'fig7_lateral_impulse_trajectories.png'),
                       (PushKind.CONSTANT, 'fig8_lateral_constant_trajectories.png')):
        sizes, note = lateral_sizes(bench, kind)
        paths.append(
            _save(lateral_trajectories_figure(bench, kind, sizes, note), output_dir / name))
    return paths


def mass_sweep_figure(sweep: dict) -> Figure:
    """
    One panel per case of :func:`benchmark.mass_error_sweep`'s result.

    Each controller's limit against the mass error (%).
    """
    cases = list(sweep['limits'])
    figure = Figure(figsize=(5.0 * len(cases), 4.2), layout='constrained')
    axes = figure.subplots(1, len(cases), squeeze=False)[0]
    errors = 100.0 * np.array(sweep['errors'])
    for ax, case in zip(axes, cases):
        kind = CASES[case][0]
        for index, (controller, limits) in enumerate(sweep['limits'][case].items()):
            ax.plot(errors, limits, 'o-', color=f'C{index}', label=SWEEP_LABELS[controller])
        ax.set_title(f"{case.replace('_', ' ')} at the head")
        ax.set_xlabel("error of every link's mass in the simulated robot (%)")
        ax.set_ylabel(f"largest recovered push ({UNITS[kind]}), {sweep['criterion']} criterion")
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    figure.legend(*axes[0].get_legend_handles_labels(), loc='outside lower center',
                  ncols=len(SWEEP_LABELS))
    resolution = ', '.join(f'{step:g} {UNITS[PushKind(kind)]}'
                           for kind, step in sweep['resolution'].items())
    figure.suptitle(
        f"Recovery against link-mass error (suite's simulator, {sweep['profile']} profile "
        f'otherwise; resolution {resolution})')
    return figure


def write_mass_sweep(bench: Bench, output_dir: Path, errors: tuple[float, ...],
                     base: RobotProfile) -> list[Path]:
    """
    Run the mass-error sweep on ``base`` (a progress bar on stderr).

    Write mass_sweep.png and .json.
    """
    output_dir.mkdir(parents=True, exist_ok=True)
    jobs = len(errors) * len(SWEEP_CASES) * len(CLOSED_LOOP)
    with tqdm(total=jobs, unit='job', desc='mass sweep', file=sys.stderr) as bar:
        sweep = mass_error_sweep(bench, errors, base=base, progress=bar.update)
    data = output_dir / 'mass_sweep.json'
    data.write_text(json.dumps(sweep, indent=1) + '\n')
    return [_save(mass_sweep_figure(sweep), output_dir / 'mass_sweep.png'), data]


def write_boundary_figure(path: Path, output_dir: Path) -> Path:
    """Draw fig10_fall_boundary.png from a fall-boundary JSON file; returns its path."""
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f'{path}: cannot read a fall-boundary document: {exc}') from exc
    output_dir.mkdir(parents=True, exist_ok=True)
    return _save(polar_boundary_figure(document, path), output_dir / 'fig10_fall_boundary.png')


def write_figures(bench: Bench, output_dir: Path) -> list[Path]:
    """Write every figure into ``output_dir``; returns the paths written."""
    output_dir.mkdir(parents=True, exist_ok=True)
    head = bench.head
    figures = {
        'fig2_constant_gains.png': gains_figure(bench.tables[PushKind.CONSTANT],
                                                head), 'fig3_impulse_trajectories.png':
        trajectories_figure(bench, PushKind.IMPULSE,
                            IMPULSE_SIZES), 'fig4_constant_trajectories.png':
        trajectories_figure(bench, PushKind.CONSTANT,
                            CONSTANT_SIZES), 'fall_boundary.png': fall_boundary_figure(bench),
    }
    return [_save(figure, output_dir / name) for name, figure in figures.items()]


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--model', choices=('sagittal', 'lateral'), default='sagittal',
                        help="which model's figures (default: %(default)s)")
    parser.add_argument(
        '--config', type=Path,
        help='optimisation config naming the model and the tables (default: '
        'config/optimize_<model>.yaml)'
    )
    parser.add_argument('--output-dir', type=Path, default=Path('out/figures'),
                        help='directory for the PNG files (default: %(default)s)')
    parser.add_argument(
        '--fall-boundary', type=Path, metavar='FILE',
        help="instead of the model's figures, paper Fig. 10 (fig10_fall_boundary.png) from the "
        'JSON of: python benchmarks/recovery.py --model 3d --json')
    parser.add_argument(
        '--mass-sweep', action='store_true',
        help="sagittal: instead of the paper's figures, the largest head push recovered (physical "
        'criterion, impulse and constant forward) by the fixed upright LQR, the oracle '
        "scheduled and the node suite in the suite's simulator against a signed error of "
        "every link's mass: mass_sweep.png and mass_sweep.json (coarse bisection, 0.5 N·s "
        'and 2.5 N; 31 min measured on a busy 2-core machine, about 6 min estimated on an idle '
        'core)'
    )
    parser.add_argument(
        '--mass-errors', type=float, nargs='+', metavar='PERCENT',
        default=[100.0 * e for e in MASS_ERRORS],
        help='--mass-sweep: the mass errors, in %% within ±10 (default: %(default)s)')
    parser.add_argument(
        '--profile', metavar='NAME|FILE',
        help='--mass-sweep: the robot profile the mass error is added to, a file or a name in '
        'config/profiles/ beside the config (default: the ideal robot)')
    args = parser.parse_args(argv)
    config = args.config or Path(f'config/optimize_{args.model}.yaml')
    try:
        if args.mass_sweep and args.model == 'lateral':
            raise ConfigError('--mass-sweep is for the sagittal model')
        if args.profile is not None and not args.mass_sweep:
            raise ConfigError('--profile is an option of --mass-sweep')
        if args.fall_boundary is not None:
            paths = [write_boundary_figure(args.fall_boundary, args.output_dir)]
        elif args.model == 'lateral':
            paths = write_lateral_figures(load_contact_bench(config), args.output_dir)
        elif args.mass_sweep:
            base = NOMINAL if args.profile is None else find_profile(args.profile, config.parent /
                                                                     'profiles')
            paths = write_mass_sweep(load_bench(config), args.output_dir,
                                     tuple(e / 100.0 for e in args.mass_errors), base)
        else:
            paths = write_figures(load_bench(config), args.output_dir)
    except BalanceError as exc:
        print(f'balance-report: {exc}', file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
