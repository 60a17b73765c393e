"""The package's shape: layers import without cycles, and public names stay what they are."""

import ast
from pathlib import Path

import nftsm

PACKAGE = Path(nftsm.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _top_level_imports(path: Path) -> set[str]:
    """Modules of nftsm imported when ``path`` is imported (module level, not inside functions)."""
    tree = ast.parse(path.read_text())
    found = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("nftsm") and node.level == 0:
            found.add(node.module)
            for alias in node.names:  # ``from nftsm.kernel import layout``
                candidate = f"{node.module}.{alias.name}"
                if (PACKAGE.parent / Path(*candidate.split("."))).with_suffix(".py").exists():
                    found.add(candidate)
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("nftsm")}
    return found


def test_no_import_cycles():
    graph = {_module_name(p): _top_level_imports(p) for p in PACKAGE.rglob("*.py")}

    def visit(module, trail):
        if module in trail:
            cycle = trail[trail.index(module):] + [module]
            raise AssertionError("import cycle: " + " -> ".join(cycle))
        for imported in graph.get(module, ()):
            if imported != module and not module.startswith(imported + "."):  # a package's own __init__
                visit(imported, trail + [module])

    for module in graph:
        visit(module, [])


def test_public_names_stay_what_they_are_after_their_modules_are_imported():
    import importlib
    import pkgutil

    before = {name: getattr(nftsm, name) for name in nftsm.__all__}
    for info in pkgutil.walk_packages(nftsm.__path__, "nftsm."):
        if info.name.endswith(("mujoco", "mcap", "gym")):
            continue
        importlib.import_module(info.name)
    for name, value in before.items():
        assert getattr(nftsm, name) is value, name
    assert callable(nftsm.simulate) and callable(nftsm.compare)


def test_a_single_run_imports_no_scipy_integrate_or_special():
    """``nftsm run`` of a shipped scenario needs neither (0.3 s of imports in a fresh process):
    the settling-time bounds import them when they are called."""
    import subprocess
    import sys

    code = ("import sys; from nftsm import load_scenario, simulate; simulate(load_scenario('paper-sine', "
            "{'simulation.duration': 0.1})); print(sorted(m for m in ('scipy.integrate', 'scipy.special') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert out.strip() == "[]"
