"""The command line every bench script shares (not a bench: ``bench/report.py`` skips
``_``-prefixed files).

``python bench/NAME.py [ARGS] [--json]``: the bench prints its human-readable lines and, last,
one JSON object; with ``--json`` only that object goes to stdout (the other lines to stderr),
which is what ``bench/report.py`` reads.
"""
from __future__ import annotations

import contextlib
import json
import sys
from typing import Callable, Optional, Sequence


def run(main: Callable, takes_args: bool = True, usage: Optional[str] = None,
        argv: Optional[Sequence[str]] = None) -> None:
    """Run a bench's ``main`` (``main(argv)`` when ``takes_args``, else ``main()``, which then
    refuses any argument with ``usage``) and print its result as JSON with ``--json``.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    json_only = '--json' in args
    args = [a for a in args if a != '--json']
    if args and not takes_args:
        sys.exit(usage or 'usage: python bench/<name>.py [--json]')
    with contextlib.redirect_stdout(sys.stderr if json_only else sys.stdout):
        result = main(args) if takes_args else main()
    if json_only:
        print(json.dumps(result))
