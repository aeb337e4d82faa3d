import numpy as np
import pytest

from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.prior.pose_prior import load_prior


def test_prior_train_cli(tmp_path, capsys):
    for a in ("walk", "sit"):
        main(["motion", "generate", a, "--dog", "beagle", "--seconds", "1.5", "--out", str(tmp_path / f"{a}.bvh")])
    out = tmp_path / "prior.npz"
    main(["prior", "train", "--motions", str(tmp_path / "walk.bvh"), "--motions", str(tmp_path / "sit.bvh"),
          "--out", str(out), "--iters", "60"])
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "distinct poses" in line and "mm" in line
    assert np.isfinite(load_prior(out).rows).all()
    # bad input: exit code 2 and a one-line "error: ..." on stderr (main() turns InputError into that)
    with pytest.raises(SystemExit) as e:
        main(["prior", "train", "--motions", str(tmp_path / "walk.bvh"), "--out", str(tmp_path / "p.pkl")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and not (tmp_path / "p.pkl").exists()
    assert len(err.splitlines()) == 1 and err.startswith("error: --out ") and ".npz" in err, err
    # a corrupt prior file: the library raises InputError, the CLI reports it the same way
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(InputError, match="corrupt"):
        load_prior(tmp_path / "bad.npz")
    with pytest.raises(SystemExit) as e:
        main(["prior", "samples", "--prior", str(tmp_path / "bad.npz"), "--out", str(tmp_path / "s.png")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and not (tmp_path / "s.png").exists()
    assert len(err.splitlines()) == 1 and err.startswith("error: pose prior ") and "corrupt" in err, err
