"""``suspension-fatigue``: one command, many subcommands.

Each subcommand lives in its own module under :mod:`suspension_fatigue.commands` and defines

* ``NAME`` (str) and ``HELP`` (one line), optionally ``ORDER`` (int, position in ``--help``);
* ``add_arguments(parser)``: declare its options on an ``argparse`` sub-parser;
* ``run(args) -> int``: do the work, return the exit code.

Errors a user can cause (:class:`msg_tools.errors.SuspensionFatigueError`, a missing file) are
printed as one line ``suspension-fatigue <cmd>: error: ...`` with exit code 2; no traceback.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import List, Optional

from msg_tools.errors import SuspensionFatigueError

from . import __version__, commands

PROG = 'suspension-fatigue'


def _load_commands():
    mods = []
    for info in pkgutil.iter_modules(commands.__path__):
        if info.name.startswith('_'):
            continue
        try:
            mod = importlib.import_module(f'{commands.__name__}.{info.name}')
        except Exception as exc:  # noqa: BLE001 - one broken subcommand must not hide the rest
            mod = _broken_command(info.name, exc)
        if hasattr(mod, 'NAME') and hasattr(mod, 'run'):
            mods.append(mod)
    mods.sort(key=lambda m: (getattr(m, 'ORDER', 100), m.NAME))
    return mods


def _broken_command(name, exc):
    """A stand-in for a subcommand module that failed to import: it reports why."""
    import types
    mod = types.SimpleNamespace(NAME=name, HELP=f'(failed to load: {type(exc).__name__})',
                                ORDER=999, IMPORT_ERROR=exc)

    def run(args):
        raise SuspensionFatigueError(f'this subcommand failed to load: {exc!r}')
    mod.run = run
    return mod


def build_parser():
    """The argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Fatigue life of a component bolted to a vehicle body: road -> vehicle -> '
                    'mounts -> stress -> rainflow -> Miner damage. Run `%(prog)s CMD --help` '
                    'for the options of a subcommand.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='CMD')
    for mod in _load_commands():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, '__doc__', None),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        if hasattr(mod, 'add_arguments'):
            mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _name=mod.NAME)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, '_run', None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except (SuspensionFatigueError, FileNotFoundError, IsADirectoryError,
            PermissionError) as exc:
        print(f'{PROG} {args._name}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG} {args._name}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
