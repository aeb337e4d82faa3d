"""Run the dataset builder on a Dask cluster (a laptop's LocalCluster or a real one).

    from dask.distributed import Client
    client = Client("scheduler-address:8786")      # or Client(LocalCluster(...))
    run_on_dask(cfg, "data/synth", client)

Each unfinished shard is one task (`dataset.build_shard`); shards are
atomic, so a lost worker or a cancelled run only costs the shards in flight,
and a rerun picks up the rest. On a batch scheduler without Dask, run
`rgbddog dataset generate --shard i/N` as N array tasks instead.
"""
from __future__ import annotations

from pathlib import Path

from .dataset import DatasetConfig, build_shard, pending_shards


def run_on_dask(cfg: DatasetConfig, out_dir, client, progress=None) -> dict:
    """Submit every unfinished shard to `client` (a dask.distributed.Client) and wait."""
    from dask.distributed import as_completed

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    total = len(cfg.units())
    todo = pending_shards(out_dir, range(total))
    futures = client.map(build_shard, [cfg] * len(todo), todo, [out_dir] * len(todo), pure=False)
    for k, fut in enumerate(as_completed(futures)):
        fut.result()
        if progress:
            progress(k + 1, len(todo))
    return {"shards": total, "skipped_finished": total - len(todo), "built": len(todo)}
