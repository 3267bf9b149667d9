"""Memory of the Foxglove bridge with a crowd of clients that subscribe to ``/map`` and never read.

Starts a :class:`~aislemind.service._foxglove.FoxgloveBridge` on a twin scenario's floor,
connects N clients (50 at a time) that each subscribe to ``/map``, waits 3 s and prints the
process's resident memory before and after (the clients run in this process too; each stops
reading once its own small queue is full, so what grows is mostly the server's per-client
backlog).

Usage::

    .venv/bin/python benchmarks/foxglove_crowd.py 300            # lab-1's floor
    .venv/bin/python benchmarks/foxglove_crowd.py 300 --scenario lab-1
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time

import websockets

from aislemind.service import Engine
from aislemind.service._foxglove import FoxgloveBridge
from aislemind.twin import simulate


def rss_mb() -> int:
    with open("/proc/self/status") as fh:
        return int(fh.read().split("VmRSS:")[1].split()[0]) // 1024


async def subscriber(url: str, timeout: float = 120.0):
    ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"])
    end = time.monotonic() + timeout
    while True:
        m = json.loads(await asyncio.wait_for(ws.recv(), max(end - time.monotonic(), 0.1)))
        if m["op"] == "advertise":
            chan = next((c for c in m["channels"] if c["topic"] == "/map"), None)
            if chan is not None:
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": chan["id"]}]}))
                return ws


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clients", type=int)
    ap.add_argument("--scenario", default="lab-1")
    args = ap.parse_args(argv)
    lab = simulate(args.scenario)
    bridge = FoxgloveBridge(Engine(lab.scenario.floorplan.grid, lab.goals), port=0)

    async def run() -> None:
        with bridge:
            before = rss_mb()
            clients = []
            for k in range(0, args.clients, 50):
                clients += await asyncio.gather(*[subscriber(bridge.url) for _ in range(min(50, args.clients - k))])
            await asyncio.sleep(3)
            size = len(bridge._static["/map"][1].encode())
            print(f"{args.clients} clients, a map of {size} bytes: resident memory {before} -> {rss_mb()} MB")
            for ws in clients:
                await ws.close()

    asyncio.run(run())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
