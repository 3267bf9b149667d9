"""Generated warehouses of any size: a grid of rack blocks with aisles and cross-aisles."""

from __future__ import annotations

from collections.abc import Collection, Sequence

from .._errors import ParameterError
from ..maps import Layout, LayoutNode, Network, Rack

__all__ = ["generate_warehouse"]


def generate_warehouse(
    rows: int = 4,
    cols: int = 8,
    *,
    block_width: float = 8.0,
    block_depth: float = 2.4,
    aisle: float = 3.0,
    cross_aisle: float = 4.0,
    border: float = 3.0,
    resolution: float = 0.05,
    name: str | None = None,
    omit: Collection[tuple[int, int]] = (),
    pallets: Sequence[tuple[float, float]] = (),
) -> Layout:
    """A rectangular hall with ``rows x cols`` rack blocks.

    Blocks are ``block_width`` (x) by ``block_depth`` (y) metres; ``aisle`` separates
    blocks vertically (between rows), ``cross_aisle`` horizontally (between columns),
    and ``border`` is the free margin along the walls. The robot network has an R
    node at every aisle crossing and an S node under every block.

    The hall measures ``2 border + cols block_width + (cols - 1) cross_aisle`` by
    ``2 border + rows block_depth + (rows - 1) aisle`` metres.

    ``omit`` lists ``(row, col)`` blocks left out (row 0 at the bottom, col 0 at the
    left): their floor stays open, e.g. a staging area; the R nodes and their edges stay.
    ``pallets`` are centres (x, y), metres, of 1.2 m x 0.8 m Euro pallets added as racks
    (ids ``P0``, ``P1``, ...). Both default to nothing (the plain grid of blocks).
    """
    if rows < 1 or cols < 1:
        raise ParameterError(f"rows and cols must be at least 1 (got {rows}, {cols})")
    width = 2 * border + cols * block_width + (cols - 1) * cross_aisle
    height = 2 * border + rows * block_depth + (rows - 1) * aisle
    omitted = {(int(a), int(b)) for a, b in omit}
    racks = []
    nodes = []
    for i in range(rows):
        for j in range(cols):
            if (i, j) in omitted:
                continue
            x = border + j * (block_width + cross_aisle) + block_width / 2
            y = border + i * (block_depth + aisle) + block_depth / 2
            racks.append(Rack(id=f"B{i}_{j}", x=x, y=y, width=block_width, depth=block_depth))
            nodes.append(LayoutNode(id=f"S{i}_{j}", x=x, y=y, kind="S"))
    racks.extend(Rack(id=f"P{k}", x=float(px), y=float(py), width=1.2, depth=0.8) for k, (px, py) in enumerate(pallets))
    # R nodes at the crossings of the aisle centre lines (including the border lanes)
    xs = (
        [border / 2]
        + [border + j * (block_width + cross_aisle) - cross_aisle / 2 for j in range(1, cols)]
        + [width - border / 2]
    )
    ys = [border / 2] + [border + i * (block_depth + aisle) - aisle / 2 for i in range(1, rows)] + [height - border / 2]
    edges = []
    for a, y in enumerate(ys):
        for b, x in enumerate(xs):
            nodes.append(LayoutNode(id=f"R{a}_{b}", x=x, y=y, kind="R"))
            if b:
                edges.append((f"R{a}_{b - 1}", f"R{a}_{b}"))
            if a:
                edges.append((f"R{a - 1}_{b}", f"R{a}_{b}"))
    return Layout(
        name=name or f"warehouse-{rows}x{cols}",
        resolution=resolution,
        outline=[(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)],
        racks=racks,
        network=Network(nodes=nodes, edges=edges),
    )
