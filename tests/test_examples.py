"""Every script in ``examples/`` runs headless and succeeds (DESIGN.md habit 8).

Each example is started as a subprocess with this interpreter, ``MPLBACKEND=Agg`` and a
temporary working directory, without ``--out``: it must write into ``hmas-results/examples/``
there and leave ``examples/`` untouched (issue 19). A non-zero exit code FAILS the test (it is
not skipped); the only skip is an example that needs an optional extra (CasADi for the NMPC
examples) when that extra is not installed. Besides the exit code, each test checks that the
example printed what it computed and wrote its figure / store, so an example that silently
does nothing also fails. The examples are small on purpose: run one after the other from the
repository root on the shared 2-core machine (loaded by other jobs) the six without
tilting_nmpc took 1-45 s each, about 100 s together.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TIMEOUT_S = 180  # generous: the slowest example takes ~6 s alone, more on a loaded machine

# name -> (optional module it needs, file it must write, strings its output must contain)
CASES = {
    "rigidity_analysis": (None, "rigidity_analysis.png",
                          ["FLEXIBLE", "flexible motion 1", "RIGID", "after adding edge"]),
    "formation_sa_vs_ma": (None, "formation_sa_vs_ma.png", ["SA: t_s", "MA: t_s"]),
    "own_team": (None, "own_team.png", ["SA: settling time", "MA: settling time", "effort"]),
    "localize_target": (None, "localize_target.png", ["estimate p_t", "covariance", "J ="]),
    "tilting_nmpc": ("casadi", "tilting_nmpc.png", ["mean position error", "mean attitude"]),
    "landing_controller": ("casadi", "landing_controller.png", ["-> tracking", "landed at"]),
    "custom_campaign": (None, "custom_campaign.db",
                        ["40 runs, 20 computed", "identical after resume: True"]),
}


def test_every_example_is_covered():
    """A new script in examples/ must be added to CASES (so CI runs it)."""
    scripts = {p.stem for p in EXAMPLES.glob("*.py")}
    assert scripts == set(CASES), f"examples without a test or tests without an example: " \
        f"{sorted(scripts ^ set(CASES))}"


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``folder`` (relative path -> size, mtime in ns), ``__pycache__`` aside."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts}


def _run(name: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py"), *args],
        capture_output=True, text=True, timeout=TIMEOUT_S, env=env, cwd=cwd,
    )
    assert proc.returncode == 0, (
        f"examples/{name}.py exited with {proc.returncode}\n--- stdout\n{proc.stdout}\n"
        f"--- stderr\n{proc.stderr}")
    return proc


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name: str, tmp_path: Path):
    """Run without ``--out``: the output lands in ``hmas-results/examples/`` of the working
    directory, and nothing in ``examples/`` is created or changed."""
    extra, artefact, expected = CASES[name]
    if extra is not None and importlib.util.find_spec(extra) is None:
        pytest.skip(f"{name} needs the optional dependency {extra!r} (pip install 'hmas[nmpc]')")
    before = _tree(EXAMPLES)
    proc = _run(name, [], cwd=tmp_path)
    for s in expected:
        assert s in proc.stdout, f"examples/{name}.py did not print {s!r}:\n{proc.stdout}"
    out = tmp_path / "hmas-results" / "examples" / artefact
    assert out.is_file() and out.stat().st_size > 0, f"examples/{name}.py did not write {out}"
    after = _tree(EXAMPLES)
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    assert not changed, f"examples/{name}.py wrote into the source tree: {changed}"


def test_example_out_option(tmp_path: Path):
    """``--out DIR`` is honoured (and created), the default folder is then not used."""
    target = tmp_path / "a" / "b"
    _run("rigidity_analysis", ["--out", str(target)], cwd=tmp_path)
    assert (target / "rigidity_analysis.png").is_file()
    assert not (tmp_path / "hmas-results").exists()


DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGES = ("rigidity", "formation", "localization", "tilting", "landing", "campaigns")


@pytest.mark.parametrize("page", PAGES)
def test_doc_page_references_exist(page: str):
    """The user pages only point at examples, experiments and figures that exist."""
    import re

    from hmas.scenarios.registry import known_experiments

    text = (DOCS / f"{page}.md").read_text(encoding="utf-8")
    for script in set(re.findall(r"examples/(\w+)\.py", text)):
        assert (EXAMPLES / f"{script}.py").is_file(), f"docs/{page}.md names examples/{script}.py"
    names = set(known_experiments())
    for exp in set(re.findall(r"hmas reproduce (\w+)", text)):
        assert exp in names, f"docs/{page}.md names unknown experiment {exp!r} ({sorted(names)})"


@pytest.mark.parametrize("page", ["formation", "localization", "tilting", "landing"])
def test_doc_page_figures_are_written_by_the_experiment(page: str):
    """Every figure a page says ``hmas reproduce`` writes is named in the code of the experiment
    or of its presenter (``hmas.report.experiments.<page>``, which draws the figures)."""
    import re

    text = (DOCS / f"{page}.md").read_text(encoding="utf-8")
    root = Path(__file__).resolve().parents[1] / "src" / "hmas"
    files = [f for base in (root / "scenarios" / page, root / "report" / "experiments" / page)
             for f in sorted(base.glob("*.py"))]
    src = "".join(f.read_text(encoding="utf-8") for f in files)
    examples = {p.stem for p in EXAMPLES.glob("*.py")}
    figures = {f for f in re.findall(r"`([\w]+)\.png`", text) if f not in examples}
    assert figures, f"docs/{page}.md lists no figures"
    missing = sorted(f for f in figures if f"{f}.png" not in src)
    assert not missing, f"docs/{page}.md lists figures the experiment does not write: {missing}"
