"""Imports point one way (issue 12): an AST walk over ``src/hmas`` fails on any upward import.

Layers, lowest first (a module may import its own layer and the layers below it)::

    0 errors, hmas (the package root: version only)
    1 geometry
    2 rigidity, models
    3 sensing
    4 estimation, control
    5 sim
    6 campaign, interop, envs  (generic infrastructure: runner/store, plant adapters, bridges,
                               Gymnasium/PettingZoo environments)
    7 scenarios                (the experiments)
    8 report                   (evaluates the experiments' rows, renders the report)
    9 cli, bench, doctor       (the command line and orchestration)

Every import counts, including those inside functions (lazy imports of optional extras).
The test also checks that no module selects a matplotlib backend.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "hmas"

LAYERS: dict[str, int] = {
    "errors": 0, "": 0,
    "geometry": 1,
    "rigidity": 2, "models": 2,
    "sensing": 3,
    "estimation": 4, "control": 4,
    "sim": 5,
    "campaign": 6, "interop": 6, "envs": 6,
    "scenarios": 7,
    "report": 8,
    "cli": 9, "bench": 9, "doctor": 9, "__main__": 9,
}


def _top(module: str) -> str:
    """``hmas.x.y`` -> ``x`` (``""`` for ``hmas`` itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, absolute module)`` of every ``hmas`` import in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    me = _module_name(path)
    pkg = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "hmas"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] == "hmas":
                out.append((node.lineno, mod))
    return out


def _sources() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


def test_every_top_level_package_has_a_layer():
    tops = {_top(_module_name(p)) for p in _sources()}
    missing = sorted(t for t in tops if t not in LAYERS)
    assert not missing, f"give these packages a layer in LAYERS: {missing}"


def test_no_upward_import():
    bad = []
    for path in _sources():
        me = _top(_module_name(path))
        for line, mod in _imports(path):
            dst = _top(mod)
            if dst not in LAYERS:
                bad.append(f"{path.relative_to(SRC)}:{line} imports unknown package {mod}")
            elif LAYERS[dst] > LAYERS[me]:
                bad.append(f"{path.relative_to(SRC)}:{line} ({me}, layer {LAYERS[me]}) imports "
                           f"{mod} ({dst}, layer {LAYERS[dst]})")
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_the_walk_sees_lazy_and_relative_imports(tmp_path):
    """The checker itself: a function-level import and a relative import are both found."""
    pkg = SRC / "control"
    probe = pkg / "_layer_probe_tmp.py"
    probe.write_text("def f():\n    from hmas.report import build\n    from ..sim import engine\n",
                     encoding="utf-8")
    try:
        found = {m for _, m in _imports(probe)}
    finally:
        probe.unlink()
    assert found == {"hmas.report", "hmas.sim"}


@pytest.mark.parametrize("needle", ["matplotlib.use(", "mpl.use("])
def test_library_code_selects_no_matplotlib_backend(needle):
    hits = [str(p.relative_to(SRC)) for p in _sources()
            if needle in p.read_text(encoding="utf-8")]
    assert not hits, f"library modules select a matplotlib backend: {hits}"
