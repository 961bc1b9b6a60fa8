"""What `smarobot export NAME` and `smarobot list` take, above the models: a catalog diagram
(models/catalog.py), a position controller by its registry name (`tde`), a block of the loop by
its class name (`TimeDelayController`, nodes.BLOCKS), or "package.module:Class" /
"path/to/file.py:Class" of a diagram or a block (a user's class is named by its file). A block is
exported alone, its parameters prefixed by the node it takes in the loop (nodes.node_name):
`controller.B` for TDE, `controller.K` for a user's position controller, `reader.V_min`.
"""

from __future__ import annotations

from smarobot.models.catalog import CATALOG, DEFAULT, block_diagram, resolve
from smarobot.models.diagram import Diagram
from smarobot.models.errors import ModelError

from . import REGISTRY
from .nodes import BLOCKS, node_name


def diagram(spec: str | None = None) -> Diagram:
    """The Diagram named by `spec` (default: the catalog's DEFAULT); ModelError (one line) otherwise."""
    spec = spec or DEFAULT
    if spec in REGISTRY:
        cls = REGISTRY[spec]
        return block_diagram(cls, instance=node_name(cls))
    if spec in BLOCKS:
        cls = BLOCKS[spec]
        return block_diagram(cls, instance=node_name(cls))
    if spec not in CATALOG and ":" not in spec:
        raise ModelError(f"unknown diagram {spec!r}: expected a catalog diagram ({', '.join(CATALOG)}), a "
                         f"controller ({', '.join(REGISTRY)}), a block of the loop ({', '.join(BLOCKS)}), "
                         f"'package.module:Class' or 'path/to/file.py:Class'")
    return resolve(spec, instance=node_name)


def names() -> dict:
    """Every name `diagram` takes without a file, by group: {group: [names]}."""
    return {"diagrams": list(CATALOG), "blocks": list(BLOCKS), "controllers": list(REGISTRY)}


__all__ = ["diagram", "names"]
