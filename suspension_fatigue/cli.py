"""``suspension-fatigue``: one command, many subcommands.

Each subcommand lives in its own module under :mod:`suspension_fatigue.commands` and defines

* ``NAME`` (str) and ``HELP`` (one line), optionally ``ORDER`` (int, position in ``--help``);
* ``add_arguments(parser)``: declare its options on an ``argparse`` sub-parser;
* ``run(args) -> int``: do the work, return the exit code.

Errors a user can cause (:class:`msg_tools.errors.SuspensionFatigueError`, a missing file) are
printed as one line ``suspension-fatigue <cmd>: error: ...`` with exit code 2; no traceback.
A reader that closes the pipe early (``suspension-fatigue info BAG | head -1``) ends the command
quietly with exit code 141 (128 + SIGPIPE, what a shell reports for a C tool killed by the
signal; the Python documentation's "Note on SIGPIPE": the rest of the output goes to
``os.devnull``). Any other exception is a bug: one line naming it, "this is a bug,
please report it", exit code 3 (``SUSPENSION_FATIGUE_TRACEBACK=1`` shows the traceback).
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from typing import List, Optional

from msg_tools.errors import SuspensionFatigueError

from . import __version__, commands

PROG = 'suspension-fatigue'

#: Exit code of an unexpected exception (a bug), distinct from bad input (2).
EXIT_BUG = 3
#: Exit code when the reader of stdout went away (128 + SIGPIPE, as the shell reports it).
EXIT_BROKEN_PIPE = 141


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


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``prog: error: ...``, exit 2)
    instead of the usage text followed by the error; ``--help`` shows the usage.
    """

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n')


def build_parser():
    """The argument parser with every available subcommand."""
    parser = OneLineParser(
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


def _stdout_to_devnull() -> None:
    """After a BrokenPipeError: send what is still buffered for stdout to os.devnull, so that
    the interpreter's final flush does not raise again (Python docs, "Note on SIGPIPE").
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):     # stdout is not a real file (capture)
        pass


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, '_run', None):
        parser.print_help(sys.stderr)
        return 2
    try:
        from msg_tools.blas import use_one_blas_thread
        use_one_blas_thread()           # every command: msg_tools/blas.py says why
        code = int(args._run(args) or 0)
        sys.stdout.flush()              # a closed pipe shows up here for buffered output
        return code
    except BrokenPipeError:
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE
    except (SuspensionFatigueError, FileNotFoundError, IsADirectoryError, NotADirectoryError,
            PermissionError) as exc:
        print(f'{PROG} {args._name}: error: {_one_line(exc)}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG} {args._name}: interrupted', file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - last resort: one line, not a traceback
        if os.environ.get('SUSPENSION_FATIGUE_TRACEBACK'):
            raise
        print(f'{PROG} {args._name}: internal error: {type(exc).__name__}: {_one_line(exc)} '
              '(this is a bug, please report it; SUSPENSION_FATIGUE_TRACEBACK=1 shows the '
              'traceback)', file=sys.stderr)
        return EXIT_BUG


def _one_line(exc: object) -> str:
    """The message of ``exc`` (an exception or a string) on one line."""
    text = ' '.join(line.strip() for line in str(exc).splitlines() if line.strip())
    return text or type(exc).__name__


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
