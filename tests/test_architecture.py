"""The architecture's rules, checked on the source (issues 11 and 20): the layers stay apart, the contact
law is applied in one pair sweep and one wall sweep, and functions stay short enough to read.

- the layers of README "Architecture" (`LAYERS`, lowest first) import only what `ALLOWED` lists for
  them: no upward import (a test plants one in a copy of the package and sees it refused); an import
  under `if TYPE_CHECKING:` is a type, not a dependency, and is not counted;
- imports inside functions only where they keep an optional dependency optional (`OPTIONAL`), and in
  the entry points (`ENTRY_POINTS`: the package's lazy names, the command line, the Python API), which
  import each command's library when it is called, so that `import simshear`, `simshear analyze`,
  `render` and `export` never load numba (checked by running `analyze`) and the start-up window in
  which SIGTERM is answered by a plain exit stays short; those imports are the entry points' own and
  not counted as layers;
- no module imports a private name (`_x`) of another;
- `simshear.core` and `simshear.scenes` import nothing from `simshear.analysis` (the analysis reads run
  files; what a scene measures while it runs lives in `simshear.measure`);
- the contact model is applied in one place for pairs (`contacts.pair_contact`, called only by
  `pairs.pair_sweep`) and one for walls (`walls.wall_contact`, only by `walls.wall_sweep`), both through
  `contacts.contact_force`; the serial step, the parallel step and the contact evaluation all go
  through the two sweeps, which the loops call by address only;
- no jitted function takes more than 8 arguments; status codes are named, never bare numbers;
- no function in `simshear/` is longer than 120 lines, except the numba kernels (`@njit`), whose hot
  loops are kept whole on purpose; `core/loop.py` stays under 600 lines;
- no index constants of the kernels' arrays outside `simshear.core` (names like P_DT, I_STEP, E_FRICTION).
"""

from __future__ import annotations

import ast
import functools
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "simshear"
SOURCES = sorted(PKG.rglob("*.py"))

#: the layers of docs/explanation/architecture.md, lowest first: name -> the modules in it (a module
#: belongs to the layer of its longest matching prefix; `simshear` alone is the package itself, its
#: version)
LAYERS = {
    # the executors (local workers, SLURM, Dask) need nothing of simshear but errors and signals: the
    # sweep, the study and the analysis (`analyze -j N`) all run their tasks through them
    "base": ("simshear", "simshear.errors", "simshear.directions", "simshear.signals", "simshear.executors"),
    "core": ("simshear.core",),
    "arrays": ("simshear.state", "simshear.specimen", "simshear.measure"),
    "engine": ("simshear.engine",),
    "config": ("simshear.config",),
    "descriptions": ("simshear.scenes.registry", "simshear.scenes.facts"),
    "io": ("simshear.io",),
    "driver": ("simshear.driver",),
    "scenes": ("simshear.scenes",),
    "pictures": ("simshear.render",),
    "analysis": ("simshear.analysis",),
    "commands": (
        "simshear.runner",
        "simshear.plan",
        "simshear.sweep",
        "simshear.study",
        "simshear.progress",
        "simshear.api",
        "simshear.reference",
        "simshear.cli",
        "simshear.__main__",
    ),
}
_BELOW_DRIVER = {"base", "core", "arrays", "engine", "config", "io"}
#: what each layer may import (its own layer always)
ALLOWED = {
    "base": set(),
    "core": {"base"},
    "arrays": {"base"},
    "engine": {"base", "core", "arrays"},
    "config": {"base"},
    "descriptions": {"base", "config"},
    "io": {"base", "config", "descriptions"},
    "driver": _BELOW_DRIVER,
    "scenes": _BELOW_DRIVER | {"descriptions", "driver"},
    "pictures": {"base", "config", "descriptions", "io"},
    "analysis": {"base", "arrays", "config", "descriptions", "io", "pictures"},
    "commands": set(LAYERS) - {"commands"},
}
#: the optional dependencies (extras) that a function may import where it needs them
#: (fcntl and msvcrt: the platform's file lock, one of the two exists)
OPTIONAL = (
    "dask",
    "vtkmodules",
    "gsd",
    "imageio",
    "imageio_ffmpeg",
    "pandas",
    "xarray",
    "IPython",
    "fcntl",
    "msvcrt",
)
#: the entry points, which import each command's library in the function that calls it
ENTRY_POINTS = ("simshear", "simshear.cli", "simshear.api")


@functools.cache
def _tree(path: Path) -> ast.Module:
    """The parsed file (parsed once per session; the tests only read the trees)."""
    return ast.parse(path.read_text(), filename=str(path))


def _imports(tree: ast.Module) -> set[str]:
    out = set()
    for node in ast.walk(tree):  # also the imports inside functions
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def _module_name(root: Path, path: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _layer(module: str) -> str:
    """The layer of a module of simshear (its longest matching prefix in LAYERS)."""
    best, depth = None, -1
    for name, prefixes in LAYERS.items():
        for p in prefixes:
            inside = module == p or (p != "simshear" and module.startswith(p + "."))
            if inside and p.count(".") > depth:
                best, depth = name, p.count(".")
    if best is None:
        raise AssertionError(f"{module}: in no layer of LAYERS; add it to the table (and README)")
    return best


def _runtime_imports(tree: ast.Module, root: Path):
    """(line, imported simshear module, in a function) of every import that runs, with `from a import b`
    resolved to a.b where b is a module; the bodies of `if TYPE_CHECKING:` are skipped."""

    def target(base: str, name: str) -> str:
        sub = f"{base}.{name}"
        path = root.parent / Path(*sub.split("."))
        return sub if path.with_suffix(".py").exists() or (path / "__init__.py").exists() else base

    out = []

    def visit(node, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and ast.unparse(child.test) == "TYPE_CHECKING":
                for other in child.orelse:
                    visit(other, in_function)
                continue
            inner = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            if isinstance(child, ast.Import):
                out.extend((child.lineno, a.name, in_function) for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module and not child.level:
                out.extend(
                    (child.lineno, target(child.module, a.name), in_function, a.name) for a in child.names
                )
            visit(child, inner)

    visit(tree, False)
    return [(x[0], x[1], x[2], x[3] if len(x) > 3 else "") for x in out]


def layer_violations(root: Path = PKG) -> list[str]:
    """Every import of a simshear module that its layer may not make (`ALLOWED`), as text."""
    bad = []
    for path in sorted(root.rglob("*.py")):
        mod = _module_name(root, path)
        layer = _layer(mod)
        for line, imported, in_function, _ in _runtime_imports(_tree(path), root):
            if imported != "simshear" and not imported.startswith("simshear."):
                continue
            if in_function and mod in ENTRY_POINTS:
                continue
            to = _layer(imported)
            if to != layer and to not in ALLOWED[layer]:
                bad.append(f"{path.relative_to(root)}:{line}: {mod} ({layer}) imports {imported} ({to})")
    return bad


def test_every_import_follows_the_layer_table():
    assert not layer_violations()


def test_an_upward_import_planted_in_a_copy_of_the_package_is_refused(tmp_path):
    copy = tmp_path / "simshear"
    shutil.copytree(PKG, copy, ignore=shutil.ignore_patterns("__pycache__"))
    engine = copy / "engine.py"
    engine.write_text(engine.read_text() + "\nfrom simshear.driver import Driver  # planted\n")
    report = copy / "analysis" / "report.py"
    report.write_text(report.read_text() + "\n\ndef planted():\n    import simshear.scenes.simple_shear\n")
    found = layer_violations(copy)
    assert len(found) == 2, found
    assert any("simshear.engine (engine) imports simshear.driver (driver)" in f for f in found)
    assert any(
        "simshear.analysis.report (analysis) imports simshear.scenes.simple_shear (scenes)" in f
        for f in found
    )


def test_imports_inside_functions_keep_optional_dependencies_optional():
    bad = []
    for path in SOURCES:
        entry = _module_name(PKG, path) in ENTRY_POINTS
        for line, imported, in_function, _ in _runtime_imports(_tree(path), PKG):
            if not in_function or imported.split(".")[0] in OPTIONAL:
                continue
            if entry and imported.startswith("simshear"):
                continue
            bad.append(f"{path.relative_to(PKG)}:{line}: {imported}")
    assert not bad


def test_no_module_imports_a_private_name_of_another():
    bad = [
        f"{p.relative_to(PKG)}:{line}: {imported}.{name}"
        for p in SOURCES
        for line, imported, _, name in _runtime_imports(_tree(p), PKG)
        if name.startswith("_") and not name.startswith("__") and imported.startswith("simshear")
    ]
    assert not bad


def test_the_analysis_imports_no_numba_nor_the_engine(tiny_run, tmp_path):
    # `simshear analyze` of a run, in a fresh interpreter: neither numba nor the engine is loaded
    code = (
        "import sys; from simshear.cli import main; "
        f"rc = main(['analyze', {str(tiny_run)!r}, '-o', {str(tmp_path / 'an')!r}]); "
        "print(rc, 'numba' in sys.modules, 'simshear.engine' in sys.modules, 'simshear.driver' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-4:] == ["0", "False", "False", "False"], r.stdout
    imported = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import simshear.analysis.report"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "numba" not in imported.stderr and "simshear.engine" not in imported.stderr


def _is_kernel(fn: ast.FunctionDef) -> bool:
    return any("njit" in ast.unparse(d) for d in fn.decorator_list)


@pytest.mark.parametrize("layer", ["core", "scenes"])
def test_core_and_scenes_do_not_import_the_analysis(layer):
    bad = {
        str(p.relative_to(PKG)): sorted(m for m in _imports(_tree(p)) if m.startswith("simshear.analysis"))
        for p in (PKG / layer).rglob("*.py")
    }
    assert not {k: v for k, v in bad.items() if v}


@functools.cache
def _call_index() -> dict[str, frozenset[str]]:
    """name -> the "module:function" pairs of SOURCES that call it by that name (a nested function's
    calls count for it and for the functions around it)."""
    out: dict[str, set[str]] = {}
    for p in SOURCES:
        for fn in ast.walk(_tree(p)):
            if isinstance(fn, ast.FunctionDef):
                for node in ast.walk(fn):
                    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                        out.setdefault(node.func.id, set()).add(f"{p.relative_to(PKG)}:{fn.name}")
    return {k: frozenset(v) for k, v in out.items()}


def _callers(name: str) -> set[str]:
    """(module, function) pairs that call `name`."""
    return set(_call_index().get(name, ()))


def test_one_pair_sweep_and_one_wall_sweep_apply_the_contact_model():
    assert _callers("pair_contact") == {"core/pairs.py:pair_sweep"}
    assert _callers("wall_contact") == {"core/walls.py:wall_sweep"}
    assert _callers("contact_force") == {"core/contacts.py:pair_contact", "core/walls.py:wall_contact"}
    # the sub-models are reached through the slot functions of core/model.py, from the composition only
    for slot_fn in ("normal_force", "tangential_stiffness", "tangential_force", "damping_coefficients"):
        assert _callers(slot_fn) == {"core/contacts.py:contact_force"}, slot_fn
    assert _callers("rolling_moment") == {"core/contacts.py:contact_force"}
    # the loops reach the sweeps by address only (simshear.core.dispatch): nothing calls them by name;
    # calls by address are made by the loops and the two rebuilds (their shared rows and end)
    assert not (_callers("pair_sweep") | _callers("wall_sweep") | _callers("chunk"))
    assert not (_callers("build_rows") | _callers("finish_rebuild") | _callers("defer_rows"))
    assert {c.split(":")[0] for c in _callers("call")} == {"core/loop.py", "core/neighbors.py"}
    assert {c for c in _callers("call") if c.startswith("core/neighbors.py")} == {
        "core/neighbors.py:rebuild",
        "core/neighbors.py:rebuild_par",
    }


def _jitted(paths):
    for p in paths:
        for fn in ast.walk(_tree(p)):
            if isinstance(fn, ast.FunctionDef) and _is_kernel(fn):
                yield p, fn


def test_no_jitted_function_takes_more_than_eight_arguments():
    """Kernels take a few bundles (`simshear.core.layout`), helpers a few scalars or tuples of them."""
    core = sorted((PKG / "core").rglob("*.py"))
    wide = {
        f"{p.relative_to(PKG)}:{fn.name}": len(fn.args.args)
        for p, fn in _jitted(core)
        if len(fn.args.args) > 8
    }
    assert not wide
    # the sub-models' functions (plain Python, compiled inside the sweeps) too
    for sub in _registered_submodels():
        for name, f in sub.functions.items():
            assert f.__code__.co_argcount <= 8, (sub.slot, sub.name, name)


def _registered_submodels():
    from simshear.core import laws  # noqa: F401 (registers)
    from simshear.core.model import REGISTRY

    return [sub for slot in REGISTRY.values() for sub in slot.values()]


def test_status_codes_by_name():
    """No kernel returns or sets a status as a bare number (0 aside): the codes are simshear.core's names."""
    bad = []
    for p in sorted((PKG / "core").rglob("*.py")) + [PKG / "engine.py"]:
        for k, line in enumerate(p.read_text().splitlines(), 1):
            code = line.split("#")[0]
            if re.search(r"\b(status|st|st2)\s*=\s*[1-9](?![\d.eE])", code) or re.search(
                r"return\s+[1-9](?![\d.eE])", code
            ):
                bad.append(f"{p.relative_to(PKG)}:{k}: {line.strip()}")
            if re.search(r"NumericalError\(\s*[1-9]", code):
                bad.append(f"{p.relative_to(PKG)}:{k}: {line.strip()}")
    assert not bad


def test_no_long_functions_outside_the_kernels():
    long = []
    for p in SOURCES:
        for fn in ast.walk(_tree(p)):
            if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef) and not _is_kernel(fn):
                n = fn.end_lineno - fn.lineno + 1
                if n > 120:
                    long.append(f"{p.relative_to(PKG)}:{fn.name} ({n} lines)")
    assert not long
    assert len((PKG / "core" / "loop.py").read_text().splitlines()) < 600


def test_no_kernel_index_constants_outside_the_core():
    pattern = re.compile(r"\b[PIE]_[A-Z][A-Z0-9_]*\b")
    found = {
        str(p.relative_to(PKG)): sorted(set(pattern.findall(p.read_text())))
        for p in SOURCES
        if "core" not in p.relative_to(PKG).parts
    }
    assert not {k: v for k, v in found.items() if v}
