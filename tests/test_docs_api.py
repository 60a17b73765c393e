"""The docs site's structure: every page of the mkdocs nav exists (and every page is in the nav),
and every module of the package is in the API reference (a ``::: module`` directive of
``docs/api/*.md``) or in :data:`NOT_IN_API_REFERENCE` with the reason, so a new module without
docs fails here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml")

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGE = ROOT / "src" / "nftsm"
DIRECTIVE = re.compile(r"^::: *([\w.]+)", re.M)

# module -> why it has no ::: directive of its own
NOT_IN_API_REFERENCE = {
    "nftsm.cli.main": "click commands: docs/cli.md is their reference, generated from the same definitions",
    "nftsm.cli.sweep": "click commands: docs/cli.md is their reference, generated from the same definitions",
    "nftsm.cli.league": "click commands: docs/cli.md is their reference, generated from the same definitions",
    "nftsm.cli.ros2": "click commands: docs/cli.md is their reference, generated from the same definitions",
}


def nav_pages(entries) -> list[str]:
    """The page paths of an mkdocs ``nav`` (nested lists of ``title: path`` or bare paths)."""
    pages = []
    for entry in entries:
        values = entry.values() if isinstance(entry, dict) else [entry]
        for value in values:
            if isinstance(value, list):
                pages += nav_pages(value)
            elif isinstance(value, str) and not re.match(r"\w+://", value):
                pages.append(value)
    return pages


def config() -> dict:
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text())


def package_modules() -> set[str]:
    """Dotted names of every module of the package, from its files (nothing is imported)."""
    names = set()
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        names.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def documented_modules() -> dict[str, str]:
    """Module of each ``:::`` directive of the API pages -> the page it is on."""
    found = {}
    for page in sorted((DOCS / "api").glob("*.md")):
        for name in DIRECTIVE.findall(page.read_text()):
            assert name not in found, f"{name} is documented twice: {found[name]} and {page.name}"
            found[name] = page.name
    return found


def test_every_nav_page_exists_and_every_page_is_in_the_nav():
    pages = nav_pages(config()["nav"])
    assert len(pages) == len(set(pages)), "a page is listed twice in the nav"
    missing = [p for p in pages if not (DOCS / p).is_file()]
    assert not missing, f"mkdocs.yml nav lists pages that do not exist: {missing}"
    excluded = {"_ext"}
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md") if not excluded & set(p.relative_to(DOCS).parts)}
    assert on_disk - set(pages) == set(), f"pages not in the mkdocs.yml nav: {sorted(on_disk - set(pages))}"
    assert {"architecture.md", "api/index.md"} <= set(pages)


def test_every_api_page_is_in_the_nav():
    pages = set(nav_pages(config()["nav"]))
    api = {f"api/{p.name}" for p in (DOCS / "api").glob("*.md")}
    assert api <= pages, sorted(api - pages)


def test_every_module_is_in_the_api_reference_or_excluded_with_a_reason():
    modules = package_modules()
    documented = documented_modules()
    assert len(modules) > 50
    unknown = sorted(set(documented) - modules)
    assert not unknown, f"::: directives name modules that do not exist (or are not modules): {unknown}"
    stale = sorted(set(NOT_IN_API_REFERENCE) - modules)
    assert not stale, f"NOT_IN_API_REFERENCE lists modules that no longer exist: {stale}"
    both = sorted(set(NOT_IN_API_REFERENCE) & set(documented))
    assert not both, f"documented and also excluded: {both}"
    undocumented = sorted(modules - set(documented) - set(NOT_IN_API_REFERENCE))
    assert not undocumented, (
        f"modules missing from the API reference: {undocumented}; add a '::: module' line to the page of its layer "
        "in docs/api/ (or, with the reason, to NOT_IN_API_REFERENCE in tests/test_docs_api.py)"
    )
    assert all(reason.strip() for reason in NOT_IN_API_REFERENCE.values())


def test_the_theme_fetches_nothing():
    theme = config()["theme"]
    assert theme["name"] == "material" and theme["font"] is False, "font: false keeps Google Fonts out"
    plugins = [p if isinstance(p, str) else next(iter(p)) for p in config()["plugins"]]
    assert "search" in plugins and "mkdocstrings" in plugins
    assert not {"social", "privacy"} & set(plugins), "these plugins download at build time"
