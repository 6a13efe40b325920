"""Generate a road profile under the four wheels and write it as CSV (ISO 8608 random road,
a deterministic validation input or a measured profile file), with an optional spectral
self-check (--json) and plot; or classify a measured profile (``road classify``).

Example: suspension-fatigue road --class C --speed-kmh 60 --duration 600 --dt 0.001 --seed 1
         --out road.csv --json --plot road.png
         suspension-fatigue road classify PROFILE.csv --plot psd.png --json

``road classify PROFILE.csv``: the ISO 8608 displacement PSD fit of each track (Gd(n0) at
n0 = 0.1 cycles/m, waviness w, class A-H, the fit band; Welch) and the IRI (ASTM E1926
reference quarter car, m/km) of a CSV with the header distance_m,left_m[,right_m]
(docs/road.md, "Measured profiles").

Parameters come from the road_profile schema: its defaults, then the road_profile section of
--params FILE (wheelbase and track width from the file's vehicle_sim corners unless the
road_profile section sets them), then the options below, then --set road_profile.key=value.
"""
from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

from msg_tools.errors import ParameterError

NAME = 'road'
HELP = ('write a road profile (four wheels, elevations and rates) to CSV; road classify: '
        'ISO 8608 class and IRI of a measured profile')
ORDER = 30

HEADER = 't,z_fl,z_fr,z_rl,z_rr,zd_fl,zd_fr,zd_rl,zd_rr'

# option dest -> schema key
_OPTIONS = {
    'road_class': 'road_class', 'gd_n0': 'gd_n0', 'waviness': 'waviness',
    'speed_kmh': 'speed_kmh', 'duration': 'duration', 'dt': 'dt', 'seed': 'seed',
    'two_track': 'two_track', 'input': 'input', 'amplitude': 'amplitude',
    'event_position': 'event_position', 'event_length': 'event_length',
    'wheelbase': 'wheelbase', 'track_width': 'track_width', 'n_min': 'n_min', 'n_max': 'n_max',
    'profile_file': 'profile_file',
}


def add_arguments(parser):
    from suspension_sim.road import INPUTS, ISO8608_CLASSES, TWO_TRACK_MODES
    parser.add_argument('--class', dest='road_class',
                        choices=list(ISO8608_CLASSES) + ['custom'],
                        help='ISO 8608 class (default D, the thesis rough road)')
    parser.add_argument('--gd-n0', type=float, help='Gd(n0) [m^3] with --class custom')
    parser.add_argument('--waviness', type=float, help='waviness w with --class custom')
    parser.add_argument('--n-min', type=float, help='lowest spatial frequency [cycles/m]')
    parser.add_argument('--n-max', type=float, help='highest spatial frequency [cycles/m]')
    parser.add_argument('--speed-kmh', type=float, help='constant speed [km/h] (default 60)')
    parser.add_argument('--speed-profile', metavar='T0,V0,T1,V1,...',
                        help='piecewise-linear speed: times [s] and speeds [km/h]')
    parser.add_argument('--duration', type=float, help='duration [s] (default 60, > 0)')
    parser.add_argument('--dt', type=float, help='sample time [s] (default 0.001)')
    parser.add_argument('--seed', type=int, help='random seed (default 1)')
    parser.add_argument('--two-track', choices=TWO_TRACK_MODES,
                        help='left/right tracks (default correlated)')
    parser.add_argument('--input', choices=INPUTS, help='road input (default random)')
    parser.add_argument('--amplitude', type=float, help='event height/depth [m]')
    parser.add_argument('--event-position', type=float, help='event start [m from start]')
    parser.add_argument('--event-length', type=float, help='event length [m]')
    parser.add_argument('--wheelbase', type=float, help='wheelbase [m]')
    parser.add_argument('--track-width', type=float, help='track width [m]')
    parser.add_argument('--params', metavar='FILE', help='ROS 2 params YAML (road_profile, '
                        'vehicle_sim sections)')
    parser.add_argument('--set', action='append', default=None, metavar='NODE.KEY=VALUE',
                        help='override one parameter (repeatable)')
    parser.add_argument('--out', default='road.csv', help='output CSV (default road.csv)')
    parser.add_argument('--plot', metavar='PNG', help='plot profile and PSD over the ISO lines')
    parser.add_argument('--json', action='store_true', help='print the self-check as JSON')
    parser.add_argument('--profile-file', help='measured profile CSV (with --input file)')
    actions = parser.add_subparsers(dest='road_action', metavar='ACTION')
    cls = actions.add_parser(
        'classify', help='ISO 8608 class and IRI of a measured profile CSV',
        description='ISO 8608 displacement PSD fit (Gd(n0), waviness, class, fit band) and '
                    'IRI (ASTM E1926, m/km) of each track of a measured profile CSV '
                    '(header distance_m,left_m[,right_m], m).')
    cls.add_argument('profile', metavar='PROFILE.csv', help='the profile CSV')
    cls.add_argument('--band', metavar='LO,HI', help='fit band [cycles/m] (default: the ISO '
                     '8608 band 0.011..2.83 where the profile resolves it)')
    cls.add_argument('--plot', metavar='PNG', help='the measured PSD over the class bands')
    cls.add_argument('--json', action='store_true', help='print the result as JSON')


def resolve_params(args) -> dict:
    """The validated road_profile parameters from defaults, file, options and --set."""
    from msg_tools.errors import ParameterError
    from msg_tools.params import apply_overrides, load_params_file, node_section
    from suspension_sim.road import ROAD_PROFILE_SCHEMA, road_geometry_from_vehicle

    tree = load_params_file(args.params) if args.params else {}
    values = node_section(tree, 'road_profile')
    vehicle = node_section(tree, 'vehicle_sim')
    if 'corner_x' in vehicle and 'corner_y' in vehicle:
        for key, value in road_geometry_from_vehicle(vehicle).items():
            values.setdefault(key, value)
    for dest, key in _OPTIONS.items():
        value = getattr(args, dest, None)
        if value is not None:
            values[key] = value
    if args.speed_profile is not None:
        try:
            values['speed_profile'] = [float(v) for v in args.speed_profile.split(',') if v]
        except ValueError:
            raise ParameterError('--speed-profile', 'comma-separated numbers t0,v0,t1,v1,...',
                                 args.speed_profile) from None
    overridden = apply_overrides({'road_profile': values}, args.set or [])
    for node in overridden:
        if node != 'road_profile':
            raise ParameterError('--set', 'road_profile.KEY=VALUE', node)
    params = ROAD_PROFILE_SCHEMA.validate(overridden['road_profile'])
    if not params['duration'] > 0:
        raise ParameterError('--duration', 'a finite duration > 0 s for a CSV file',
                             params['duration'])
    return params


def self_check(src, z: dict) -> dict:
    """PSD per octave band (Welch, in space) and rms against the ISO target (random input)."""
    import numpy as np
    from scipy import signal

    from suspension_sim.road import isotropic_coherence, octave_band_edges

    p = src.params
    out = {'input': p['input'], 'samples': int(len(z['z_fl'])), 'dt_s': src.dt,
           'excited_band_hz': list(src.excited_band_hz)}
    if p['input'] != 'random':
        out['peak_m'] = {k: float(np.abs(v).max()) for k, v in z.items()}
        return out
    out.update({'road_class': p['road_class'], 'gd_n0_m3': src.gd_n0,
                'waviness': src.waviness, 'band_cycles_per_m': [p['n_min'], p['n_max']],
                'two_track': p['two_track']})
    target_rms = math.sqrt(src.target_variance())
    out['rms'] = {'target_m': target_rms}
    for k, v in z.items():
        out['rms'][k + '_m'] = float(v.std())
        out['rms'][k + '_error_pct'] = 100.0 * (float(v.std()) / target_rms - 1.0)
    if not src.speed.is_constant:
        out['psd_check'] = 'skipped: constant speed only (time-to-space mapping)'
        return out
    v = float(src.speed.speeds[0])
    fs = 1.0 / src.dt
    nper = int(min(len(z['z_fl']), 2 ** round(math.log2(16.0 / (p['n_min'] * v) * fs))))
    bands = []
    edges = octave_band_edges(p['n_min'], p['n_max'])
    f, G = signal.welch(z['z_fl'], fs=fs, nperseg=nper, detrend=False)
    n, gd = f / v, G * v
    worst = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (n >= lo) & (n < hi)
        if not sel.any():
            bands.append({'n_lo': lo, 'n_hi': hi, 'error_db': None})
            continue
        target = src.target_psd(n[sel])
        err = 10.0 * math.log10(gd[sel].sum() / target.sum())
        worst = max(worst, abs(err))
        bands.append({'n_lo': float(lo), 'n_hi': float(hi), 'target_m3': float(target.mean()),
                      'measured_m3': float(gd[sel].mean()), 'error_db': err})
    out['octave_bands'] = bands
    out['max_abs_band_error_db'] = worst
    if p['two_track'] == 'correlated':
        f, C = signal.coherence(z['z_fl'], z['z_fr'], fs=fs, nperseg=min(1024, len(z['z_fl'])))
        nn = f / v
        sel = (nn >= p['n_min']) & (nn <= p['n_max'])
        model = isotropic_coherence(nn[sel], p['track_width'], src.waviness) ** 2
        out['coherence_max_abs_error'] = float(np.abs(C[sel] - model).max())
    return out


def plot(path: str, src, t, z: dict) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    from scipy import signal

    from suspension_sim.road import ISO8608_CLASSES, displacement_psd

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 8))
    show = t <= min(t[-1], 10.0)
    for k, v in z.items():
        ax1.plot(t[show], v[show] * 1e3, lw=0.8, label=k)
    ax1.set_xlabel('t [s]')
    ax1.set_ylabel('elevation [mm]')
    ax1.legend(loc='upper right')
    ax1.set_title(f'road profile: input {src.params["input"]}, class '
                  f'{src.params["road_class"]}, {src.params["two_track"]} tracks')
    p = src.params
    nn = np.geomspace(p['n_min'] / 2, p['n_max'] * 2, 200)
    for cls, g in ISO8608_CLASSES.items():
        ax2.loglog(nn, displacement_psd(nn, g), color='0.7', lw=0.7)
        ax2.text(nn[-1], displacement_psd(nn[-1], g), cls, fontsize=8)
    if src.speed.is_constant:
        v = float(src.speed.speeds[0])
        fs = 1.0 / src.dt
        nper = int(min(len(t), 2 ** round(math.log2(16.0 / (p['n_min'] * v) * fs))))
        f, G = signal.welch(z['z_fl'], fs=fs, nperseg=nper, detrend=False)
        sel = f > 0
        ax2.loglog(f[sel] / v, G[sel] * v, lw=0.8, label='z_fl (Welch)')
        ax2.loglog(nn, src.target_psd(nn), 'k--', lw=1, label='target')
        ax2.axvspan(p['n_min'], p['n_max'], color='C2', alpha=0.07, label='synthesised band')
    ax2.set_ylim(displacement_psd(nn[-1], ISO8608_CLASSES['A']) / 10,
                 displacement_psd(nn[0], ISO8608_CLASSES['H']) * 10)
    ax2.set_xlabel('spatial frequency n [cycles/m]')
    ax2.set_ylabel('Gd(n) [m^3]')
    ax2.legend(loc='lower left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def output_file(option: str, path) -> Path:
    """``path`` as a file to write: not a directory, in an existing directory; else a
    ParameterError naming ``option`` (checked before any work is done).
    """
    p = Path(path)
    if p.is_dir():
        raise ParameterError(option, 'a file path, not a directory', str(p))
    if not (p.parent if str(p.parent) else Path('.')).is_dir():
        raise ParameterError(option, 'a file path in an existing directory', str(p))
    return p


def classify_plot(path: str, result: dict) -> None:
    """The measured PSD of each track over the ISO 8608 class bands, the fit and its band."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from suspension_sim.road import ISO8608_CLASSES, displacement_psd

    fig, ax = plt.subplots(figsize=(8, 5.5))
    first = next(iter(result['tracks'].values()))['psd']['n']
    nn = np.geomspace(max(first[1], 1e-3), first[-1], 200)
    names = list(ISO8608_CLASSES)
    for i, (name, g) in enumerate(ISO8608_CLASSES.items()):
        ax.fill_between(nn, displacement_psd(nn, g / 2), displacement_psd(nn, g * 2),
                        color='0.55' if i % 2 else '0.8', alpha=0.35, lw=0)
        ax.text(nn[-1] * 1.05, displacement_psd(nn[-1], g), names[i], fontsize=9, va='center')
    lo, hi = result['fit_band_cycles_per_m']
    ax.axvspan(lo, hi, color='C2', alpha=0.07, label=f'fit band {lo:.3g}..{hi:.3g} cycles/m')
    for j, (track, r) in enumerate(result['tracks'].items()):
        n, G = r['psd']['n'], r['psd']['G']
        sel = n > 0
        ax.loglog(n[sel], G[sel], lw=0.8, color=f'C{j}', label=f'{track} (Welch)')
        band = np.geomspace(lo, hi, 50)
        ax.loglog(band, displacement_psd(band, r['gd_n0_m3'], r['waviness']), '--', lw=1.5,
                  color=f'C{j}', label=f"{track} fit: Gd(n0) {r['gd_n0_m3']:.3g} m^3, w "
                  f"{r['waviness']:.2f}, class {r['class']}, IRI {r['iri_m_per_km']:.2f} m/km")
    ax.set_xlabel('spatial frequency n [cycles/m]')
    ax.set_ylabel('displacement PSD Gd(n) [m^3]')
    ax.set_title('Measured profile against the ISO 8608 classes A-H (limits: half and twice '
                 'the class mean)', fontsize=9)
    ax.set_xlim(nn[0], nn[-1] * 1.3)
    ax.set_ylim(displacement_psd(nn[-1], ISO8608_CLASSES['A'] / 2) / 10,
                displacement_psd(nn[0], ISO8608_CLASSES['H'] * 2) * 10)
    ax.legend(loc='lower left', fontsize=7)
    ax.grid(True, which='both', alpha=0.2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_classify(args) -> int:
    """``road classify PROFILE.csv``: ISO 8608 fit, class, IRI per track (docs/road.md)."""
    from suspension_sim.road import read_profile_csv
    from suspension_sim.road_classify import classify_profile

    if args.plot:
        output_file('--plot', args.plot)
    band = None
    if args.band is not None:
        try:
            band = [float(v) for v in args.band.split(',')]
        except ValueError:
            band = None
        if band is None or len(band) != 2 or not 0 < band[0] < band[1]:
            raise ParameterError('--band', 'LO,HI in cycles/m with 0 < LO < HI', args.band)
    d, left, right, _ = read_profile_csv(args.profile)
    result = classify_profile(d, left, right, band)
    if args.plot:
        classify_plot(args.plot, result)
    tracks = {k: {key: val for key, val in v.items() if key != 'psd'}
              for k, v in result['tracks'].items()}
    report = dict(result, tracks=tracks, file=args.profile, n0_cycles_per_m=0.1,
                  iri_model='ASTM E1926 reference quarter car (k1 653, k2 63.3, c 6.0, '
                            'mu 0.15 per unit sprung mass), 80 km/h, 250 mm moving average')
    if args.plot:
        report['plot'] = args.plot
    if args.json:
        print(json.dumps(report))
        return 0
    lo, hi = result['fit_band_cycles_per_m']
    print(f"{args.profile}: {result['rows']} rows, {result['length_m']:.6g} m, spacing "
          f"{result['spacing_m']:.4g} m{' (resampled)' if result['resampled'] else ''}; "
          f"fit band {lo:.3g}..{hi:.3g} cycles/m")
    for k, v in tracks.items():
        print(f"  {k}: Gd(n0) {v['gd_n0_m3']:.4g} m^3, w {v['waviness']:.3f}, class "
              f"{v['class']} (w = 2: Gd(n0) {v['gd_n0_w2_m3']:.4g} m^3, class "
              f"{v['class_w2']}); IRI {v['iri_m_per_km']:.3f} m/km")
    print(f"  class {result['class']} (Gd(n0) {result['gd_n0_m3']:.4g} m^3, geometric mean "
          f"of the tracks); IRI {result['iri_m_per_km']:.3f} m/km (mean of the tracks)")
    return 0


def run(args) -> int:
    import numpy as np

    from suspension_sim.road import RoadProfileSource

    if getattr(args, 'road_action', None) == 'classify':
        return run_classify(args)

    out = output_file('--out', args.out)
    if args.plot:
        output_file('--plot', args.plot)
    params = resolve_params(args)
    src = RoadProfileSource(params)
    keep = args.json or args.plot
    kept_t, kept = [], {'z_fl': [], 'z_fr': [], 'z_rl': [], 'z_rr': []}
    # Written beside the target and moved into place at the end: an error or an interrupt
    # leaves no half-written CSV (and an existing one unchanged).
    partial = out.with_name(f'.{out.name}.partial-{os.getpid()}')
    try:
        with open(partial, 'w') as fh:
            fh.write(HEADER + '\n')
            while (block := src.next_block(max(src.block_size, 20_000))) is not None:
                np.savetxt(fh, block.samples, fmt='%.12g', delimiter=',')
                if keep:
                    kept_t.append(block.t.copy())
                    for k in kept:
                        kept[k].append(block.column(k).copy())
        t = np.concatenate(kept_t) if keep else None
        z = {k: np.concatenate(v) for k, v in kept.items()} if keep else None
        if args.plot:
            plot(args.plot, src, t, z)
        os.replace(partial, out)
    finally:
        if partial.exists():
            partial.unlink()
    if args.json:
        report = self_check(src, z)
        report['out'] = args.out
        if args.plot:
            report['plot'] = args.plot
        print(json.dumps(report))
    else:
        lo, hi = src.excited_band_hz
        print(f'wrote {args.out}: {src.next_index} samples, dt {src.dt} s, band '
              f'{lo:.3g}..{hi:.3g} Hz', file=sys.stdout)
    return 0
