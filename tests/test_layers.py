"""The package's layers run one way: each module imports only its own layer and those before it, and no two
files import each other (function-level imports included).  Long functions say why they are long."""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent / "flexdesign"
LAYERS = [
    {"flexdesign", "errors", "units", "memory", "reference_data", "progress", "paths"},
    {"materials", "drives"},
    {"inputs"},
    {"fe"},
    {"io"},
    {"formulas"},
    {"geometry"},
    {"analysis"},
    {"rom"},
    {"sim"},
    {"pipeline"},
    {"report"},
    {"studies"},
    {"schemas", "cli", "api", "__main__"},
]
LAYER_OF = {name: k for k, names in enumerate(LAYERS) for name in names}
LONG = 60  # lines


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        yield name, path


def _imports(name: str, path: pathlib.Path) -> set[str]:
    """Every flexdesign module ``name`` imports, anywhere in the file."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    if name == "flexdesign":  # the package's lazy facade (its __getattr__ reaches the top layer's api): not a
        tree.body = [n for n in tree.body if not (isinstance(n, ast.FunctionDef) and n.name == "__getattr__")]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("flexdesign")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if not module.startswith("flexdesign"):
                continue
            for a in node.names:
                candidate = f"{module}.{a.name}"
                as_file = ROOT.parent / (candidate.replace(".", "/") + ".py")
                as_package = ROOT.parent / candidate.replace(".", "/")
                out.add(candidate if as_file.exists() or as_package.is_dir() else module)
    return out - {name}


def _layer(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "flexdesign"
    return LAYER_OF[top]


GRAPH = {name: _imports(name, path) for name, path in _modules()}


def test_every_module_has_a_layer():
    unknown = sorted({name.split(".")[1] for name in GRAPH if "." in name} - set(LAYER_OF))
    assert not unknown, f"modules outside the layer table: {unknown}"


def test_no_upward_import():
    upward = [f"{name} -> {dep}" for name, deps in GRAPH.items() for dep in deps if _layer(dep) > _layer(name)]
    assert not upward, "imports against the layers:\n" + "\n".join(sorted(upward))


def test_no_circle_between_files():
    """A depth-first search for a cycle in the file graph (a package's __init__ re-exporting its own modules
    is the package, not a circle)."""
    files = {name for name in GRAPH}
    edges = {name: {d for d in deps if d in files and not name.startswith(d + ".")} for name, deps in GRAPH.items()}
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in edges[n]:
            if state.get(m) == 1:
                cycles.append(" -> ".join(stack[stack.index(m):] + [m]))
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(edges):
        if n not in state:
            visit(n)
    assert not cycles, "import circles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("name,path", list(_modules()), ids=lambda v: v if isinstance(v, str) else "")
def test_long_functions_say_why(name, path):
    """A function over 60 lines carries a comment saying why (``# long: ...``)."""
    text = path.read_text()
    lines = text.splitlines()
    bad = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            body = "\n".join(lines[node.lineno - 1:node.end_lineno])
            if length > LONG and "# long:" not in body:
                bad.append(f"{node.name} ({length} lines)")
    assert not bad, f"{name}: " + ", ".join(bad)


def test_the_key_reference_is_current():
    """docs/reference.md is `flexdesign schema --markdown` (regenerate it after changing a declaration)."""
    from flexdesign.schemas import reference_markdown

    shipped = (ROOT.parent / "docs" / "reference.md").read_text()
    assert shipped.strip() == reference_markdown().strip(), "regenerate: flexdesign schema --markdown > docs/reference.md"
