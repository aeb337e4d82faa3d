"""Run the dataset builder on a Dask cluster (a laptop's LocalCluster or a real one).

    rgbddog dataset generate --config synth.json --out /shared/synth --scheduler tcp://HEAD:8786
    # or from Python:
    from dask.distributed import Client
    client = Client("HEAD:8786")                   # or Client(LocalCluster(...))
    run_on_dask(cfg, "/shared/synth", client)

Each unfinished shard is one task (`dataset.build_shard`); shards are
atomic, so a lost worker or a cancelled run only costs the shards in flight,
and a rerun picks up the rest. The folder is checked first as for a local run
(`dataset.prepare_out`: another config's dataset is refused unless
`overwrite`). Starting a scheduler and workers, on a few machines or 100
nodes: docs/rendering.md ("On a cluster"). On a batch scheduler without
Dask, run `rgbddog dataset generate --shard i/N` as N array tasks instead.
"""
from __future__ import annotations

from pathlib import Path

from .dataset import DatasetConfig, build_shard, prepare_out


def run_on_dask(cfg: DatasetConfig, out_dir, client, progress=None, overwrite: bool = False) -> dict:
    """Submit every unfinished shard to `client` (a dask.distributed.Client) and wait."""
    from dask.distributed import as_completed

    out_dir = Path(out_dir)
    total = len(cfg.units())
    todo = prepare_out(cfg, out_dir, list(range(total)), overwrite)
    futures = client.map(build_shard, [cfg] * len(todo), todo, [out_dir] * len(todo), pure=False)
    for k, fut in enumerate(as_completed(futures)):
        fut.result()
        if progress:
            progress(k + 1, len(todo))
    return {"shards": total, "skipped_finished": total - len(todo), "built": len(todo)}


def connect(address: str):
    """A dask.distributed.Client for a scheduler address (tcp://host:8786); a one-line InputError when
    dask is missing or the scheduler does not answer."""
    from ..errors import InputError
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'rgbddog[cluster]'") from None
    try:
        return Client(address, timeout=30)
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(f"--scheduler '{address}': no Dask scheduler answered ({type(e).__name__}): start one with "
                         "'dask scheduler' and check the address") from None
