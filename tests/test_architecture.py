"""The package's shape: import layers without cycles, no reach into other modules'
private names, classes and functions of readable size, one driver and a model per
mode that keeps the model protocol."""

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest

import taichi_mr as tm
from taichi_mr.models import MODELS
from taichi_mr.models.fitted import FittedModel, fitted_body
from taichi_mr.models.protocol import LINE_VIEWS, VORTICITY_VIEWS, Model
from taichi_mr.scenes.loader import list_scenes

PACKAGE = Path(tm.__file__).resolve().parent

# The import order of docs/architecture.md, lowest first: a module may import from its
# own layer and the layers before it, never from a later one.
LAYERS = [
    ["errors", "versions", "backend", "timing", "parallel.world"],
    ["kernels"],
    ["lattice", "bodies.geometry"],
    ["scenes"],
    ["operators", "stepping", "diagnostics"],
    ["velocity"],
    ["parallel"],
    ["bodies"],
    ["multiresolution"],
    ["models"],
    ["io.files", "io.checkpoint"],
    ["simulation"],
    ["io"],
    ["studies"],
    ["cli"],
    ["__init__", "__main__"],
]
# Functions that build Taichi kernels (their kernels are closures) may be longer.
KERNEL_FACTORIES = {"TransferKernels.__init__", "InterlevelKernels.__init__"}
LONGEST_CLASS, LONGEST_FUNCTION = 400, 80


def modules():
    """(dotted name relative to the package, whether it is a package, parsed tree) of
    every module; the package's own ``__init__`` is named "__init__"."""
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        is_package = parts[-1] == "__init__"
        name = ".".join(parts[:-1] if is_package and len(parts) > 1 else parts)
        yield name, is_package, ast.parse(path.read_text(), filename=str(path))


def layer(name: str) -> int:
    """The layer of a module: that of the longest prefix named in LAYERS."""
    parts = name.split(".")
    for length in range(len(parts), 0, -1):
        prefix = ".".join(parts[:length])
        for n, members in enumerate(LAYERS):
            if prefix in members:
                return n
    raise AssertionError(f"module {name!r} is in no layer of LAYERS")


def imported(name: str, is_package: bool, tree) -> set:
    """The package modules a module imports (anywhere in it), as dotted names."""
    here = [] if name == "__init__" else name.split(".")
    package = here if is_package else here[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if not (node.module or "").startswith("taichi_mr"):
                    continue
                parts = node.module.split(".")[1:]
            else:
                parts = package[:len(package) - (node.level - 1)] \
                    + (node.module.split(".") if node.module else [])
            for alias in node.names:
                candidate = ".".join(parts + [alias.name])
                out.add(candidate if _is_module(candidate) else ".".join(parts))
        elif isinstance(node, ast.Import):
            out |= {alias.name.removeprefix("taichi_mr.") for alias in node.names
                    if alias.name.startswith("taichi_mr.")}
    return {m for m in out if m and m != name}


def _is_module(dotted: str) -> bool:
    path = PACKAGE.joinpath(*dotted.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


GRAPH = {name: imported(name, is_package, tree) for name, is_package, tree in modules()}


def test_no_module_imports_from_a_later_layer():
    upward = [f"{name} imports {target}" for name, targets in GRAPH.items()
              for target in targets if layer(target) > layer(name)]
    assert not upward, upward


def test_the_imports_have_no_cycle():
    state = {}

    def visit(name, path):
        if state.get(name) == "open":
            return path[path.index(name):] + [name]
        if state.get(name) == "done":
            return None
        state[name] = "open"
        for target in sorted(GRAPH.get(name, ())):
            if target in GRAPH:
                cycle = visit(target, path + [name])
                if cycle:
                    return cycle
        state[name] = "done"
        return None

    for name in sorted(GRAPH):
        cycle = visit(name, [])
        assert cycle is None, " -> ".join(cycle)


def _defined_names(tree) -> set:
    """Every name a module defines: functions, classes, attributes set on anything."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
    return names


def test_no_module_touches_a_private_name_of_another():
    """No ``x._name`` (x not self or cls) nor ``from m import _name`` for a private
    name the module does not define itself."""
    found = []
    for name, _, tree in modules():
        own = _defined_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute):
                if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                    continue        # a class's own and inherited members
                attr = node.attr
                private = attr.startswith("_") and not attr.startswith("__")
                if private and attr not in own:
                    found.append(f"{name}:{node.lineno} .{attr}")
            elif isinstance(node, ast.ImportFrom):
                found += [f"{name}:{node.lineno} imports {alias.name}" for alias in node.names
                          if alias.name.startswith("_") and not alias.name.startswith("__")]
    assert not found, found


def _spans(tree, prefix=""):
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            qualified = f"{prefix}{node.name}"
            yield node, qualified, node.end_lineno - node.lineno + 1
            if isinstance(node, ast.ClassDef):
                yield from _spans(node, qualified + ".")


def test_classes_and_functions_are_of_readable_size():
    long = []
    for name, _, tree in modules():
        for node, qualified, lines in _spans(tree):
            if isinstance(node, ast.ClassDef) and lines > LONGEST_CLASS:
                long.append(f"class {name}.{qualified}: {lines} lines")
            if isinstance(node, ast.FunctionDef) and lines > LONGEST_FUNCTION \
                    and qualified not in KERNEL_FACTORIES:
                long.append(f"function {name}.{qualified}: {lines} lines")
    assert not long, long


# Small versions of the built-in scenes, on lattices the rest of the suite builds too:
# every new lattice shape is a Taichi tree the process keeps (see taichi_mr.backend).
SMALL = {
    "burgers-agm": {},
    "cylinder-re40": {"discretization.h": 0.125, "multiresolution.levels": 2,
                      "discretization.block": 8, "domain.capacity": 256},
    "cylinder-re100": {"discretization.h": 0.125, "multiresolution.levels": 2,
                       "discretization.block": 8, "domain.capacity": 256},
    "cylinder-re550": {"discretization.h": 0.0625},
    "cylinder-polar-re550": {"body.0.polar_radii": 33, "body.0.polar_angles": 128,
                             "domain.capacity": 256, "discretization.block": 8},
    "cylinder-re3000": {"discretization.h": 0.125, "multiresolution.levels": 2,
                        "discretization.block": 8, "domain.capacity": 256},
    "cylinder-re9500": {"discretization.h": 0.125, "multiresolution.levels": 2,
                        "discretization.block": 8, "domain.capacity": 256},
    "elliptical-vortex": {"discretization.h": 0.1},
    "elliptical-vortex-quartic": {"discretization.h": 0.1},
    "elliptical-vortex-amr": {"discretization.h": 0.04, "multiresolution.levels": 2,
                              "discretization.block": 8, "domain.capacity": 256},
    "elliptical-vortex-agm": {"discretization.h": 0.15, "velocity.solver": "direct",
                              "multiresolution.agm.cells": 8},
    "lamb-oseen": {"discretization.h": 0.1},
    "lamb-oseen-mapped": {"discretization.h": 3 / 32},
    "perlman": {"discretization.h": 0.1},
    "taylor-green": {"discretization.h": 2 * 3.141592653589793 / 16},
}


def test_every_builtin_scene_has_a_small_version_here():
    assert set(SMALL) == {name for name, _ in list_scenes()}


# the fitted model's runs are behind the slow marker (tests/bodies/test_fitted.py says why)
FITTED_SLOW = pytest.mark.slow


@pytest.mark.parametrize("scene", [pytest.param(name, marks=FITTED_SLOW) if "polar" in name
                                   else name for name in sorted(SMALL)])
def test_every_builtin_scene_runs_on_the_one_driver(scene):
    loaded = tm.load_scene(scene, SMALL[scene])
    expected = FittedModel if fitted_body(loaded) else \
        MODELS[loaded.get("flow.equation"), loaded.get("multiresolution.mode")]
    with tm.Simulation(loaded) as sim:
        assert type(sim) is tm.Simulation
        assert type(sim.model) is expected


PROTOCOL = [name for name in dir(Model) if not name.startswith("_")
            and callable(getattr(Model, name, None))]
# A built-in scene of each (equation, mode), small.
OF_MODE = {("vorticity", "uniform"): "perlman", ("vorticity", "amr"): "elliptical-vortex-amr",
           ("vorticity", "mapped"): "lamb-oseen-mapped",
           ("vorticity", "agm"): "elliptical-vortex-agm",
           ("burgers", "uniform"): "burgers-agm", ("burgers", "agm"): "burgers-agm"}


# Each model class, with a small built-in scene that runs it and the overrides it needs.
CASES = {"-".join(key): (MODELS[key], OF_MODE[key], {"multiresolution.mode": key[1]})
         for key in MODELS}
CASES["vorticity-uniform-fitted"] = (FittedModel, "cylinder-polar-re550", {})


@pytest.mark.parametrize("case", [pytest.param(case, marks=FITTED_SLOW) if "fitted" in case
                                  else case for case in sorted(CASES)])
def test_every_registered_model_keeps_the_protocol(case):
    """Each model class has the protocol's methods with its parameters, and a model built
    from a small scene of its mode answers them: a step through rate and advance, a
    state that restores into a second model and gives the same diagnostics."""
    cls, name, overrides = CASES[case]
    scene = tm.load_scene(name, {**SMALL[name], **overrides})
    for name in PROTOCOL:
        method = getattr(cls, name, None)
        assert callable(method), f"{cls.__name__} has no {name}()"
        assert list(inspect.signature(method).parameters)[1:] == \
            list(inspect.signature(getattr(Model, name)).parameters)[1:], name
    views = LINE_VIEWS if cls.dimension == 1 else VORTICITY_VIEWS
    assert all(callable(getattr(cls, view, None)) for view in views), views
    with tm.Simulation(scene) as sim:
        model = sim.model
        assert isinstance(model, Model) and model.dimension in (1, 2)
        rate = model.rate()
        assert rate > 0 and np.isfinite(rate)
        model.advance(1e-3)
        assert model.is_finite() and model.particle_count() > 0
        state, diagnostics = model.state(), model.diagnostics()
    with tm.Simulation(scene) as twin:
        twin.model.restore(state)
        assert twin.model.diagnostics() == pytest.approx(diagnostics, nan_ok=True,
                                                         rel=1e-12, abs=1e-14)
