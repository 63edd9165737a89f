"""The code's structure holds what the architecture promises: no private names across modules,
computation never imports presentation, no module grown past the size a reader can hold."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "remus_control"
#: Modules that present results (figures, pages, the command line); computation must not import them.
PRESENTATION = ("remus_control.report", "remus_control.cli", "remus_control.commands")


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        yield name, path, ast.parse(path.read_text())


def _imports(name: str, tree: ast.AST):
    """(imported module, imported names) of every import, relative imports resolved."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                is_pkg = (PACKAGE.parent / Path(*base) / "__init__.py").exists()
                base = base if is_pkg else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            yield module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []


def test_no_module_imports_a_private_name_of_another():
    bad = []
    for name, _path, tree in _modules():
        for module, names in _imports(name, tree):
            if module.startswith("remus_control") and module != name:
                bad += [f"{name} imports {module}.{n}" for n in names if n.startswith("_") and not n.startswith("__")]
    assert not bad, bad


def test_computation_never_imports_presentation():
    bad = []
    for name, _path, tree in _modules():
        if name.startswith(PRESENTATION):
            continue
        for module, _names in _imports(name, tree):
            if module.startswith(PRESENTATION):
                bad.append(f"{name} imports {module}")
    assert not bad, bad


def test_no_module_over_about_400_lines():
    sizes = {name: len(path.read_text().splitlines()) for name, path, _ in _modules()}
    assert max(sizes.values()) <= 450, sorted(sizes.items(), key=lambda kv: -kv[1])[:3]
