"""framestore: per-frame arrays on disk, walked block by block without becoming resident (issue 16)."""
import gc
from pathlib import Path

import numpy as np

from rgbddog.framestore import FrameStore, block_rows, blocks, release


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def test_append_finish_and_empty_round_trip():
    store = FrameStore()
    rows = np.random.default_rng(0).normal(size=(10, 43, 3))
    for s in blocks(10, 3):
        store.append("joints", rows[s])
    got = store.finish("joints")
    assert got.shape == (10, 43, 3) and np.array_equal(got, rows)
    assert store.finish("never", (43, 2)).shape == (0, 43, 2)
    loss = store.empty("loss", (5,), fill=np.nan)
    assert np.isnan(loss).all()
    loss[2] = 1.5
    release(loss)                                  # the pages go, the data stays
    assert loss[2] == 1.5 and np.isnan(loss[[0, 1, 3, 4]]).all()
    folder = store.dir
    del got, loss, store
    gc.collect()
    assert not folder.exists()                     # removed with the store


def test_walking_a_stored_array_keeps_it_unresident():
    store = FrameStore()
    n = 64 * 1024 * 1024 // (43 * 3 * 8)           # 64 MB of joints
    arr = store.empty("joints", (n, 43, 3), fill=0.25)
    before = _rss_mb()
    total = 0.0
    for _, (block,) in block_rows(arr):
        total += float(block.sum())
    assert abs(total - 0.25 * arr.size) < 1e-6 * arr.size
    assert _rss_mb() - before < 24                 # without release: the whole 64 MB resident
    store.close()


def test_block_rows_walks_arrays_together():
    a, b = np.arange(10), np.arange(20).reshape(10, 2)
    got = [(s, x.copy(), y.copy()) for s, (x, y) in block_rows(a, b, size=4)]
    assert [s.start for s, _, _ in got] == [0, 4, 8]
    assert np.array_equal(np.concatenate([x for _, x, _ in got]), a)
    assert np.array_equal(np.concatenate([y for _, _, y in got]), b)
