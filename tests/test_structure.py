"""The code's structure holds what the architecture promises: no private names across modules,
computation never imports presentation, no module grown past the size a reader can hold."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "remus_control"
#: Modules that present results (figures, pages, the command line); computation must not import them.
PRESENTATION = ("remus_control.report", "remus_control.cli", "remus_control.commands", "remus_control.__main__")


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


HEAVY = ("control", "scipy.signal", "scipy.stats", "matplotlib", "matplotlib.pyplot", "casadi")


@pytest.mark.parametrize(
    ("statement", "allowed"),
    [
        ("import remus_control", ()),
        ("import remus_control.cli", ()),
        ("from remus_control import load_vehicle", ("casadi",)),
        ("from remus_control.trim import trim", ("casadi",)),
        # the campaign API's names: a campaign pays for python-control when it builds its autopilot, not before
        ("from remus_control import verify, MonteCarlo, Scenario, CampaignResult", ("casadi",)),
        # reading a design (what a reused report needs) builds no model: no python-control
        *[
            (f"from remus_control.designs import load_design; load_design({str(f)!r})", ("casadi",))
            for f in sorted((Path(__file__).resolve().parents[1] / "designs").glob("*.toml"))
        ],
        # a sweep trims and reads the decoupled models' poles from the Jacobians: no python-control (issue 14)
        ("from remus_control import load_vehicle, sweep; sweep(load_vehicle(), [0.5, 1.0, 1.5])", ("casadi",)),
        ("from remus_control.cli import main; assert main(['sweep', '--speeds', '0.5:2:0.5']) == 0", ("casadi",)),
        # the linearize command prints the matrices and zeros of linearize() and decouple() without python-control
        *[
            (f"from remus_control.cli import main; assert main(['linearize', '--speed', '1.5', {f}]) == 0", ("casadi",))
            for f in ("'--subsystem', 'full'", "'--subsystem', 'pitch', '--format', 'json'")
        ],
        # python-control imports matplotlib.pyplot itself: whatever needs a StateSpace pays for it
        (
            "from remus_control import load_vehicle, trim; from remus_control.linearize import linearize; "
            "v = load_vehicle(); linearize(v, trim(v, 1.5))",
            ("casadi", "control", "scipy.signal", "scipy.stats", "matplotlib", "matplotlib.pyplot"),
        ),
    ],
)
def test_imports_load_only_what_they_use(statement, allowed):
    """Start-up: the package and the CLI import no numerics until a command needs them; trim needs casadi
    alone (python-control, which pulls scipy.signal, scipy.stats and matplotlib.pyplot, costs ~1 s)."""
    import subprocess
    import sys

    code = f"import sys; {statement}; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    loaded = set(filter(None, out.splitlines()[-1].split(",") if out else ()))  # the last line: a command prints before it
    assert loaded <= set(allowed), (statement, loaded - set(allowed))


def test_every_public_name_is_its_modules_own():
    """Each name in ``remus_control.__all__`` resolves (imported on first use) to the object its module defines,
    also once that module has been imported and set itself as the package's attribute; ``import remus_control.X as m``
    binds the module X but for the four the package documents as naming their function (a public name equal to
    a module's would bind the function: ``import remus_control.worst_case as wc`` did, briefly)."""
    import subprocess
    import sys

    code = (
        "import importlib, remus_control as rc\n"
        "from remus_control import _WHERE\n"
        "for name in rc.__all__:\n"
        "    mod = importlib.import_module('remus_control.' + _WHERE[name])\n"
        "    assert getattr(rc, name) is getattr(mod, name), name\n"
        "assert sorted(rc.__all__) == sorted(_WHERE), set(rc.__all__) ^ set(_WHERE)\n"
        "import pkgutil, types\n"
        "for info in pkgutil.iter_modules(rc.__path__):\n"  # `import remus_control.X as m` binds the module
        "    exec(f'import remus_control.{info.name} as m')\n"
        "    want = types.FunctionType if info.name in ('trim', 'simulate', 'linearize', 'sweep') else types.ModuleType\n"
        "    assert isinstance(m, want), (info.name, m)\n"
        "print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr[-2000:]
