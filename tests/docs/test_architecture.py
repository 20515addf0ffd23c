"""docs/architecture.md's recipes, followed: each Python block of the page runs as written, and
the map names every module of the package (and no other). The first block of
docs/your_own_law.md runs too."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import nftsmc_pin as nf
from nftsmc_pin.controllers import registry

CHECKOUT = Path(nf.__file__).resolve().parents[1]
PAGE = CHECKOUT / "docs" / "architecture.md"
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", re.S)


def blocks(page: Path) -> dict[str, str]:
    """The Python blocks of ``page``, by the heading they are under."""
    found, heading = {}, ""
    for part in re.split(r"(?m)^(#+ .*)$", page.read_text()):
        if part.startswith("#"):
            heading = part.lstrip("# ").strip()
        for code in PYTHON_BLOCK.findall(part):
            found[heading] = found.get(heading, "") + code
    return found


RECIPES = blocks(PAGE)


def test_the_page_has_its_recipes():
    assert {"Add a law of your own", "Add a plant", "Add an engine"} <= set(RECIPES)


@pytest.mark.parametrize("heading", sorted(RECIPES))
def test_a_recipe_runs_as_written(heading, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        exec(compile(RECIPES[heading], f"{PAGE.name}: {heading}", "exec"), {})
    finally:
        for name in [n for n, cls in registry.LAWS.items() if n not in registry.LIBRARY_LAWS]:
            registry.LAWS.pop(name)  # a recipe's registration stays in the recipe


def test_your_own_law_page_runs_its_simulation(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    page = CHECKOUT / "docs" / "your_own_law.md"
    code = blocks(page)["In a simulation"]
    exec(compile(code, page.name, "exec"), {})


def test_the_map_names_every_module():
    text = PAGE.read_text()
    table = text[text.index("## The map"):text.index("## How a run goes")]
    package = Path(nf.__file__).resolve().parent
    for path in package.rglob("*.py"):
        if path.name in ("__init__.py", "__main__.py"):
            continue
        assert f"`{path.stem}`" in table, f"{path.relative_to(package)}"
    for part in (p.name for p in package.iterdir() if (p / "__init__.py").exists()):
        assert f"`{part}/`" in table, part
