"""Modal analysis of the vehicle (thesis sec. 5.5): frequencies, damping, labels, shapes.

Modes sorted by natural frequency; ``dominant`` marks the thesis' dominant modes (eigenvalue
magnitude at most 5 times the first). If the params file configures a component
(``mount_force`` section), its mount modes are added under ``component_modes``. Example:

    suspension-fatigue modes --params config/thesis_vehicle.yaml --json --plot modes.png
"""
from __future__ import annotations

import importlib
import json

from .model import add_params_arguments, load_tree, vehicle_section

NAME = 'modes'
HELP = 'vehicle modes: natural frequencies, damping ratios, labels, shapes (thesis 5.5)'
ORDER = 41


def add_arguments(parser) -> None:
    add_params_arguments(parser)
    parser.add_argument('--plot', metavar='modes.png', default=None,
                        help='draw the mode shapes into a PNG')


def _component_modes(tree):
    """``suspension_sim.component.component_modes(tree)`` if a component is configured and
    that function exists (the mounts issue provides it); else None."""
    if not tree.get('mount_force'):
        return None
    try:
        mod = importlib.import_module('suspension_sim.component')
    except ImportError:
        return None
    fn = getattr(mod, 'component_modes', None)
    return None if fn is None else fn(tree)


def run(args) -> int:
    from suspension_sim.modal import modal_analysis, modes_to_json, plot_modes
    from suspension_sim.vehicle import build_vehicle_model, validate_vehicle_params
    tree = load_tree(args)
    p = validate_vehicle_params(vehicle_section(tree))
    modes, n_zero = modal_analysis(build_vehicle_model(p), p['corner_x'], p['corner_y'])
    doc = {'model': p['model'], 'modes': modes_to_json(modes), 'zero_eigenvalues': n_zero}
    comp = _component_modes(tree)
    if comp is not None:
        doc['component_modes'] = comp
    if args.plot:
        plot_modes(modes, p['corner_x'], p['corner_y'], args.plot)
    if args.json:
        print(json.dumps(doc))
        return 0
    print(f'{p["model"]}: {len(modes)} modes ({n_zero} zero eigenvalue(s) left out)')
    print(f'{"f_n [Hz]":>9} {"zeta":>6} {"eigenvalue [1/s]":>24}  dominant  label')
    for m in modes:
        ev = f'{m.eigenvalue.real:.4f} {m.eigenvalue.imag:+.4f}j'
        print(f'{m.frequency_hz:9.3f} {m.damping_ratio:6.3f} {ev:>24}  '
              f'{"yes" if m.dominant else "no":>8}  {m.label}')
    if comp is not None:
        print(f'component modes: {len(comp)}')
    if args.plot:
        print(f'mode shapes written to {args.plot}')
    return 0
