"""The architecture's rules, checked on the source (issue 11): the layers stay apart, the contact law is
applied in one pair sweep and one wall sweep, and functions stay short enough to read.

- `simshear.core` and `simshear.scenes` import nothing from `simshear.analysis` (the analysis reads run
  files; what a scene measures while it runs lives in `simshear.measure`);
- the pair law (`contacts.pair_contact`) is called only by `pairs.pair_sweep`, the wall law
  (`walls.wall_law`) only by `walls.wall_sweep`, the rolling spring (`contacts.rolling_contact`) only
  by these two: the serial step, the parallel step and the contact evaluation all go through them;
- no function in `simshear/` is longer than 120 lines, except the numba kernels (`@njit`), whose hot
  loops are kept whole on purpose; `core/loop.py` stays under 600 lines;
- no index constants of the kernels' arrays outside `simshear.core` (names like P_DT, I_STEP, E_FRICTION).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "simshear"
SOURCES = sorted(PKG.rglob("*.py"))


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _imports(tree: ast.Module) -> set[str]:
    out = set()
    for node in ast.walk(tree):  # also the imports inside functions
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def _is_kernel(fn: ast.FunctionDef) -> bool:
    return any("njit" in ast.unparse(d) for d in fn.decorator_list)


@pytest.mark.parametrize("layer", ["core", "scenes"])
def test_core_and_scenes_do_not_import_the_analysis(layer):
    bad = {
        str(p.relative_to(PKG)): sorted(m for m in _imports(_tree(p)) if m.startswith("simshear.analysis"))
        for p in (PKG / layer).rglob("*.py")
    }
    assert not {k: v for k, v in bad.items() if v}


def _callers(name: str) -> set[str]:
    """(module, function) pairs that call `name`."""
    out = set()
    for p in SOURCES:
        for fn in ast.walk(_tree(p)):
            if isinstance(fn, ast.FunctionDef):
                for node in ast.walk(fn):
                    if isinstance(node, ast.Call) and getattr(node.func, "id", None) == name:
                        out.add(f"{p.relative_to(PKG)}:{fn.name}")
    return out


def test_one_pair_sweep_and_one_wall_sweep_apply_the_contact_law():
    assert _callers("pair_contact") == {"core/pairs.py:pair_sweep"}
    assert _callers("wall_law") == {"core/walls.py:wall_sweep"}
    assert _callers("linear_contact") == {"core/contacts.py:pair_contact", "core/walls.py:wall_law"}
    assert _callers("rolling_contact") == {"core/pairs.py:pair_sweep", "core/walls.py:wall_sweep"}
    sweeps = _callers("pair_sweep") | _callers("wall_sweep")
    assert sweeps == {"core/loop.py:_chunk_step"}, sweeps  # serial, parallel and evaluation all go here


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
