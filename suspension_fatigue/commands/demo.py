"""The main job on its defaults: two scenarios (what `make demo` runs).

1. **A case where fatigue matters** (``config/light_truck_battery_box.yaml``, docs/presets.md):
   a 15 kg battery box on a welded S355 tray (EN 1993-1-9 category 71) on four rubber mounts
   in a laden light truck, ISO 8608 class D at 60 km/h. The node graph runs live once (one
   process, recorded to ``DIR/bag_corner``) at the ``corner`` location and the recorded body
   motion is replayed offline at the same location, which must reproduce the live damage
   exactly.
2. **The thesis scenario** (the embedded defaults, ``config/thesis_vehicle.yaml``): the
   thesis' vehicle (Table 3-2) and thin steel plate on a class D road at 60 km/h, compared with
   its Table 5-2, with the stress ratios that explain each life ratio (``k = -1/b``).

For each scenario a study over the four thesis locations (corner, front, cg, center) runs
offline on ``--seeds`` road seeds of ``--duration`` s each (:mod:`suspension_fatigue.study`):
the life is Miner-aggregated over the seeds (total time over total damage) with a 90 %
interval (Student t on the per-seed log damage rates), beside S_eq, the largest corrected
amplitude, the margin, a short verdict and the validity flags; the WARN flags follow in words.
Writes ``DIR/life_table.md`` (the printed tables), ``DIR/demo.json`` (the study tables and the
live run's check), ``DIR/plots/`` (the live run's report and ``life_per_location.png``). The
output directory is written as DIR.partial-PID beside DIR and moved into place at the end; an
earlier demo's output is replaced, a directory holding anything else is refused (never
deleted).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

from msg_tools.errors import ParameterError

NAME = 'demo'
HELP = ('run a case where fatigue matters (battery box on a light truck), then the thesis '
        'scenario (what `make demo` runs)')
ORDER = 0

LOCATIONS = ('corner', 'front', 'cg', 'center')
#: The realistic preset (docs/presets.md), packaged beside the thesis defaults.
PRESET_FILE = 'light_truck_battery_box.yaml'


def preset_path() -> Path:
    """Path of the packaged preset ``light_truck_battery_box.yaml`` (``config/``)."""
    from suspension_fatigue.config import default_params_path
    return default_params_path().parent / PRESET_FILE


@dataclass(frozen=True)
class DemoScenario:
    """One scenario of the demo: a params file (None: the embedded thesis defaults)."""

    key: str
    title: str
    params_path: Optional[str]
    thesis: bool                     # compare with thesis Table 5-2


def scenarios(params_path: Optional[str] = None) -> List[DemoScenario]:
    """The demo's scenarios: the preset, then the thesis; or only ``params_path``."""
    if params_path:
        return [DemoScenario('params', f'the params file {params_path}', params_path, False)]
    return [DemoScenario('battery_box', 'a case where fatigue matters: a battery box on a '
                         'light truck (config/light_truck_battery_box.yaml, docs/presets.md)',
                         str(preset_path()), False),
            DemoScenario('thesis', 'the thesis scenario (embedded defaults, '
                         'config/thesis_vehicle.yaml; cf. thesis Table 5-2)', None, True)]


def add_arguments(parser):
    parser.add_argument('--out', metavar='DIR', default='demo_out',
                        help='output directory (default demo_out): new, empty, or the output '
                             'of an earlier demo (replaced); a directory holding anything '
                             'else is refused, never deleted')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated duration [s] of the live run and of each seed '
                             '(default 60)')
    parser.add_argument('--seeds', type=int, default=5,
                        help='road seeds per location for the life and its 90 %% interval '
                             '(default 5; at least 2 for an interval)')
    parser.add_argument('--workers', type=int, default=0,
                        help='local processes of the offline studies (default: one per core; '
                             '1 = in this process)')
    parser.add_argument('--params', metavar='P.yaml',
                        help='run only this params file (default: the battery-box preset, then '
                             'the thesis)')
    parser.add_argument('--domain-id', type=int, metavar='N', default=None,
                        help="DDS domain 0-232 to join on purpose, e.g. a live graph's "
                             "(default: ROS_DOMAIN_ID if set, else a private domain no one else "
                             "on this host uses)")
    parser.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')


# -- text -----------------------------------------------------------------------------------

def describe(params) -> str:
    """One line: road, vehicle, component, material of a scenario's parameters."""
    road, veh = params['road_profile'], params['vehicle_sim']
    mp, fp = params['mount_force'], params['fatigue']
    L, W = (float(v) for v in mp['component_footprint'])
    from suspension_sim.component import component_params_from_dict
    mass = component_params_from_dict(dict(mp), veh).mass
    return (f"ISO 8608 class {road['road_class']} road at {road['speed_kmh']:g} km/h "
            f"({road['two_track']} tracks), vehicle {veh['model']} of "
            f"{veh['body_mass']:g} kg sprung mass; a {mass:.3g} kg component on "
            f"a {L:g} x {W:g} x {mp['component_thickness'] * 1e3:g} mm plate on 4 mounts; "
            f"material {fp['material']}, mean stress {fp['mean_stress']}, S-N extension "
            f"{fp['sn_extension']}")


def short_verdict(row: Dict[str, Any], sn) -> str:
    """The verdict of an aggregated study row in a few words (the full one: ``verdict``)."""
    from fatigue_node.margins import decades_below_knee
    D, margin = row['damage'], row['margin']
    if math.isinf(D):
        return 'static failure'
    if sn.extension == 'endurance_limit' and margin > 1.0:
        return 'no damage: below the endurance limit'
    if D <= 0.0:
        return 'no damage (no cycles)'
    if sn.extension == 'none' and margin > 1.0:
        n = decades_below_knee(sn, row['max_amplitude_mpa'] * 1e6)
        return f'no damage in practice: Basquin {n:.0f} decades below the knee'
    if sn.extension == 'haibach' and margin > 1.0:
        return "finite; all cycles below the knee (Haibach)"
    return 'finite; largest cycles above the knee'


FLAG_NAMES = {'tyre_pull': 'tyre pull', 'quasi_static': 'quasi-static stress model',
              'mount_deflection': 'mount deflection', 'sn_extrapolation': 'S-N extrapolation'}
#: The flags' column heads in the life table.
FLAG_HEADS = {'tyre_pull': 'tyre pull (worst wheel, time)',
              'quasi_static': 'quasi-static (1st mode vs stress band)',
              'mount_deflection': 'mount deflection (peak)',
              'sn_extrapolation': 'S-N extrapolation'}


def _flag_cell(name: str, row: Dict[str, Any]) -> str:
    from suspension_fatigue.study import readable
    flag = (row.get('validity') or {}).get(name)
    if flag is None:
        return 'not checked'
    state = 'ok' if flag['ok'] else 'WARN'
    v = flag['value']
    if name == 'tyre_pull':
        return f'{readable(v * 100 if v is not None else None, 2)} % {state}'
    if name == 'quasi_static':
        f1, band = flag.get('natural_frequency_hz'), flag.get('stress_band_upper_hz')
        if band is None:
            return 'not run (no stress band)'
        if f1 is None:
            return state
        return f'{readable(f1)} Hz vs {readable(band)} Hz {state}'
    if name == 'mount_deflection':
        mm = readable(v * 1e3 if v is not None else None)
        if flag.get('threshold') is None:
            return f'{mm} mm (no allowable set)'
        return f'{mm} mm {state}'
    if name == 'sn_extrapolation':
        return state if flag['ok'] else 'WARN: below the knee'
    return f'{readable(v)} {state}'


def life_table(table: Sequence[Dict[str, Any]], sn,
               thesis_hours: Optional[Dict[str, float]] = None) -> List[str]:
    """Markdown lines: one row per location (life, interval, km, S_eq, S_max, margin,
    verdict, flags; with ``thesis_hours`` the thesis' Table 5-2 life too).
    """
    from suspension_fatigue.study import CI_LEVEL, format_ci, readable, readable_life
    rows = {r['placement']: r for r in table}
    heads = ['location', 'life [h]', f'{CI_LEVEL * 100:g} % interval [h]', 'life [km]',
             'S_eq [MPa]', 'largest amplitude [MPa]', 'margin', 'verdict']
    heads += [FLAG_HEADS[n] for n in FLAG_NAMES]
    if thesis_hours:
        heads.append('thesis Table 5-2 [h]')
    lines = ['| ' + ' | '.join(heads) + ' |', '|' + '---|' * len(heads)]
    for loc in LOCATIONS:
        if loc not in rows:
            continue
        r = rows[loc]
        cells = [loc, readable_life(r['life_hours']),
                 format_ci(r['life_hours_ci'],
                           'one seed' if r['seeds'] == 1 else r.get('ci_note', '')),
                 readable_life(r['life_km']), readable(r['equivalent_amplitude_mpa']),
                 readable(r['max_amplitude_mpa']), readable(r['margin']),
                 short_verdict(r, sn)]
        cells += [_flag_cell(n, r) for n in FLAG_NAMES]
        if thesis_hours:
            cells.append(readable(thesis_hours[loc]))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return lines


def warn_lines(table: Sequence[Dict[str, Any]]) -> List[str]:
    """The validity flags that WARN, in words: one line per flag, naming the locations it
    warns at, with the advice of the first of them (the others' values are in the table).
    """
    seen: Dict[str, List[tuple]] = {}
    rows = {r['placement']: r for r in table}
    present = [loc for loc in LOCATIONS if loc in rows]
    for loc in present:
        for name in FLAG_NAMES:
            flag = (rows[loc].get('validity') or {}).get(name)
            if flag is not None and not flag['ok']:
                seen.setdefault(name, []).append((loc, flag['advice']))
    out = []
    for name in FLAG_NAMES:
        if name not in seen:
            continue
        locs = [loc for loc, _ in seen[name]]
        first, advice = seen[name][0]
        where = 'every location' if locs == present else ', '.join(locs)
        same = all(a == advice for _, a in seen[name])
        out.append(f'WARN {FLAG_NAMES[name]} at {where}: '
                   f'{advice if same or len(locs) == 1 else f"({first}) {advice}"}')
    return out or ['no validity flag warns at any location']


def slope_at(sn, amplitude: float) -> float:
    """The S-N curve's exponent ``-d ln N / d ln S`` at ``amplitude`` [Pa]: ``k = -1/b`` on
    the Basquin branch, ``2k - 1`` below the knee under ``'haibach'``.
    """
    if sn.extension == 'haibach' and amplitude < sn.knee_amplitude:
        return 2.0 * sn.k - 1.0
    return sn.k


def ratio_rows(table: Sequence[Dict[str, Any]], sn,
               thesis_hours: Optional[Dict[str, float]] = None) -> List[Dict[str, Any]]:
    """Per location, against the corner: the life ratio, the S_eq ratio, the life ratio the
    S-N exponent predicts from it, ``(S_eq ratio)^(-k)``, and with ``thesis_hours`` the
    thesis' life ratio and the stress ratio it implies, ``(life ratio)^(-1/k)``.

    With equal record durations at every location (the demo's) the S_eq of each row has the
    same reference, so ``life ratio = (S_eq ratio)^(-k)`` holds exactly where every S_eq lies
    on one branch of the curve (exponent ``k``; ``2k - 1`` below the knee for Haibach).
    """
    rows = {r['placement']: r for r in table}
    ref = rows['corner']
    out = []
    for loc in LOCATIONS:
        if loc not in rows:
            continue
        r = rows[loc]
        s_ratio = r['equivalent_amplitude_mpa'] / ref['equivalent_amplitude_mpa']
        exps = {slope_at(sn, rows[x]['equivalent_amplitude_mpa'] * 1e6) for x in (loc,
                                                                                  'corner')}
        exponent = exps.pop() if len(exps) == 1 else None
        entry = {'location': loc, 'life_ratio': r['life_hours'] / ref['life_hours'],
                 'seq_ratio': s_ratio, 'exponent': exponent,
                 'predicted_life_ratio': None if exponent is None else s_ratio ** -exponent}
        if thesis_hours:
            t = thesis_hours[loc] / thesis_hours['corner']
            entry.update({'thesis_life_ratio': t, 'thesis_stress_ratio': t ** (-1.0 / sn.k)})
        out.append(entry)
    return out


def ratio_table(rows: Sequence[Dict[str, Any]], k: float, thesis: bool) -> List[str]:
    """Markdown lines of :func:`ratio_rows`."""
    from suspension_fatigue.study import readable
    heads = ['location', 'life / corner', 'S_eq / corner', '(S_eq / corner)^-m']
    if thesis:
        heads += ['thesis life / corner', f'stress / corner implied by the thesis '
                  f'((life ratio)^(-1/{k:.3g}))']
    lines = ['| ' + ' | '.join(heads) + ' |', '|' + '---|' * len(heads)]
    for e in rows:
        pred = 'n/a (S_eq on two branches)' if e['predicted_life_ratio'] is None else \
            f"{readable(e['predicted_life_ratio'])} (m = {e['exponent']:.3g})"
        cells = [e['location'], readable(e['life_ratio']), readable(e['seq_ratio']), pred]
        if thesis:
            cells += [readable(e['thesis_life_ratio']), readable(e['thesis_stress_ratio'])]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return lines


#: Thesis Table 5-3, mode at eigenvalue -4.6844 +- 9.3574i (bounce + pitch): vertical
#: displacement of the front-left corner and of the CG (the text: "the front side").
THESIS_TABLE_5_3_MODE2 = {'front': -0.0571, 'cg': -0.0335}


def thesis_explanation(rows: Sequence[Dict[str, Any]], k: float) -> List[str]:
    """The thesis comparison in words: what stress ratios the life spreads imply."""
    from suspension_fatigue.study import THESIS_TABLE_5_2_HOURS as T, readable
    by = {e['location']: e for e in rows}
    spread_t = T['center'] / T['corner']
    stress_t = spread_t ** (1.0 / k)
    mode = THESIS_TABLE_5_3_MODE2['cg'] / THESIS_TABLE_5_3_MODE2['front']
    mode_life = mode ** -k
    thesis_front_cg = T['cg'] / T['front']
    rest = max(T[x] for x in ('front', 'cg', 'center')) / \
        min(T[x] for x in ('front', 'cg', 'center'))
    lines = [f'Why the spreads differ: life goes with S_eq^-k, k = -1/b = {k:.3g} (AISI 1040, '
             'b = -0.07, thesis Table 5-1), so a small stress ratio is a large life ratio.',
             f"- Thesis Table 5-2: center / corner = {readable(spread_t)} in life, which needs "
             f"only {readable((stress_t - 1) * 100, 2)} % less stress at the center "
             f"({readable(spread_t)}^(1/{k:.3g}) = {readable(stress_t)}); front, cg and center "
             f"lie within {readable(rest)}x in life, i.e. within "
             f"{readable((rest ** (1.0 / k) - 1) * 100, 2)} % in stress.",
             f"- Thesis Table 5-3, its own bounce-pitch mode (eigenvalue -4.68 +- 9.36i): the CG "
             f"moves {abs(THESIS_TABLE_5_3_MODE2['cg']):g} against "
             f"{abs(THESIS_TABLE_5_3_MODE2['front']):g} at the front-left corner, a ratio "
             f"{readable(mode)}. Stresses in that proportion would give "
             f"(1/{readable(mode)})^{k:.3g} = {readable(mode_life)} in life between front and "
             f"cg, not the {readable(thesis_front_cg)} of Table 5-2: the thesis' mode shapes "
             'contradict its own life spread.']
    if 'cg' in by and by['cg']['predicted_life_ratio'] is not None:
        e = by['cg']
        lines.append(
            f"- This project: S_eq at cg / corner = {readable(e['seq_ratio'])}, and "
            f"{readable(e['seq_ratio'])}^-{k:.3g} = {readable(e['predicted_life_ratio'])}, "
            f"the life ratio {readable(e['life_ratio'])}: a {readable(1 / e['seq_ratio'])}x "
            'smaller stress in the middle of the body than at its corner, in line with the '
            "mode shapes' 0.59, is a "
            f"{readable(e['life_ratio'])}x longer life. The spreads differ because the "
            "thesis' lives imply nearly equal stresses at the four locations.")
    return lines


def interval_note(plan, seeds: int, duration: float, wall: float) -> str:
    """How the life and its interval were made (one line)."""
    from suspension_fatigue.study import CI_LEVEL, _t_quantile
    s0 = plan.scenarios[0].seed
    seeds_txt = f'road seeds {s0}..{s0 + seeds - 1}' if seeds > 1 else f'road seed {s0}'
    ci = (f'{CI_LEVEL * 100:g} % interval: Student t on the per-seed log damage rates '
          f'ln(D_i / T_i), t = {_t_quantile(seeds):.3g} ({seeds - 1} degrees of freedom), '
          'centred on the aggregated rate') if seeds > 1 else \
        'no interval with one seed (--seeds 2 or more)'
    return (f'Life over {seeds_txt}, {duration:g} s each, per location: Miner-aggregated, '
            f'total time / total damage; {ci} (docs/study.md). Offline study: '
            f'{plan.n_configurations} configurations in {wall:.1f} s.')


# -- plot -----------------------------------------------------------------------------------

def plot_life_per_location(results: Sequence[Dict[str, Any]], path: Path) -> Path:
    """One panel per scenario: life per location (log scale) with its interval as error
    bars; the thesis' Table 5-2 as markers on the thesis panel.
    """
    import numpy as np

    from suspension_fatigue.study import CI_LEVEL, THESIS_TABLE_5_2_HOURS, readable_life
    from suspension_fatigue.study_plots import _plt, life_error_bars
    plt = _plt()
    fig, axes = plt.subplots(1, len(results), figsize=(6.2 * len(results), 4.4), squeeze=False)
    for ax, res in zip(axes[0], results):
        rows = {r['placement']: r for r in res['table']}
        locs = [loc for loc in LOCATIONS if loc in rows]
        life, lo, hi = life_error_bars([rows[loc] for loc in locs])
        x = np.arange(len(locs))
        ax.errorbar(x, life, yerr=[lo, hi], fmt='o', ms=8, capsize=6, color='tab:blue',
                    label=f'this project: Miner over {res["seeds"]} seeds, '
                          f'{CI_LEVEL * 100:g} % interval')
        for xi, v in zip(x, life):
            ax.annotate(readable_life(float(v), 'h'), (xi, v), xytext=(9, -3),
                        textcoords='offset points', fontsize=8, color='tab:blue')
        if res['scenario'].thesis:
            thesis = [THESIS_TABLE_5_2_HOURS[loc] for loc in locs]
            ax.plot(x, thesis, 'rD', ms=7, label='thesis Table 5-2')
            for xi, v in zip(x, thesis):
                ax.annotate(readable_life(float(v), 'h'), (xi, v), xytext=(9, -3),
                            textcoords='offset points', fontsize=8, color='tab:red')
            ax.text(0.02, 0.5, 'both: pure Basquin extrapolation far below the knee,\n'
                    'read as no fatigue damage; only the ranking counts',
                    transform=ax.transAxes, fontsize=8, va='center')
        ax.set_xlim(-0.5, len(locs) - 0.2)
        ax.set_xticks(x)
        ax.set_xticklabels(locs)
        ax.set_yscale('log')
        road = res['params']['road_profile']
        ax.set(xlabel='mounting location', ylabel='fatigue life [h]',
               title=f"{res['short_title']}\nclass {road['road_class']} at "
                     f"{road['speed_kmh']:g} km/h, {res['duration']:g} s per seed")
        ax.legend(fontsize=8, loc='upper left')
        ax.margins(y=0.15)
        ax.grid(True, axis='y', which='major', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


SHORT_TITLES = {'battery_box': 'Battery box on a light truck (preset)',
                'thesis': 'Thesis scenario (steel plate, AISI 1040)',
                'params': 'Params file'}


# -- the command ----------------------------------------------------------------------------

def run(args) -> int:
    import sys

    from msg_tools.outdir import DEMO_OUTPUTS, OutputDir
    from msg_tools.progress import Progress
    from suspension_fatigue import study
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.nodes.graph import run_one_process
    from suspension_fatigue.replay import replay_bag
    from suspension_fatigue.report import write_report

    from .run import preflight, write_json

    if args.seeds < 1:
        raise ParameterError('--seeds', 'at least 1 road seed', args.seeds)
    if args.workers < 0:
        raise ParameterError('--workers', '0 (one per core) or more processes', args.workers)
    scens = scenarios(args.params)
    loaded = [load_pipeline_params(s.params_path, duration=args.duration) for s in scens]
    live_params = load_pipeline_params(scens[0].params_path, duration=args.duration,
                                       location='corner')
    if args.domain_id is not None:
        from msg_tools.domain import validate_domain_id
        validate_domain_id(args.domain_id)
    plans = [study.plan_study(p, LOCATIONS, seeds=args.seeds) for p in loaded]
    # Refused before anything is created; an earlier demo's output (only DEMO_OUTPUTS) is
    # replaced at the end, anything else is never touched.
    out = OutputDir(args.out, overwrite=True, outputs=DEMO_OUTPUTS)
    preflight(live_params)
    wall_start = time.monotonic()
    with out as staging:
        final = out.target
        print(f'demo: writing {staging} (moved to {final} at the end)', file=sys.stderr)
        bag = staging / 'bag_corner'
        bag.mkdir()
        (bag / 'params.yaml').write_text(live_params.to_params_yaml())  # before the 1st sample
        bar = Progress(args.duration, 'live graph', ' s', enabled=not args.no_progress)
        wall0 = time.monotonic()
        summary = run_one_process(live_params, bag, progress=bar.update,
                                  domain_id=args.domain_id)
        live_wall = time.monotonic() - wall0
        bar.close(f'{args.duration / live_wall:.0f}x real time')
        write_json(bag / 'summary.json', {'summary': summary,
                                          'parameters': live_params.as_tree(),
                                          'wall_time_s': live_wall})
        plots = write_report(bag, staging / 'plots', params=live_params, summary=summary)
        replayed = replay_bag(bag, live_params, start='body_motion').summary
        same = all(replayed['probes'][k]['damage'] == v['damage']
                   for k, v in summary['probes'].items())
        results = []
        for scen, params, plan in zip(scens, loaded, plans):
            sbar = Progress(len(plan.scenarios), f'{scen.key}: study of '
                            f'{plan.n_configurations} configurations', ' seeds',
                            enabled=not args.no_progress)
            w0 = time.monotonic()
            rows = study.run_study(plan, workers=args.workers, progress=sbar.update)
            wall = time.monotonic() - w0
            sbar.close(f'{wall:.1f} s')
            table = study.aggregate(rows, plan.tree['fatigue'])
            results.append({'scenario': scen, 'params': params, 'plan': plan, 'rows': rows,
                            'table': table, 'wall': wall, 'seeds': args.seeds,
                            'duration': args.duration, 'short_title': SHORT_TITLES[scen.key]})
        # the live run (seed of the params file, corner) is the study's first record there
        first = results[0]
        seed0 = [r for r in first['rows'] if r['placement'] == 'corner'][0]
        live_is_study_record = seed0['damage'] == summary['damage']
        text = _report_text(results, same, live_is_study_record, summary, live_wall)
        (staging / 'life_table.md').write_text(text.strip() + '\n')
        bar_png = plot_life_per_location(results, staging / 'plots' / 'life_per_location.png')
        write_json(staging / 'demo.json', {
            'scenarios': [{'key': r['scenario'].key, 'title': r['scenario'].title,
                           'params_file': r['scenario'].params_path or 'embedded defaults',
                           'seeds': r['seeds'], 'duration_s': r['duration'],
                           'wall_time_s': r['wall'], 'table': r['table'],
                           'ratios_to_corner': ratio_rows(
                               r['table'], study.sn_of(r['plan'].tree['fatigue'])[0],
                               study.THESIS_TABLE_5_2_HOURS if r['scenario'].thesis
                               else None)}
                          for r in results],
            'live_run': {'location': 'corner', 'scenario': scens[0].key,
                         'reproduced_by_offline_replay': same,
                         'equals_study_first_seed': live_is_study_record,
                         'summary_damage': summary['damage'], 'wall_time_s': live_wall}})
        out.commit()
    total = time.monotonic() - wall_start
    print(text)
    print(f'\nbag (rosbag2/MCAP): {final / "bag_corner"}')
    print(f'plots: {final / "plots"} ({", ".join(p.name for p in list(plots) + [bar_png])})')
    print(f'tables: {final / "life_table.md"}, {final / "demo.json"}')
    print(f'demo wall time {total:.1f} s')
    return 0


def _report_text(results, same: bool, live_is_study_record: bool, summary,
                 live_wall: float) -> str:
    from suspension_fatigue import study
    lines: List[str] = []
    for i, res in enumerate(results):
        scen, params, plan, table = res['scenario'], res['params'], res['plan'], res['table']
        sn = study.sn_of(plan.tree['fatigue'])[0]
        thesis = study.THESIS_TABLE_5_2_HOURS if scen.thesis else None
        lines += ['', f'== Scenario {i + 1} of {len(results)}: {scen.title}',
                  describe(params), '']
        lines += life_table(table, sn, thesis)
        lines += ['', interval_note(plan, res['seeds'], res['duration'], res['wall'])]
        ordering = study.thesis_ordering(table)
        if ordering:
            lines.append(study.ordering_line(ordering[0]).lstrip('- '))
        lines += [''] + warn_lines(table)
        ratios = ratio_rows(table, sn, thesis)
        lines += ['', 'Life and stress ratios against the corner'
                  + (' (this project beside the thesis):' if thesis else ':'), '']
        lines += ratio_table(ratios, sn.k, bool(thesis))
        lines += ['', 'm: the S-N exponent where the S_eq lie (k = -1/b on the Basquin line, '
                  "2k - 1 below the knee on Haibach's slope); equal record durations give every "
                  'S_eq the same reference, so life / corner = (S_eq / corner)^-m exactly.']
        if thesis:
            lines += [''] + thesis_explanation(ratios, sn.k)
        if i == 0:
            seed = params['road_profile']['seed']
            lines += ['', f"Live node graph (one process, recorded) at corner, road seed {seed} "
                      f"alone: {study.readable_life(summary['min_life_hours'], 'h')} over "
                      f"{summary['duration_s']:g} s ({live_wall:.1f} s wall); "
                      f"live run at corner reproduced exactly by offline replay: "
                      f"{'True' if same else 'False'}; equals the study's first-seed corner "
                      f"record: {'True' if live_is_study_record else 'False'}"]
    return '\n'.join(lines)
