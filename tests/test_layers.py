"""The package is layered without cycles: a module may import only from its own layer or lower ones.
Every import counts, function-level ones included (parsed from the source, nothing is imported)."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "rgbddog"

# lowest first; modules of one layer may import each other (within a subpackage, say)
LAYERS = (
    ("errors", "version"),
    ("files", "shipped", "npz", "framestore"),
    ("camera",),
    ("body",),
    ("io",),
    ("segment",),
    ("motion",),
    ("render",),
    ("data",),
    ("eval",),
    ("net",),
    ("prior",),
    ("refine",),
    ("gait",),
    ("viz",),
    ("pipeline",),
    ("cli", "__main__"),
)
RANK = {name: k for k, names in enumerate(LAYERS) for name in names}


def _unit(module: str) -> str:
    """'rgbddog.net.infer' -> 'net'; 'rgbddog' itself -> '__init__'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path):
    """(line, imported rgbddog module) for every import in a file, relative ones resolved."""
    module = ".".join(("rgbddog",) + path.relative_to(PACKAGE).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    if path.name == "__init__.py":
        module = package
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "rgbddog":
                    yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "rgbddog":
                continue
            if target == "rgbddog" or node.module is None:   # `from . import x`: x may be a submodule
                for a in node.names:
                    yield node.lineno, f"{target}.{a.name}"
            else:
                yield node.lineno, target


def test_every_unit_has_a_layer():
    units = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == ".py" and p.name != "__init__.py") or (p.is_dir() and (p / "__init__.py").is_file())}
    assert units <= set(RANK), f"give these a layer in LAYERS: {sorted(units - set(RANK))}"


def test_no_import_goes_up_a_layer():
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        unit = _unit(".".join(("rgbddog",) + path.relative_to(PACKAGE).with_suffix("").parts))
        if unit == "__init__":          # rgbddog/__init__.py re-exports the pipeline lazily: the top of the stack
            continue
        for line, target in _imports(path):
            dep = _unit(target)
            if dep != "__init__" and RANK[dep] > RANK[unit]:
                bad.append(f"{path.relative_to(PACKAGE)}:{line} ({unit}) imports {target} ({dep})")
    assert not bad, "imports from a higher layer:\n" + "\n".join(bad)


def test_the_checker_sees_relative_and_function_level_imports(tmp_path, monkeypatch):
    fake = tmp_path / "rgbddog" / "body"
    fake.mkdir(parents=True)
    (fake / "x.py").write_text("def f():\n    from ..refine.fit import FitResult\n    from . import dog\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", tmp_path / "rgbddog")
    assert [t for _, t in _imports(fake / "x.py")] == ["rgbddog.refine.fit", "rgbddog.body.dog"]
