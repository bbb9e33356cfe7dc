"""Sea/land maps for ship tracking and the ship's routing tables (NumPy, built once).

A map is ``H`` rows of ``W`` characters: ``.`` sea, ``#`` land, ``P`` a port, ``R`` the red
(start) port. Ports are sea cells the ship can enter (a berth on the coast). Ports are numbered
with the red port first (port 0), then the others in row-major order. Cells are numbered
``c = y · W + x`` (x the column, y the row).

The ship sails along shortest sea paths with 8-neighbour moves (one cell per step, diagonals
included). :func:`routing_table` runs one breadth-first search per port at construction and
stores the next hop of every cell towards every port, so the environment's step is a table
look-up (jittable, no search on traced values).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

SEA, LAND = 0, 1
# the eight moves (dx, dy); on ties between equally short hops the first in this order wins:
# orthogonal moves before diagonal ones, so a path bends as late as possible
MOVES: tuple[tuple[int, int], ...] = (
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
)

# The project's default 18 × 18 map (SPEC §5 decision: a fixed, hand-made map). A western
# continent, a central island, a north-eastern cape, a south-eastern peninsula; six ports, the
# red one on the continent's north coast.
DEFAULT_MAP: tuple[str, ...] = (
    "####..............",
    "####R.......##....",
    "###.........###P..",
    "###..........##...",
    "##.....##.........",
    "##....####........",
    "#....#####P.......",
    "#.....###.........",
    "#......#..........",
    "##..............##",
    "##P..........#####",
    "###..........#####",
    "###.........######",
    "##....##.....P####",
    "#....###......####",
    "#.....#.......####",
    "##...........#####",
    "###P.......#######",
)
# exp. 1's two ports (the seed's "green" and "blue" ports): the north-eastern cape and the
# south-western bay, at opposite corners of the sea, so the route crosses the whole map
DEFAULT_SHUTTLE_PORTS: tuple[int, int] = (1, 5)


@dataclass(frozen=True)
class ShipMap:
    """One parsed map.

    Attributes:
        width, height: W and H.
        land: ``(H, W) bool`` land cells.
        ports: ``(P, 2) int32`` port cells ``(x, y)``; port 0 is the red port.
    """

    width: int
    height: int
    land: np.ndarray
    ports: np.ndarray

    @property
    def port_cells(self) -> np.ndarray:
        """``(P,) int32`` cell index ``y · W + x`` of each port."""
        return (self.ports[:, 1] * self.width + self.ports[:, 0]).astype(np.int32)

    def rows(self) -> tuple[str, ...]:
        """The map as characters again (``.``, ``#``, ``P``, ``R``)."""
        grid = np.where(self.land, "#", ".").astype("<U1")
        for i, (x, y) in enumerate(self.ports):
            grid[y, x] = "R" if i == 0 else "P"
        return tuple("".join(row) for row in grid)


def parse_map(rows: Sequence[str]) -> ShipMap:
    """Parse map rows into a :class:`ShipMap`, checking the map is usable.

    Raises:
        ValueError: rows of unequal length, an unknown character, not exactly one red port,
            fewer than two ports, a port without land beside it, or a port the others
            cannot reach by sea.
    """
    rows = tuple(rows)
    if len(rows) < 2:
        raise ValueError(f"ship map: needs at least 2 rows, got {len(rows)}")
    width = len(rows[0])
    if width < 2 or any(len(r) != width for r in rows):
        raise ValueError(
            f"ship map: every row needs the same length ≥ 2; lengths {[len(r) for r in rows]}"
        )
    height = len(rows)
    land = np.zeros((height, width), bool)
    red: list[tuple[int, int]] = []
    others: list[tuple[int, int]] = []
    for y, row in enumerate(rows):
        for x, ch in enumerate(row):
            if ch == "#":
                land[y, x] = True
            elif ch == "R":
                red.append((x, y))
            elif ch == "P":
                others.append((x, y))
            elif ch != ".":
                raise ValueError(
                    f"ship map: character {ch!r} at (x={x}, y={y}); allowed '.', '#', 'P', 'R'"
                )
    if len(red) != 1:
        raise ValueError(f"ship map: needs exactly one red port 'R', found {len(red)}")
    if len(others) < 1:
        raise ValueError("ship map: needs at least one port 'P' besides the red port")
    ports = np.asarray(red + others, np.int32)
    ship_map = ShipMap(width, height, land, ports)
    for i, (x, y) in enumerate(ports):
        if not _has_land_neighbour(land, int(x), int(y)):
            raise ValueError(f"ship map: port {i} at (x={x}, y={y}) has no land beside it")
    dist = sea_distances(ship_map, int(ship_map.port_cells[0]))
    for i, cell in enumerate(ship_map.port_cells):
        if dist[cell] < 0:
            x, y = ports[i]
            raise ValueError(f"ship map: port {i} at (x={x}, y={y}) is not reachable by sea")
    return ship_map


def _has_land_neighbour(land: np.ndarray, x: int, y: int) -> bool:
    height, width = land.shape
    for dx, dy in MOVES:
        nx, ny = x + dx, y + dy
        if 0 <= nx < width and 0 <= ny < height and land[ny, nx]:
            return True
    return False


def sea_distances(ship_map: ShipMap, target: int) -> np.ndarray:
    """``(H · W,) int32`` 8-neighbour sea distance of every cell to cell ``target`` (−1:
    unreachable or land), by breadth-first search. The ship never leaves the map (no wrap)."""
    width, height = ship_map.width, ship_map.height
    sea = ~ship_map.land.reshape(-1)
    dist = np.full((width * height,), -1, np.int32)
    dist[target] = 0
    queue = deque([target])
    while queue:
        cell = queue.popleft()
        y, x = divmod(cell, width)
        for dx, dy in MOVES:
            nx, ny = x + dx, y + dy
            if 0 <= nx < width and 0 <= ny < height:
                n = ny * width + nx
                if sea[n] and dist[n] < 0:
                    dist[n] = dist[cell] + 1
                    queue.append(n)
    return dist


def routing_table(ship_map: ShipMap) -> np.ndarray:
    """``(P, H · W) int32``: the next cell from each cell on a shortest sea path to each port.

    From a cell with sea distance ``d > 0`` to port ``p`` the next hop is the first neighbour
    in :data:`MOVES` order at distance ``d − 1``; at the port, on land and where the port is
    unreachable the ship stays.
    """
    width, height = ship_map.width, ship_map.height
    cells = width * height
    table = np.tile(np.arange(cells, dtype=np.int32), (len(ship_map.ports), 1))
    for p, target in enumerate(ship_map.port_cells):
        dist = sea_distances(ship_map, int(target))
        for cell in range(cells):
            if dist[cell] <= 0:
                continue
            y, x = divmod(cell, width)
            for dx, dy in MOVES:
                nx, ny = x + dx, y + dy
                if 0 <= nx < width and 0 <= ny < height:
                    n = ny * width + nx
                    if dist[n] == dist[cell] - 1:
                        table[p, cell] = n
                        break
    return table


def route(table: np.ndarray, start: int, port: int, port_cell: int, limit: int = 10_000) -> list:
    """The cells ``[start, …, port_cell]`` the ship visits from ``start`` to port ``port``."""
    path = [int(start)]
    while path[-1] != port_cell:
        nxt = int(table[port, path[-1]])
        if nxt == path[-1] or len(path) > limit:
            raise ValueError(f"route: no sea path from cell {start} to port {port}")
        path.append(nxt)
    return path


def random_map(
    rng: np.random.Generator,
    width: int,
    height: int,
    n_ports: int,
    land_fraction: float = 0.3,
    max_tries: int = 200,
) -> ShipMap:
    """A random map: land blobs, the sea kept connected, ``n_ports`` coastal ports.

    Land is a union of random rectangles until ``land_fraction`` of the cells is land; sea
    cells cut off from the largest sea region become land; ports are coastal sea cells drawn
    as far apart as possible (greedy farthest-point picks from a random first port, which is
    the red port).

    Raises:
        ValueError: no valid map within ``max_tries`` draws.
    """
    cells = width * height
    for _ in range(max_tries):
        land = np.zeros((height, width), bool)
        while land.mean() < land_fraction:
            w = int(rng.integers(2, max(3, width // 3) + 1))
            h = int(rng.integers(2, max(3, height // 3) + 1))
            x0 = int(rng.integers(0, width - w + 1))
            y0 = int(rng.integers(0, height - h + 1))
            land[y0 : y0 + h, x0 : x0 + w] = True
        sea_cells = np.flatnonzero(~land.reshape(-1))
        if sea_cells.size < n_ports:
            continue
        probe = ShipMap(width, height, land, np.zeros((0, 2), np.int32))
        # keep the largest connected sea region; the rest becomes land
        best: np.ndarray | None = None
        seen = np.zeros(cells, bool)
        for cell in sea_cells:
            if seen[cell]:
                continue
            region = sea_distances(probe, int(cell)) >= 0
            seen |= region
            if best is None or region.sum() > best.sum():
                best = region
        assert best is not None
        land = ~best.reshape(height, width)
        coast = [
            int(c)
            for c in np.flatnonzero(best)
            if _has_land_neighbour(land, int(c % width), int(c // width))
        ]
        if len(coast) < n_ports:
            continue
        probe = ShipMap(width, height, land, np.zeros((0, 2), np.int32))
        chosen = [coast[int(rng.integers(len(coast)))]]
        gaps = sea_distances(probe, chosen[0]).astype(np.float64)
        while len(chosen) < n_ports:
            scores = np.array([gaps[c] if c not in chosen else -1.0 for c in coast])
            pick = coast[int(np.argmax(scores))]
            chosen.append(pick)
            gaps = np.minimum(gaps, sea_distances(probe, pick))
        ports = np.array([[c % width, c // width] for c in chosen], np.int32)
        return ShipMap(width, height, land, ports)
    raise ValueError(f"random_map: no valid {width}×{height} map with {n_ports} ports")
