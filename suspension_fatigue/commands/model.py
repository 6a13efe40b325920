"""Print the vehicle model's state equations x' = A x + B u, y = C x + D u.

States, inputs and outputs are named with their SI units (docs/vehicle.md). Example:

    suspension-fatigue model --params config/thesis_vehicle.yaml --json
"""
from __future__ import annotations

import json

from msg_tools.params import apply_overrides, load_params_file, node_section

NAME = 'model'
HELP = 'print the vehicle state-space model (A, B, C, D with named states/inputs/outputs)'
ORDER = 40


def add_params_arguments(parser) -> None:
    parser.add_argument('--params', metavar='P.yaml', default=None,
                        help='ROS 2 params file (default: the packaged thesis vehicle)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NODE.PARAM=VALUE', help='override one parameter (repeatable)')
    parser.add_argument('--json', action='store_true', help='print JSON')


def load_tree(args) -> dict:
    """The params tree ``{node: {key: value}}`` with the overrides applied."""
    if args.params is None:
        from suspension_fatigue.config import default_params_path
        path = default_params_path()
    else:
        path = args.params
    return apply_overrides(load_params_file(path), args.overrides)


def vehicle_section(tree) -> dict:
    """The ``vehicle_sim`` section (``**`` wildcard overlaid), ``use_sim_time`` removed."""
    section = node_section(tree, 'vehicle_sim')
    section.pop('use_sim_time', None)
    return section


def add_arguments(parser) -> None:
    add_params_arguments(parser)


def model_json(model) -> dict:
    """The JSON document of a StateSpace: names with units and the matrices."""
    def named(names, units):
        return [{'name': n, 'unit': u} for n, u in zip(names, units)]
    return {'states': named(model.state_names, model.state_units),
            'inputs': named(model.input_names, model.input_units),
            'outputs': named(model.output_names, model.output_units),
            'A': model.A.tolist(), 'B': model.B.tolist(), 'C': model.C.tolist(),
            'D': model.D.tolist()}


def run(args) -> int:
    from suspension_sim.vehicle import build_vehicle_model, validate_vehicle_params
    p = validate_vehicle_params(vehicle_section(load_tree(args)))
    model = build_vehicle_model(p)
    if args.json:
        print(json.dumps(model_json(model)))
        return 0
    print(f'model {p["model"]}: {model.n_states} states, {model.n_inputs} inputs, '
          f'{model.n_outputs} outputs')
    for title, names, units in (('states', model.state_names, model.state_units),
                                ('inputs', model.input_names, model.input_units),
                                ('outputs', model.output_names, model.output_units)):
        print(f'{title}: ' + ', '.join(f'{n} [{u}]' for n, u in zip(names, units)))
    return 0
