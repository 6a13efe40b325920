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
    that function exists (the mounts issue provides it); else None.
    """
    if not tree.get('mount_force'):
        return None
    try:
        mod = importlib.import_module('suspension_sim.component')
    except ImportError:
        return None
    fn = getattr(mod, 'component_modes', None)
    return None if fn is None else fn(tree)


def _dominant_dof(fractions) -> str:
    """``'y 100%'``: the degree of freedom holding most of a mount mode's energy."""
    if not fractions:
        return '-'
    dof, value = max(fractions.items(), key=lambda kv: kv[1])
    return f'{dof} {100.0 * float(value):.0f}%'


def format_modes(model: str, modes, n_zero: int, component=None):
    """Text lines listing every vehicle mode and every mount mode of the component.

    Vehicle modes: number, natural frequency [Hz], damping ratio, eigenvalue [1/s], whether it
    is one of the thesis' dominant modes, and its label (the body/wheel motion it is). Mount
    modes (``component``, from ``suspension_sim.component.component_modes``): number,
    frequency, damping ratio, label and the dominant degree of freedom with its share of the
    mode's energy (decoupling).
    """
    lines = [f'vehicle ({model}): {len(modes)} modes ({n_zero} zero eigenvalue(s) left out)',
             f'{"#":>3} {"f_n [Hz]":>9} {"zeta":>6} {"eigenvalue [1/s]":>24}  '
             f'{"dominant":>8}  description']
    for i, m in enumerate(modes, 1):
        ev = f'{m.eigenvalue.real:.4f} {m.eigenvalue.imag:+.4f}j'
        lines.append(f'{i:3d} {m.frequency_hz:9.3f} {m.damping_ratio:6.3f} {ev:>24}  '
                     f'{"yes" if m.dominant else "no":>8}  {m.label}')
    if component is not None:
        lines.append(f'component on its mounts: {len(component)} modes')
        lines.append(f'{"#":>3} {"f_n [Hz]":>9} {"zeta":>6} {"dominant DOF":>13}  description')
        for i, m in enumerate(component, 1):
            lines.append(f'{i:3d} {float(m["frequency_hz"]):9.3f} '
                         f'{float(m["damping_ratio"]):6.3f} '
                         f'{_dominant_dof(m.get("decoupling")):>13}  {m.get("label", "")}')
    return lines


def run(args) -> int:
    from suspension_sim.modal import modal_analysis, modes_to_json, plot_modes
    from suspension_sim.vehicle import build_vehicle_model, validate_vehicle_params

    from .road import output_file
    if args.plot:
        output_file('--plot', args.plot)          # before any work: one line naming it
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
    for line in format_modes(p['model'], modes, n_zero, comp):
        print(line)
    if args.plot:
        print(f'mode shapes written to {args.plot}')
    return 0
