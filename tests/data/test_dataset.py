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
        # the CLI's --scheduler: the same run on the cluster, here finding every shard finished
        cfg_path = tmp_path / "cfg.json"
        cfg_path.write_text(json.dumps(cfg.__dict__, default=list))
        r = subprocess.run([sys.executable, "-m", "rgbddog", "dataset", "generate", "--config", str(cfg_path),
                            "--out", str(tmp_path / "ds"), "--scheduler", cluster.scheduler_address],
                           capture_output=True, text=True, timeout=120)
    assert counts["built"] == 2 and all(shard_ok(p) for p in (tmp_path / "ds").glob("shard_*.h5"))
    assert r.returncode == 0 and "0 shards built, 2 already finished" in r.stdout, r.stderr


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


# ---------------------------------------------------------------- faults (issue 18)

ONE = dict(dogs=("jack_russell",), actions=("walk", "sit"), seconds=0.5, frame_step=10, cameras=2,
           mirror=False, noise="none")


def test_rerun_with_a_changed_config_is_refused_or_rebuilt_with_overwrite(tmp_path, capsys):
    import h5py
    from rgbddog.cli import main
    from rgbddog.data.dataset import config_hash
    out = tmp_path / "ds"
    first = DatasetConfig(**ONE).validate()
    generate_dataset(first, out, [0, 1])
    before = _all_samples(out)
    with h5py.File(out / "shard_00000.h5") as h:
        assert h.attrs["config_hash"] == config_hash(first.__dict__)
    assert json.loads((out / "config.json").read_text())["config_hash"] == config_hash(first.__dict__)
    # the same config written differently (a list, 2 for 2.0) is the same config
    assert config_hash(first.__dict__ | {"cameras": 2.0, "dogs": ["jack_russell"]}) == config_hash(first.__dict__)
    # another dog, same --out: refused, nothing touched
    changed = DatasetConfig(**(ONE | {"dogs": ("pug",), "actions": ("walk",)})).validate()
    with pytest.raises(InputError, match="another config.*--overwrite.*new --out"):
        generate_dataset(changed, out, [0])
    assert _all_samples(out) == before
    assert json.loads((out / "config.json").read_text())["config_hash"] == config_hash(first.__dict__)
    cfg_path = tmp_path / "changed.json"
    cfg_path.write_text(json.dumps(changed.__dict__, default=list))
    with pytest.raises(SystemExit) as e:
        main(["dataset", "generate", "--config", str(cfg_path), "--out", str(out)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "--overwrite" in err, err
    # --overwrite: rebuilt with the new config; the shard the new config does not have is gone
    counts = generate_dataset(changed, out, [0], overwrite=True)
    assert counts == {"shards": 1, "skipped_finished": 0, "built": 1}
    assert sorted(p.name for p in out.glob("shard_*.h5")) == ["shard_00000.h5"]
    with h5py.File(out / "shard_00000.h5") as h:
        assert h.attrs["dog"] == "pug" and h.attrs["config_hash"] == config_hash(changed.__dict__)
    # a rerun (with or without --overwrite) keeps the finished shards of this config
    assert generate_dataset(changed, out, [0], overwrite=True)["built"] == 0
    # a shard from before the hash attribute counts by the config it stores
    with h5py.File(out / "shard_00000.h5", "a") as h:
        del h.attrs["config_hash"]
    assert generate_dataset(changed, out, [0])["skipped_finished"] == 1


def test_a_starting_run_removes_only_dead_writers_temp_files(tmp_path):
    import socket
    from rgbddog.data.dataset import temp_name
    cfg = DatasetConfig(**(ONE | {"actions": ("walk", "sit", "trot", "walk")})).validate()
    out = tmp_path / "ds"
    out.mkdir()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    try:
        here, there = socket.gethostname(), "node-17.cluster"
        files = {"live_other_share": temp_name("shard_00001.h5", live.pid, here),
                 "live_own_share": temp_name("shard_00002.h5", live.pid, here),
                 "dead": temp_name("shard_00003.h5", dead.pid, here),
                 "older_name_dead": f".shard_00003.h5.{dead.pid}.tmp",
                 "other_host_own_share": temp_name("shard_00000.h5", live.pid, there),
                 "other_host_other_share": temp_name("shard_00001.h5", 12345, there)}
        for name in files.values():
            (out / name).write_bytes(b"partial")
        generate_dataset(cfg, out, select_shards(4, "0/2"))          # builds shards 0 and 2
        left = {k for k, name in files.items() if (out / name).exists()}
        # a live writer's file stays (even of a shard this run builds: two runs of one share both finish);
        # a dead writer's goes; another host's pids cannot be checked: only this run's shards' files go
        assert left == {"live_other_share", "live_own_share", "other_host_other_share"}, left
        assert shard_ok(out / "shard_00000.h5") and shard_ok(out / "shard_00002.h5")
    finally:
        live.kill()
        live.wait()


def _children(pid: int) -> list[int]:
    kids = []
    for stat in os.listdir("/proc"):
        if stat.isdigit():
            try:
                fields = open(f"/proc/{stat}/stat").read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(stat))
    return kids


def _running(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_a_killed_parent(tmp_path):
    cfg_path = tmp_path / "cfg.json"
    cfg_path.write_text(json.dumps({**SMALL, "actions": ["walk", "sit", "trot"], "dogs": ["jack_russell", "pug"]}))
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "rgbddog", "dataset", "generate", "--config", str(cfg_path), "--out", str(out),
           "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = []
    deadline = time.time() + 120
    while time.time() < deadline and (len(workers) < 2 or not list(out.glob(".shard_*.tmp")) and
                                      not list(out.glob("shard_*.h5"))):
        workers = _children(proc.pid)
        time.sleep(0.2)
    assert len(workers) >= 2, workers
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(_running(w) for w in workers):
        time.sleep(0.2)
    alive = [w for w in workers if _running(w)]
    for w in alive:                                   # do not leave them behind if the test fails
        os.kill(w, signal.SIGKILL)
    assert not alive, "workers outlived their killed parent"
    n_shards = len(list(out.glob("shard_*.h5")))
    time.sleep(1.0)
    assert len(list(out.glob("shard_*.h5"))) == n_shards     # nobody writes on
    # the rerun removes the killed workers' temporary files and finishes
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert len(list(out.glob("shard_*.h5"))) == 12 and not list(out.glob(".shard_*.tmp"))


def test_the_builders_crop_equals_crop_image():
    from rgbddog.data.dataset import crop_depth_and_mask
    from rgbddog.data.targets import crop_image, crop_transform
    rng = np.random.default_rng(0)
    for _ in range(50):
        mask = np.zeros((424, 512), bool)
        y0, x0 = rng.integers(-40, 424), rng.integers(-40, 512)
        mask[max(y0, 0):y0 + rng.integers(1, 300), max(x0, 0):x0 + rng.integers(1, 300)] = True
        mask &= rng.random(mask.shape) > 0.2
        if not mask.any():
            continue
        depth = rng.random(mask.shape) * 4
        tf = crop_transform(mask, int(rng.choice([128, 256])))
        d, m = crop_depth_and_mask(depth, mask, tf)
        assert np.array_equal(d, crop_image(depth, mask, tf))
        assert np.array_equal(m, crop_image(mask.astype(float), mask, tf) > 0)
    d2, m2, full = crop_depth_and_mask(depth, mask, tf, unmasked=True)
    assert np.array_equal(d2, d) and np.array_equal(m2, m)
    assert np.array_equal(full[m], d[m]) and (full[~m] > 0).any()   # the same pixels, without the mask cut


def test_keep_unmasked_stores_the_crop_before_the_mask_cut(tmp_path):
    import h5py
    from rgbddog.data.dataset import config_hash
    cfg = DatasetConfig(**(SMALL | {"actions": ("walk",), "mirror": False, "crop_size": 64})).validate()
    assert config_hash(cfg.__dict__) == config_hash({k: v for k, v in cfg.__dict__.items() if k != "keep_unmasked"})
    kept = DatasetConfig(**(cfg.__dict__ | {"keep_unmasked": True})).validate()
    assert config_hash(kept.__dict__) != config_hash(cfg.__dict__)
    generate_dataset(cfg, tmp_path / "a", [0])
    generate_dataset(kept, tmp_path / "b", [0])
    with h5py.File(tmp_path / "a" / "shard_00000.h5") as a, h5py.File(tmp_path / "b" / "shard_00000.h5") as b:
        assert "depth_full" not in a
        assert np.array_equal(a["depth"][:], b["depth"][:]) and np.array_equal(a["mask"][:], b["mask"][:])
        full, mask = b["depth_full"][:], b["mask"][:]
        assert full.shape == b["depth"].shape and full.dtype == np.uint16
        assert np.array_equal(full[mask], b["depth"][:][mask])
        assert (full[~mask] > 0).mean() > 0.5                     # the floor (and the handler) around the dog


def test_a_coat_changes_our_dogs_surface_not_their_joints(tmp_path):
    import h5py
    from rgbddog.data.dataset import config_hash
    cfg = DatasetConfig(**(SMALL | {"actions": ("walk",), "mirror": False, "crop_size": 64})).validate()
    furry = DatasetConfig(**(cfg.__dict__ | {"coat_m": (0.02, 0.04)})).validate()
    assert config_hash(cfg.__dict__) == config_hash(cfg.__dict__ | {"coat_m": []})
    assert config_hash(furry.__dict__) != config_hash(cfg.__dict__)
    generate_dataset(cfg, tmp_path / "a", [0])
    generate_dataset(furry, tmp_path / "b", [0])
    with h5py.File(tmp_path / "a" / "shard_00000.h5") as a, h5py.File(tmp_path / "b" / "shard_00000.h5") as b:
        assert 0.02 <= b.attrs["coat_m"] <= 0.04 and "coat_m" not in a.attrs
        assert np.array_equal(a["joints_cam"][:], b["joints_cam"][:])
        assert b["mask"][:].sum() > a["mask"][:].sum()                 # a bigger silhouette
    with pytest.raises(InputError, match="coat_m"):
        DatasetConfig(**(cfg.__dict__ | {"coat_m": (0.05, 0.01)})).validate()


def test_a_brush_of_a_tail_on_half_the_units_moves_the_tail_alone(tmp_path):
    import h5py
    from rgbddog.body.skeleton import JOINT_INDEX
    from rgbddog.data.dataset import config_hash
    cfg = DatasetConfig(**(SMALL | {"actions": ("walk",), "crop_size": 64})).validate()      # 2 units (mirrored)
    brush = DatasetConfig(**(cfg.__dict__ | {"tail_brush": (0.1, 0.15)})).validate()
    assert config_hash(cfg.__dict__) == config_hash(cfg.__dict__ | {"tail_brush": []})
    assert config_hash(brush.__dict__) != config_hash(cfg.__dict__)
    generate_dataset(cfg, tmp_path / "a", [0, 1])
    generate_dataset(brush, tmp_path / "b", [0, 1])
    brushed_units = 0
    for k in (0, 1):
        name = f"shard_{k:05d}.h5"
        with h5py.File(tmp_path / "a" / name) as a, h5py.File(tmp_path / "b" / name) as b:
            ja, jb = a["joints_cam"][:], b["joints_cam"][:]
            tail = slice(JOINT_INDEX["tailBase"] + 1, None)        # the tail's root stays; its carriage changes
            # the body within 1 cm (the stance and the feet are settled on the new dog, a few mm)
            assert np.allclose(ja[:, :JOINT_INDEX["tailBase"] + 1], jb[:, :JOINT_INDEX["tailBase"] + 1], atol=0.01)
            if "tail_brush_m" in b.attrs:
                brushed_units += 1
                assert b.attrs["tail_brush_m"] > 0.01
                assert np.abs(ja[:, tail] - jb[:, tail]).max() > 0.05
            else:
                assert np.array_equal(ja, jb) and np.array_equal(a["depth"][:], b["depth"][:])
    assert brushed_units == 1                                     # the seeded draw: unit 0 of these two
    with pytest.raises(InputError, match="tail_brush"):
        DatasetConfig(**(cfg.__dict__ | {"tail_brush": (0.2, 0.1)})).validate()


def test_the_brushed_tails_carriage_is_configurable(tmp_path):
    import h5py
    from rgbddog.data.dataset import config_hash
    cfg = DatasetConfig(**(SMALL | {"actions": ("walk",), "crop_size": 64, "tail_brush": (0.1, 0.15)})).validate()
    up = DatasetConfig(**(cfg.__dict__ | {"tail_brush_carriage": (60.0, 80.0)})).validate()
    assert config_hash(cfg.__dict__) == config_hash(cfg.__dict__ | {"tail_brush_carriage": []})
    assert config_hash(up.__dict__) != config_hash(cfg.__dict__)
    generate_dataset(cfg, tmp_path / "low", [0])            # unit 0 is brushed (the seeded draw above)
    generate_dataset(up, tmp_path / "up", [0])
    with h5py.File(tmp_path / "low" / "shard_00000.h5") as low, h5py.File(tmp_path / "up" / "shard_00000.h5") as h:
        assert -70 <= low.attrs["tail_carriage_deg"] <= 20 and 60 <= h.attrs["tail_carriage_deg"] <= 80
        # camera y is down: the standing tail's tip is higher (smaller y) above its root than the low one's
        from rgbddog.body.skeleton import JOINT_INDEX
        rise = lambda j: (j[:, JOINT_INDEX["tailBase"], 1] - j[:, -1, 1]).mean()
        assert rise(h["joints_cam"][:]) > rise(low["joints_cam"][:]) + 0.05
    for bad in ((10.0, -10.0), (0.0, 90.0), (30.0,)):
        with pytest.raises(InputError, match="tail_brush_carriage"):
            DatasetConfig(**(cfg.__dict__ | {"tail_brush_carriage": bad})).validate()
    with pytest.raises(InputError, match="without tail_brush"):
        DatasetConfig(**(SMALL | {"tail_brush_carriage": (0.0, 80.0)})).validate()


def test_leg_jitter_moves_the_legs_and_is_checked(tmp_path):
    """"leg_jitter": each leg of our motions moves by its own change (motion.poseset.jitter_legs); 0 or absent,
    the config's hash is as before the field; the shard says how much; bad values: one-line errors."""
    import h5py
    from rgbddog.data.dataset import config_hash
    cfg = DatasetConfig(**(SMALL | {"actions": ("walk",), "crop_size": 64, "mirror": False})).validate()
    moved = DatasetConfig(**(cfg.__dict__ | {"leg_jitter": 0.8})).validate()
    assert config_hash(cfg.__dict__) == config_hash({k: v for k, v in cfg.__dict__.items() if k != "leg_jitter"})
    assert config_hash(moved.__dict__) != config_hash(cfg.__dict__)
    generate_dataset(cfg, tmp_path / "plain", [0])
    generate_dataset(moved, tmp_path / "moved", [0])
    with h5py.File(tmp_path / "plain" / "shard_00000.h5") as a, h5py.File(tmp_path / "moved" / "shard_00000.h5") as b:
        assert "leg_jitter" not in a.attrs and b.attrs["leg_jitter"] == 0.8
        ja, jb = a["joints_cam"][:], b["joints_cam"][:]
        assert ja.shape == jb.shape
        from rgbddog.body.skeleton import JOINT_INDEX
        paw = JOINT_INDEX["lToe"]
        assert np.abs((ja[:, paw] - ja[:, 0]) - (jb[:, paw] - jb[:, 0])).max() > 0.01     # a hind paw moved
        np.testing.assert_allclose(ja[:, JOINT_INDEX["head"]] - ja[:, 0], jb[:, JOINT_INDEX["head"]] - jb[:, 0],
                                   atol=1e-5)                                           # the head did not
    for bad in (-0.1, 2.0, "big", True):
        with pytest.raises(InputError, match="leg_jitter"):
            DatasetConfig(**(cfg.__dict__ | {"leg_jitter": bad})).validate()


def test_each_unit_draws_its_sensor_and_noise(tmp_path):
    import h5py
    from rgbddog.data.dataset import config_hash
    cfg = DatasetConfig(**(SMALL | {"actions": ("walk", "sit", "trot", "walk"), "mirror": False, "crop_size": 64,
                                    "test_actions": ()})).validate()
    mixed = DatasetConfig(**(cfg.__dict__ | {"sensors": ("kinect_v2", "azure_kinect", "realsense_d435"),
                                             "noises": ("none", "kinect_v2")})).validate()
    assert config_hash(cfg.__dict__) == config_hash(cfg.__dict__ | {"sensors": [], "noises": []})
    generate_dataset(mixed, tmp_path, list(range(4)))
    seen = set()
    for p in sorted(tmp_path.glob("shard_*.h5")):
        with h5py.File(p) as h:
            seen.add((json.loads(h.attrs["intrinsics"])["width"], h.attrs["noise"]))
    assert len({w for w, _ in seen}) >= 2 and {n for _, n in seen} <= {"none", "kinect_v2"}
    with pytest.raises(InputError, match="unknown sensor 'kinect_v9'"):
        DatasetConfig(**(cfg.__dict__ | {"sensors": ("kinect_v9",)})).validate()
    with pytest.raises(InputError, match="got 'fog'"):
        DatasetConfig(**(cfg.__dict__ | {"noises": ("fog",)})).validate()


def test_anatomy_2_is_opt_in_and_checked(tmp_path):
    """"anatomy": 2 builds our dogs with the revised generator (docs/anatomy.md); absent or 1, a config and its
    hash are as before the field existed (hashes computed with the code of ec679d2)."""
    from rgbddog.body.params import preset, random_params
    from rgbddog.data.dataset import _dog_params, config_hash
    cfg = DatasetConfig(**SMALL).validate()
    assert cfg.anatomy == 1 and config_hash(cfg.__dict__) == "42b59d17f9453b98"
    assert config_hash({k: v for k, v in cfg.__dict__.items() if k != "anatomy"}) == "42b59d17f9453b98"
    rand = DatasetConfig(**(SMALL | {"random_dogs": 3, "anatomy": 1})).validate()
    assert config_hash(rand.__dict__) == "973f826b3b834b2d"
    path = tmp_path / "v2.json"
    path.write_text(json.dumps(SMALL | {"random_dogs": 3, "anatomy": 2}))
    v2 = DatasetConfig.from_file(path)
    assert v2.anatomy == 2 and config_hash(v2.__dict__) != config_hash(rand.__dict__)
    assert _dog_params("jack_russell", 2) == preset("jack_russell", 2) != preset("jack_russell")
    assert _dog_params("random:1", 2) == random_params(1, anatomy=2)
    for bad in (0, 3, 1.5, "2", True):
        with pytest.raises(InputError, match=r"anatomy must be 1 .* or 2"):
            DatasetConfig(**(SMALL | {"anatomy": bad})).validate()
