r"""Choose continuous design parameters for the longest fatigue life (spectral search).

Varies parameters within bounds (--vary node.param=LO:HI for a scalar, --vary
node.param[i]=LO:HI for one element of an array parameter, repeatable: mount stiffness and
damping per axis, the component's position on the body (mount_force.location custom),
suspension springs and dampers, tyre stiffness) to maximise the component's life (or
minimise S_eq: --objective s_eq) on one scenario (the params' road class and speed) or a
duty cycle, subject to --constraint NAME<=VALUE (repeatable; names:
mount_deflection_3sigma_m, component_rms_acceleration_m_s2, suspension_travel_3sigma_m).
The search runs on the closed-form spectral evaluation (scipy differential evolution with a
fixed seed, then an SLSQP polish), keeping --constraint-margin (2 %) below each limit; the
baseline and the optimum are then confirmed in the
time domain over the same roads and seeds (--seeds), with 90 % intervals (docs/study.md).

Examples
--------
  suspension-fatigue optimize --vary 'mount_force.mount_stiffness[2]=5000:60000' \
      --vary 'mount_force.mount_damping[2]=5:200' \
      --constraint mount_deflection_3sigma_m<=0.002 --json
  suspension-fatigue optimize --params config/light_truck_battery_box.yaml \
      --vary vehicle_sim.damping[0]=1500:6000 --duty-cycle duty.yaml --plot opt_plots
"""
from __future__ import annotations

import json
import math

from msg_tools.errors import ParameterError
from msg_tools.outdir import PLOT_OUTPUTS, OutputDir

from .run import _json_default

NAME = 'optimize'
HELP = 'choose mount, placement and suspension parameters for the longest life (spectral)'
ORDER = 35


def add_arguments(parser):
    parser.add_argument('--params', metavar='P.yaml',
                        help='ROS 2 params file (default: the thesis scenario)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='node.param=value', help='override one parameter (repeatable)')
    parser.add_argument('--location', help='mounting location preset (default: the params)')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='record length [s] of the damage and of each time-domain seed')
    parser.add_argument('--vary', action='append', default=[], metavar='node.param=LO:HI',
                        help='a parameter and its bounds (repeatable); node.param[i]=LO:HI '
                             'for element i of an array parameter')
    parser.add_argument('--objective', choices=('life', 's_eq'), default='life',
                        help='maximise the life (default) or minimise S_eq')
    parser.add_argument('--constraint', action='append', default=[], metavar='NAME<=VALUE',
                        help='upper limit (repeatable): mount_deflection_3sigma_m [m], '
                             'component_rms_acceleration_m_s2 [m/s^2], '
                             'suspension_travel_3sigma_m [m]')
    parser.add_argument('--constraint-margin', type=float, default=0.02, metavar='FRACTION',
                        help='the search keeps each constrained quantity this fraction below '
                             'its limit (default 0.02), so that the time-domain estimates, '
                             'which scatter by about 1 %%, hold too')
    parser.add_argument('--duty-cycle', metavar='FILE.yaml',
                        help='YAML list of {road_class, speed_kmh, share} (as study takes it)')
    parser.add_argument('--coupled', action='store_true',
                        help='the coupled vehicle + component model')
    parser.add_argument('--seeds', type=int, default=3,
                        help='road seeds of the time-domain confirmation (default 3)')
    parser.add_argument('--no-time', action='store_true',
                        help='skip the time-domain confirmation')
    parser.add_argument('--seed', type=int, default=1,
                        help='seed of the differential evolution (default 1)')
    parser.add_argument('--popsize', type=int, default=12,
                        help='population per parameter of the differential evolution')
    parser.add_argument('--maxiter', type=int, default=60,
                        help='generations of the differential evolution at most')
    parser.add_argument('--workers', type=int, default=1,
                        help='local processes of the time-domain confirmation')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', metavar='DIR',
                        help='write objective_sweeps.png and convergence.png into DIR')
    parser.add_argument('--no-progress', action='store_true', help='no progress on stderr')


def run(args) -> int:
    from msg_tools.progress import Progress
    from suspension_fatigue import optimize as opt
    from suspension_fatigue import study
    from suspension_fatigue.config import load_pipeline_params

    params = load_pipeline_params(args.params, args.overrides, args.duration, args.location)
    if params['road_profile']['duration'] <= 0:
        raise ParameterError('road_profile.duration', 'a finite duration (> 0 s)',
                             params['road_profile']['duration'])
    if args.seeds < 1:
        raise ParameterError('--seeds', 'at least 1', args.seeds)
    for name in ('popsize', 'maxiter'):
        if getattr(args, name) < 1:
            raise ParameterError('--' + name, 'at least 1', getattr(args, name))
    tree = params.as_tree()
    variables = [opt.parse_vary(v, tree) for v in args.vary]
    constraints = [opt.parse_constraint(c) for c in args.constraint]
    duty = study.load_duty_cycle(args.duty_cycle) if args.duty_cycle else None
    problem = opt.Problem(params, variables, args.objective, constraints, duty, args.coupled,
                          margin=args.constraint_margin)
    plot_dir = OutputDir(args.plot, option='--plot', overwrite=True,
                         outputs=PLOT_OUTPUTS) if args.plot else None
    bars = {}

    def progress(stage, done, total, extra):
        if args.no_progress:
            return
        bar = bars.get(stage)
        if bar is None:
            for other in bars.values():
                other.close()
            bar = bars[stage] = Progress(total, f'optimize: {stage}',
                                         ' generations' if stage == 'search' else ' seeds')
        bar.update(done, extra)

    doc = opt.run_optimize(problem, seed=args.seed, popsize=args.popsize,
                           maxiter=args.maxiter, time_seeds=args.seeds, workers=args.workers,
                           confirm=not args.no_time, progress=progress)
    for bar in bars.values():
        bar.close()
    if plot_dir is not None:
        sweeps = opt.sweep_lines(problem, list(doc['best']['params'].values()))
        with plot_dir as out:
            paths = write_plots(doc, sweeps, out)
            final = plot_dir.commit()
        doc['plots'] = [str(final / p.name) for p in paths]
    if args.json:
        print(json.dumps(doc, default=_json_default))
    else:
        for line in text_lines(doc):
            print(line)
    return 0


def text_lines(doc):
    """The result as text: parameters, lives, S_eq and constraints, baseline and optimum."""
    from suspension_fatigue.study import format_ci, readable, readable_life
    lines = [f"objective: {doc['objective']} ({doc['objective_minimised']}); "
             f"{doc['evaluations']} spectral evaluations, "
             f"{doc['optimizer']['generations']} generations"
             f"{', polished' if doc['optimizer']['polished'] else ''}", '',
             '| | ' + ' | '.join(doc['baseline']['params']) +
             ' | life [h] spectral | S_eq [MPa] spectral | life [h] time | '
             'time 90 % interval [h] | S_eq [MPa] time |',
             '|' + '---|' * (6 + len(doc['baseline']['params']))]
    for which in ('baseline', 'best'):
        e = doc[which]
        t = e.get('time') or {}
        cells = [which] + [readable(v, 4) for v in e['params'].values()] + [
            readable_life(e['spectral']['life_hours']),
            readable(e['spectral']['equivalent_amplitude_mpa']),
            readable_life(t.get('life_hours')) if t else 'not run',
            format_ci(t.get('life_hours_ci'), t.get('ci_note', '')) if t else 'not run',
            readable(t.get('equivalent_amplitude_mpa')) if t else 'not run']
        lines.append('| ' + ' | '.join(cells) + ' |')
    lines.append('')
    for name, c in doc['constraints'].items():
        text = (f"constraint {name} <= {readable(c['limit'])} {c['unit']}: optimum "
                f"{readable(c['best_spectral'])} spectral "
                f"({'holds' if c['holds_spectral'] else 'VIOLATED'})")
        if 'best_time' in c:
            text += (f", {readable(c['best_time'])} time "
                     f"({'holds' if c['holds_time'] else 'VIOLATED'})")
        lines.append(text + f"; baseline {readable(c['baseline_spectral'])} spectral")
    gain = doc.get('time_life_gain')
    if gain is not None:
        lines.append(f"time-domain life gain optimum / baseline: {readable(gain)} "
                     f"(spectral: {readable(doc['spectral_life_gain'])})")
    for p in doc.get('plots', []):
        lines.append(f'  plot: {p}')
    return lines


def write_plots(doc, sweeps, out):
    """``objective_sweeps.png`` (the objective along each parameter through the optimum,
    infeasible points marked, the baseline's value marked) and ``convergence.png`` (the best
    feasible objective against the evaluations).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    life = doc['objective'] == 'life'

    def shown(f):
        if f is None or not math.isfinite(f):
            return np.nan
        return 1.0 / (3600.0 * 10.0 ** f) if life else 10.0 ** f
    label = 'life [h] (spectral)' if life else 'S_eq [MPa] (spectral)'
    n = len(sweeps)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 3.8), squeeze=False)
    for ax, (name, s) in zip(axes[0], sweeps.items()):
        x = np.array(s['x'])
        y = np.array([shown(f) for f in s['objective']])
        ok = np.array(s['feasible'])
        ax.plot(x, y, '-', color='0.6')
        ax.plot(x[ok], y[ok], 'o', ms=4, label='feasible')
        if (~ok).any():
            ax.plot(x[~ok], y[~ok], 'x', color='r', label='violates a constraint')
        ax.axvline(doc['best']['params'][name], color='g', ls='--', label='optimum')
        ax.axvline(doc['baseline']['params'][name], color='k', ls=':', label='baseline')
        ax.set_yscale('log')
        ax.set(xlabel=name, ylabel=label)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle('Objective along each parameter through the optimum')
    fig.tight_layout()
    p1 = out / 'objective_sweeps.png'
    fig.savefig(p1, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    conv = np.array([shown(f) for f in doc['convergence']])
    ax.plot(np.arange(1, conv.size + 1), conv)
    ax.set_yscale('log')
    ax.set(xlabel='spectral evaluation', ylabel='best feasible ' + label,
           title='Convergence of the search')
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    p2 = out / 'convergence.png'
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]
