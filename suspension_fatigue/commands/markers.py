"""Write the 3D scene as a bag Foxglove opens: the body outline, the component and its mounts,
and a study's life map coloured on the body (visualization_msgs/MarkerArray on
/viewer/markers, stored latched).

Examples
--------
  suspension-fatigue markers --study study_out --out study_out_markers
  suspension-fatigue markers --params config/light_truck_battery_box.yaml --out box_scene

Geometry from --params (default: the study's parameters with --study, else the thesis
scenario) and --set; the life map is the study's grid (study --grid NX,NY), its first
scenario. Colour scale and the live node (scene_markers): docs/foxglove.md.
"""
from __future__ import annotations

NAME = 'markers'
HELP = 'write the 3D scene (body, component, mounts, a study\'s life map) as a bag'
ORDER = 60


def add_arguments(parser):
    parser.add_argument('--params', metavar='P.yaml', help='params file (mount_force, '
                        'vehicle_sim); default: the study\'s, else the thesis scenario')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='node.param=value', help='override one parameter (repeatable)')
    parser.add_argument('--study', metavar='DIR', help='a study\'s output directory (or its '
                        'study.json) whose grid is drawn as the life map')
    parser.add_argument('--out', metavar='BAG', required=True, help='bag directory to write')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an earlier output of this command')


def run(args) -> int:
    from msg_tools.markers import MARKERS_TOPIC, write_markers_bag
    from msg_tools.outdir import BAG_OUTPUTS, OutputDir
    from suspension_fatigue.config import load_pipeline_params, params_from_tree
    from suspension_fatigue.scene import load_study, scene_from_tree

    study = load_study(args.study) if args.study else None
    if args.params or study is None:
        tree = load_pipeline_params(args.params, args.overrides).as_tree()
    else:
        tree = params_from_tree(study['parameters'], args.study, args.overrides).as_tree()
    markers = scene_from_tree(tree, study)
    outdir = OutputDir(args.out, overwrite=args.overwrite, outputs=BAG_OUTPUTS)
    with outdir as staging:
        write_markers_bag(staging, markers)
        final = outdir.commit()
    life_map = any(m['ns'] == 'life_map' for m in markers)
    print(f'wrote {final}: {len(markers)} markers on /{MARKERS_TOPIC} '
          f'(visualization_msgs/MarkerArray, latched)'
          f'{", life map of " + str(args.study) if life_map else ""}')
    return 0
