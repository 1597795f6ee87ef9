"""The documentation site (``mkdocs.yml``, ``docs/``): navigation, API coverage, strict build.

* every ``docs/**/*.md`` page is in the nav, and every nav entry exists (the failure names the
  pages that are missing from the nav);
* every public subpackage has a ``::: hmas.<package>`` directive in ``docs/api/*.md``;
* ``mkdocs build --strict`` succeeds (broken links, griffe docstring warnings fail it), and the
  built API pages carry an anchor for every name in the ``__all__`` of every documented module
  (mkdocstrings renders no anchor for an undocumented name, so an undocumented public name
  fails here). The build takes about a minute; set ``HMAS_DOCS_SITE=/path/to/site`` to check a
  site already built by ``mkdocs build --strict -d /path/to/site`` instead of building again.

The build tests skip (with the reason) when mkdocs is not installed: ``pip install -e ".[docs]"``.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
API = DOCS / "api"

#: packages whose API must be documented (issue 19)
REQUIRED = ("hmas.geometry", "hmas.rigidity", "hmas.models", "hmas.sensing", "hmas.estimation",
            "hmas.control", "hmas.sim", "hmas.sim.systems.formation",
            "hmas.sim.systems.landing", "hmas.sim.systems.tilting",
            "hmas.sim.systems.active_sensing", "hmas.campaign", "hmas.interop", "hmas.envs",
            "hmas.scenarios", "hmas.report", "hmas.errors")

#: public names without a docstring (so not rendered), in files owned by other engineers at
#: the time of writing. Each entry must still be undocumented: a documented one fails
#: ``test_known_undocumented_is_current`` so this list only shrinks.
KNOWN_UNDOCUMENTED = {
    "hmas.control.formation": {"SCALINGS"},
    "hmas.control.landing": {"OUTCOMES", "PHASES", "TERMINAL_PHASES"},
    "hmas.control.nmpc": {"BACKENDS"},
    "hmas.scenarios.landing": {"QUICK", "MISSIONS", "PLANTS", "run"},
    "hmas.campaign": {"BACKENDS"},
    "hmas.scenarios.formation": {"run"},
    # ``run`` is also the name of the experiment's submodule (run.py), which the API page shows
    "hmas.scenarios.formation_autonomous": {"run"},
    "hmas.scenarios.tilting": {"run"},
    "hmas.rigidity": {"AMBIENT_LABELS"},
    "hmas.models": {"PATH_KINDS"},
}


def _nav_pages(nav) -> list[str]:
    out: list[str] = []
    if isinstance(nav, str):
        out.append(nav)
    elif isinstance(nav, list):
        for item in nav:
            out += _nav_pages(item)
    elif isinstance(nav, dict):
        for value in nav.values():
            out += _nav_pages(value)
    return out


def _config() -> dict:
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))


def _excluded(rel: str, config: dict) -> bool:
    patterns = [p.strip() for p in str(config.get("exclude_docs", "")).splitlines() if p.strip()]
    return any(rel.startswith(p.rstrip("/") + "/") for p in patterns)


def test_nav_lists_every_page():
    config = _config()
    nav = set(_nav_pages(config["nav"]))
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    pages = {p for p in pages if not _excluded(p, config)}
    not_in_nav = sorted(pages - nav)
    missing = sorted(nav - pages)
    assert not not_in_nav, f"docs pages not in the nav of mkdocs.yml: {not_in_nav}"
    assert not missing, f"nav entries of mkdocs.yml without a page: {missing}"


def _directives() -> dict[str, str]:
    """``::: module`` targets of the API pages -> page file name."""
    out = {}
    for page in sorted(API.glob("*.md")):
        for target in re.findall(r"^::: *([\w.]+)", page.read_text(encoding="utf-8"), re.M):
            out[target] = page.name
    return out


def test_api_pages_cover_public_packages():
    targets = _directives()
    missing = [p for p in REQUIRED if p not in targets]
    assert not missing, f"no '::: <package>' in docs/api/*.md for {missing}"
    for target in targets:  # every target imports (else mkdocstrings documents nothing)
        importlib.import_module(target)


def _public(module: str) -> list[str]:
    return list(getattr(importlib.import_module(module), "__all__", None) or [])


def _anchors_for(module: str, name: str) -> set[str]:
    """Anchors under which ``module.name`` may be rendered: its exported path, or the path
    where it is defined (names loaded lazily are documented in their own module)."""
    out = {f"{module}.{name}"}
    mod = importlib.import_module(module)
    try:
        obj = getattr(mod, name)
    except Exception:  # noqa: BLE001 - an optional dependency may be missing
        return out
    if hasattr(obj, "__module__") and hasattr(obj, "__qualname__"):
        out.add(f"{obj.__module__}.{obj.__qualname__}")
    elif type(obj).__name__ == "module":
        out.add(obj.__name__)
    return out


def undocumented(site: Path) -> dict[str, set[str]]:
    """module -> names of its ``__all__`` that have no anchor in the built API pages."""
    ids: set[str] = set()
    for html in (site / "api").rglob("*.html"):
        ids |= set(re.findall(r'id="(hmas\.[\w.]+)"', html.read_text(encoding="utf-8")))
    out: dict[str, set[str]] = {}
    for module in _directives():
        names = {n for n in _public(module) if not (_anchors_for(module, n) & ids)}
        if names:
            out[module] = names
    return out


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    given = os.environ.get("HMAS_DOCS_SITE")
    if given:
        return Path(given)
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip('mkdocs is not installed (pip install -e ".[docs]")')
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    warnings = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "WARNING" in ln]
    assert proc.returncode == 0, "mkdocs build --strict failed:\n" + "\n".join(
        warnings or (proc.stdout + proc.stderr).splitlines()[-30:])
    return out


def test_every_public_name_is_documented(site: Path):
    missing = undocumented(site)
    new = {m: sorted(n - KNOWN_UNDOCUMENTED.get(m, set())) for m, n in missing.items()}
    new = {m: n for m, n in new.items() if n}
    assert not new, ("public names (in __all__) without a rendered entry in the API "
                     f"reference (give them a docstring, or document their module): {new}")


def test_known_undocumented_is_current(site: Path):
    missing = undocumented(site)
    stale = {m: sorted(n - missing.get(m, set())) for m, n in KNOWN_UNDOCUMENTED.items()}
    stale = {m: n for m, n in stale.items() if n}
    assert not stale, f"now documented: remove them from KNOWN_UNDOCUMENTED: {stale}"


def test_bench_page_is_generated(site: Path):
    """The benchmark table comes from docs/bench/latest.json, not from typed text."""
    import json

    data = json.loads((DOCS / "bench" / "latest.json").read_text(encoding="utf-8"))
    html = (site / "bench" / "index.html").read_text(encoding="utf-8")
    page = (DOCS / "bench.md").read_text(encoding="utf-8")
    assert "<!-- bench-table -->" in page and "| `" not in page, \
        "docs/bench.md must hold the marker, not a typed table"
    for b in data["benchmarks"]:
        assert f"<code>{b['name']}</code>" in html, f"benchmark {b['name']} not on the page"
        if "median" in b:  # a skipped row has its reason instead
            assert f"{b['median']:.4g}" in html, f"median of {b['name']} not on the page"
        else:
            reason = str(b["skipped"]).split(";")[0].replace("&", "&amp;")
            assert reason in html, f"skip reason of {b['name']} not on the page"
