"""The shipped models resolve as package data (so a wheel has them), and the environment overrides them."""
import tomllib
from fnmatch import fnmatch
from pathlib import Path

from rgbddog import shipped

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_files_are_package_data():
    for path in (shipped.network_path(), shipped.prior_path(), shipped.shape_model_path(),
                 shipped.asset_path(shipped.TEMPLATE_MESH)):
        assert path.is_file() and path.parent.name == "assets", path
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["rgbddog"]
    assets = ROOT / "src" / "rgbddog" / "assets"
    missing = [p.name for p in assets.iterdir() if not any(fnmatch(f"assets/{p.name}", pat) for pat in patterns)]
    assert not missing, f"not in pyproject's package-data, so not in the wheel: {missing}"


def test_environment_overrides(monkeypatch, tmp_path):
    monkeypatch.setenv("RGBDDOG_MODEL", str(tmp_path / "m.safetensors"))
    monkeypatch.setenv("RGBDDOG_PRIOR", str(tmp_path / "p.npz"))
    monkeypatch.setenv("RGBDDOG_SHAPE_MODEL", str(tmp_path / "s.npz"))
    assert shipped.network_path() == tmp_path / "m.safetensors"
    assert shipped.prior_path() == tmp_path / "p.npz" and shipped.shape_model_path() == tmp_path / "s.npz"
