"""The documentation: the README's and the pages' links, the site's home, the docstrings' Sphinx roles as
cross-references (``docs/griffe_roles.py``, which ``mkdocs build --strict`` runs)."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_the_relative_links_of_the_readme_and_the_pages_resolve():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    checked = 0
    for page in pages:
        for target in LINK.findall(page.read_text(encoding="utf-8")):
            if "://" in target or target.startswith("#"):
                continue
            assert (page.parent / target.split("#")[0]).is_file(), f"{page.relative_to(ROOT)}: {target}"
            checked += 1
    assert checked > 20  # the README links every page, the home page every API page


def test_the_site_home_opens_like_the_readme_and_includes_its_sections():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    home = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    assert home.splitlines()[2:6] == readme.splitlines()[2:6]  # the two commands in their bash block
    included = re.findall(r'^--8<-- "README\.md:(\w+)"$', home, re.MULTILINE)
    assert included == ["intro", "python"]
    for name in included:
        start, end = f"<!-- --8<-- [start:{name}] -->", f"<!-- --8<-- [end:{name}] -->"
        assert readme.count(start) == 1 and readme.count(end) == 1
        assert readme.index(start) < readme.index(end)
    assert "```python" in readme[readme.index("[start:python]"):readme.index("[end:python]")]


# ---- the docstrings' roles ------------------------------------------------------------------------


def _extension():
    griffe = pytest.importorskip("griffe", reason="the docs extra (pip install -e '.[docs]')")
    spec = importlib.util.spec_from_file_location("griffe_roles", ROOT / "docs" / "griffe_roles.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return griffe, module.SphinxRoles


TOY = {
    "__init__.py": '''"""Top: :func:`f`, :class:`Thing`, :mod:`toy.sub`, :func:`nope`, :class:`numpy.ndarray`,
:func:`~toy.sub.g`, :func:`toy._private.h`, :func:`toy._private.gone`, :mod:`.sub`, :func:`the g <sub.g>`."""

_EXPORTS = {"Thing": "sub"}


def f():
    """F."""
''',
    "sub.py": '''"""Sub: :class:`Thing` and the top's :func:`f` (under the package)."""


class Thing:
    """A thing: :meth:`run`, :func:`g`, :data:`ANSWER`, :meth:`Thing.run`."""

    def run(self):
        """Run: :meth:`run` again."""


def g():
    """G."""


#: The answer, see :func:`g`.
ANSWER = 42
''',
    "_private.py": '''def h():
    pass
''',
}


def test_roles_resolve_like_sphinx_and_unknown_names_stay_unresolved(tmp_path):
    griffe, SphinxRoles = _extension()
    for name, source in TOY.items():
        (tmp_path / "toy").mkdir(exist_ok=True)
        (tmp_path / "toy" / name).write_text(source)
    roles = SphinxRoles(package="toy")
    toy = griffe.load("toy", search_paths=[tmp_path], extensions=griffe.load_extensions(roles))
    assert toy.docstring.value == (
        "Top: [`f`][toy.f], [`Thing`][toy.sub.Thing], [`toy.sub`][toy.sub], [`nope`][nope], "
        "`numpy.ndarray`,\n[`g`][toy.sub.g], `toy._private.h`, [`toy._private.gone`][toy._private.gone], "
        "[`.sub`][toy.sub], [`the g`][toy.sub.g].")
    sub = toy["sub"]
    assert sub.docstring.value == ("Sub: [`Thing`][toy.sub.Thing] and the top's [`f`][toy.f] "
                                   "(under the package).")
    assert sub["Thing"].docstring.value == (
        "A thing: [`run`][toy.sub.Thing.run], [`g`][toy.sub.g], [`ANSWER`][toy.sub.ANSWER], "
        "[`Thing.run`][toy.sub.Thing.run].")
    assert sub["Thing.run"].docstring.value == "Run: [`run`][toy.sub.Thing.run] again."
    assert sub["ANSWER"].docstring.value == "The answer, see [`g`][toy.sub.g]."  # from its #: comment
    assert roles.unresolved == [("toy", "nope"), ("toy", "toy._private.gone")]


def test_every_role_in_the_package_names_an_object():
    griffe, SphinxRoles = _extension()
    roles = SphinxRoles()
    daejnea = griffe.load("daejnea", search_paths=[ROOT / "src"], extensions=griffe.load_extensions(roles))
    assert roles.unresolved == []
    assert "[`rnea_derivatives`][daejnea.dynamics.recursion.rnea_derivatives]" in daejnea.docstring.value
