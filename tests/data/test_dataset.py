import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from rgbddog.data.dataset import DatasetConfig, generate_dataset, load_sample, select_shards, shard_ok
from rgbddog.errors import InputError

SMALL = dict(dogs=("jack_russell",), actions=("walk", "sit"), seconds=0.5, frame_step=10, cameras=2,
             mirror=True, noise="none", test_actions=("sit",))


def _all_samples(out):
    import h5py
    rows = []
    for p in sorted(out.glob("shard_*.h5")):
        with h5py.File(p) as h:
            rows += [(p.name, int(f), int(c)) for f, c in zip(h["frame"][:], h["camera"][:])]
    return rows


def test_generate_resume_and_contents(tmp_path):
    cfg = DatasetConfig(**SMALL).validate()
    assert len(cfg.units()) == 4
    out = tmp_path / "ds"
    counts = generate_dataset(cfg, out, list(range(4)))
    assert counts["built"] == 4 and all(shard_ok(p) for p in out.glob("shard_*.h5"))
    s = load_sample(out, 0)
    assert s["depth"].shape == (256, 256) and s["depth"].dtype == np.uint16 and s["j256"].shape == (43, 3)
    assert ((s["j256"][:, :2] >= 0) & (s["j256"][:, :2] <= 255)).all()
    assert s["split"] == "train" and load_sample(out, len(_all_samples(out)) - 1)["split"] == "test"
    before = _all_samples(out)
    # a killed run: one shard half-written under a temporary name, one finished shard corrupted
    (out / ".shard_00001.h5.999.tmp").write_bytes(b"partial")
    (out / "shard_00002.h5").write_bytes(b"truncated")
    counts = generate_dataset(cfg, out, list(range(4)))
    assert counts == {"shards": 4, "skipped_finished": 3, "built": 1}
    assert not list(out.glob(".shard_*.tmp"))
    assert _all_samples(out) == before                    # nothing lost, nothing duplicated


def test_kill_and_rerun_from_the_cli(tmp_path):
    cfg_path = tmp_path / "cfg.json"
    cfg_path.write_text(json.dumps({**SMALL, "actions": ["walk", "sit", "trot"], "dogs": ["jack_russell", "pug"]}))
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "rgbddog", "dataset", "generate", "--config", str(cfg_path), "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("shard_*.h5"))) < 2:
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p.name for p in out.glob("shard_*.h5")}
    assert 2 <= len(finished) < 12
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"{len(finished)} already finished" in r.stdout
    assert len(list(out.glob("shard_*.h5"))) == 12 and all(shard_ok(p) for p in out.glob("shard_*.h5"))


def test_shards_split_for_a_cluster():
    assert select_shards(10, "1/3") == [1, 4, 7]
    assert sorted(sum((select_shards(10, f"{i}/3") for i in range(3)), [])) == list(range(10))
    with pytest.raises(InputError):
        select_shards(10, "3/3")


def test_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    from rgbddog.data.launch_dask import run_on_dask
    cfg = DatasetConfig(**{**SMALL, "mirror": False}).validate()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        counts = run_on_dask(cfg, tmp_path / "ds", client)
    assert counts["built"] == 2 and all(shard_ok(p) for p in (tmp_path / "ds").glob("shard_*.h5"))


def test_bad_configs(tmp_path):
    for bad, needle in (('{"actions": ["fly"]}', "unknown action"), ('{"dogz": []}', "unknown key"),
                        ("nope", "not valid JSON"), ('{"dogs": ["wolf"]}', "unknown breed")):
        (tmp_path / "c.json").write_text(bad)
        with pytest.raises(InputError, match=needle):
            DatasetConfig.from_file(tmp_path / "c.json")


def test_capture_clips_are_retargeted_into_the_dataset(tmp_path, dogs):
    from rgbddog.motion.mocap import MAPPED_OURS, MAPPED_SOURCE
    dog = dogs["beagle"]
    frames = np.repeat(dog.neutral_joints[None], 20, axis=0) + np.linspace(0, 0.3, 20)[:, None, None] * [0, 0, 1]
    cap = np.zeros((20, 27, 3))
    cap[:, MAPPED_SOURCE] = frames[:, MAPPED_OURS]
    cap[:, 1] = frames[:, 0]
    clip = tmp_path / "dog_test00_joint_pos.txt"
    clip.write_text("\n".join(",".join(f"{v:.5f}" for v in row) for row in cap.reshape(20, -1)))
    cfg = DatasetConfig(**{**SMALL, "actions": (), "captures": (str(clip),), "mirror": False,
                           "test_actions": ("dog_test00",)}).validate()
    generate_dataset(cfg, tmp_path / "ds", [0])
    s = load_sample(tmp_path / "ds", 0)
    assert s["split"] == "test" and s["action"].startswith("capture:")
