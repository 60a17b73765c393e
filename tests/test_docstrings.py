"""Every public function and class of the package has a docstring (as python-control checks)."""

import importlib
import inspect
import pkgutil

import pytest

import nftsm

OPTIONAL = {"nftsm.simulation.mujoco", "nftsm.outputs.mcap"}
MODULES = sorted(
    m.name for m in pkgutil.walk_packages(nftsm.__path__, "nftsm.") if m.name not in OPTIONAL
)


@pytest.mark.parametrize("module_name", MODULES)
def test_public_objects_have_docstrings(module_name):
    module = importlib.import_module(module_name)
    assert module.__doc__ and module.__doc__.strip(), f"{module_name} has no module docstring"
    missing = []
    for name, obj in vars(module).items():
        if name.startswith("_"):
            continue
        target = getattr(obj, "py_func", obj)  # numba dispatchers keep the Python function
        if not (inspect.isfunction(target) or inspect.isclass(target)):
            continue
        if getattr(target, "__module__", None) != module_name:
            continue
        if not (target.__doc__ and target.__doc__.strip()):
            missing.append(name)
    assert not missing, f"{module_name}: no docstring on {missing}"
