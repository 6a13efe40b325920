"""Generate docs/parameters.md from the node schemas (``python -m suspension_fatigue.docs_gen``).

The parameter tables are data (each node's ParamSchema); generating the page keeps the docs
true, and ``tests/test_docs.py`` fails when the page is out of date.
"""
from __future__ import annotations

import sys
from pathlib import Path

from .config import NODE_SCHEMAS, schema_for

HEADER = """# Parameters

Generated from the nodes' schemas by `python -m suspension_fatigue.docs_gen` (do not edit by
hand; `tests/test_docs.py` checks it is current). One ROS 2 params file holds every section
(`config/thesis_vehicle.yaml` is the thesis scenario); the `/**` section holds keys shared by
several nodes (e.g. `dt`). The CLI validates the file with the same schemas the nodes declare,
so an unknown key or an out-of-range value is the same one-line error everywhere.
"""


def render() -> str:
    parts = [HEADER]
    for node in NODE_SCHEMAS:
        schema = schema_for(node)
        parts.append(f'\n## `{node}`\n\n{schema.markdown()}\n')
    from msg_tools.bag import REPLAY_SCHEMA
    parts.append(f'\n## `replay` (node only)\n\n{REPLAY_SCHEMA.markdown()}\n')
    return ''.join(parts)


def main(argv=None) -> int:
    out = Path(__file__).resolve().parents[1] / 'docs' / 'parameters.md'
    out.write_text(render())
    print(out)
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
