"""The service benchmark's world: the 100 m x 60 m hall, its goals, workers' and robots' walks.

Shared by ``bench_service.py`` (through MQTT, separate processes) and ``profile_service.py``
(in process). Workers and robots walk the aisle grid (the layout's R-node network): from a
crossing to a random neighbouring crossing, never straight back unless they must. Workers
walk at 1.2 m/s with 2 cm of position noise and report the heading of their motion; robots
drive at 1 m/s. Everything is deterministic per seed.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RATE = 10.0  # Hz, workers and robots alike
N_ROBOTS = 24
# the estimator benchmark's five goals (moved to the nearest free cell)
GOALS = (("G0", 2.0, 2.0), ("G1", 98.0, 58.0), ("G2", 50.0, 2.0), ("G3", 2.0, 58.0), ("G4", 52.0, 30.5))


def _bench_graph():
    spec = importlib.util.spec_from_file_location("bench_graph", HERE / "bench_graph.py")
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def layout():
    """The 100 m x 60 m hall (10 x 8 rack blocks, ``bench_graph.big_warehouse``)."""
    return _bench_graph().big_warehouse()


def goals(grid):
    """The five goals, each on the nearest free cell of ``grid``."""
    from aislemind.graph import Goal

    out = []
    for gid, x, y in GOALS:
        q, _ = grid.nearest_free(np.array([x, y]))
        out.append(Goal(gid, float(q[0]), float(q[1])))
    return out


def write_files(folder: Path) -> tuple[Path, Path]:
    """The hall's layout and goals as YAML files for ``aislemind serve --map --goals``."""
    import yaml

    from aislemind.maps import rasterize

    lay = layout()
    grid = rasterize(lay, lay.resolution)
    m, g = folder / "hall.yaml", folder / "hall-goals.yaml"
    m.write_text(yaml.safe_dump(lay.model_dump(mode="json"), sort_keys=False))
    g.write_text(yaml.safe_dump({"goals": [{"id": x.id, "x": x.x, "y": x.y} for x in goals(grid)]}, sort_keys=False))
    return m, g


class AisleNet:
    """The R-node crossings of the hall and their neighbours."""

    def __init__(self, lay=None) -> None:
        lay = lay or layout()
        nodes = [n for n in lay.network.nodes if n.kind == "R"]
        self.ids = [n.id for n in nodes]
        self.xy = np.array([[n.x, n.y] for n in nodes])
        index = {n: i for i, n in enumerate(self.ids)}
        self.adj: list[list[int]] = [[] for _ in nodes]
        for a, b in lay.network.edges:
            if a in index and b in index:
                self.adj[index[a]].append(index[b])
                self.adj[index[b]].append(index[a])

    def walk(self, n_samples: int, speed: float, seed: int, noise: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(n, 2) positions and (n,) headings sampled at :data:`RATE` along a random walk."""
        rng = np.random.default_rng(seed)
        cur = int(rng.integers(len(self.ids)))
        prev = -1
        step = speed / RATE
        pts, ths = [], []
        pos = self.xy[cur].copy()
        carry = 0.0  # distance already walked into the current leg
        while len(pts) < n_samples:
            nb = [j for j in self.adj[cur] if j != prev] or self.adj[cur]
            nxt = int(rng.choice(nb))
            a, b = self.xy[cur], self.xy[nxt]
            length = float(np.hypot(*(b - a)))
            th = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
            s = carry
            while s < length and len(pts) < n_samples:
                pos = a + (b - a) * (s / length)
                pts.append(pos)
                ths.append(th)
                s += step
            carry = s - length
            prev, cur = cur, nxt
        xy = np.array(pts)
        if noise:
            xy = xy + rng.normal(0.0, noise, xy.shape)
        return xy, np.array(ths)


def worker_walks(n_workers: int, n_samples: int, seed: int = 0, net: AisleNet | None = None):
    """Per worker: (positions, headings), 1.2 m/s, 2 cm noise."""
    net = net or AisleNet()
    return [net.walk(n_samples, 1.2, seed * 100_003 + w, noise=0.02) for w in range(n_workers)]


def robot_walks(n_samples: int, seed: int = 1, net: AisleNet | None = None) -> np.ndarray:
    """(n_samples, N_ROBOTS, 2) robot positions, 1 m/s."""
    net = net or AisleNet()
    return np.stack([net.walk(n_samples, 1.0, 7_000_000 + seed * 1_000 + r)[0] for r in range(N_ROBOTS)], axis=1)
