"""The package's imports run one way, cli -> report/eval -> infer/train -> checkpoint ->
data -> config -> model -> envs -> the shared utilities, with no arrow back up: a module
may import its own layer or any below it, never one above."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "src" / "qantara"

# a module's layer is that of its longest listed prefix
LAYERS = [
    ("errors", "atomic", "provenance", "distributed", "normaliser", "timing"),
    ("envs",),
    ("model",),
    ("config",),
    ("data",),
    ("checkpoint", "hub"),
    ("train", "infer"),
    ("eval", "report"),
    ("demo", "cli", ""),  # "": the package's own __init__ (its public API)
]


def layer(module: str) -> int:
    best, rank = -1, None
    for i, names in enumerate(LAYERS):
        for n in names:
            if (module == n or module.startswith(n + ".") or n == "") and len(n) > best:
                best, rank = len(n), i
    return rank


def imports(path: Path) -> tuple[str, set[str]]:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    module = ".".join(p for p in parts if p != "__init__")
    package = parts[:-1]
    tree = ast.parse(path.read_text())
    typing_only = {  # `if TYPE_CHECKING:` imports are annotations, never run
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and getattr(block.test, "id", "") == "TYPE_CHECKING"
        for n in ast.walk(block)
    }
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom) and node.level:
            base = list(package[: len(package) - (node.level - 1)])
            if node.module:
                found.add(".".join(base + [node.module]))
            else:
                found |= {".".join(base + [a.name]) for a in node.names}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("qantara."):
            found.add(node.module.removeprefix("qantara."))
        elif isinstance(node, ast.Import):
            found |= {
                a.name.removeprefix("qantara.") for a in node.names if a.name.startswith("qantara.")
            }
    return module, found


def test_every_import_points_down_the_data_flow():
    up = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module, targets = imports(path)
        for t in targets:
            if layer(t) > layer(module):
                up.append(f"{module} (layer {layer(module)}) imports {t} (layer {layer(t)})")
    assert not up, "\n".join(up)


def test_the_layer_map_knows_every_module():
    for path in PACKAGE.rglob("*.py"):
        module, _ = imports(path)
        assert module == "" or layer(module) is not None, module
