"""Sphinx roles in the docstrings as cross-references of the documentation site.

The docstrings write ``:func:`name```, ``:class:`name```, ``:mod:`name```, ``:meth:`name```, ``:data:`name```
(and ``:attr:``, ``:exc:``, ``:obj:``) as Sphinx would read them. This griffe extension rewrites each
role, before mkdocstrings renders the docstring, as an autorefs link ``[`name`][fully.qualified.name]``,
resolving the name the way Sphinx does: relative to the current class, then to the current module (its
own members and what it imports), then under ``daejnea``. A name that resolves nowhere stays a link to
itself, which autorefs reports as a missing target: ``mkdocs build --strict`` then fails.

- ``~a.b.c`` shows ``c``; ``title <a.b.c>`` shows ``title``; a leading ``.`` is relative to the module.
- A name in a third-party package (numpy, Pinocchio, ...) is shown as code without a link.
- A name in a private module or a private name (``daejnea._kernels``) must exist, and is shown as code:
  the site documents the public API only.
- An attribute documented the Sphinx way, by ``#:`` comment lines just above it, gets them as its
  docstring (griffe reads only a string after the assignment).
- The lazy exports of ``daejnea`` and its subpackages (their ``_EXPORTS`` tables) are added as aliases of the package,
  so that ``daejnea.Planner`` resolves like ``from daejnea import Planner`` does.
"""

from __future__ import annotations

import ast
import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(func|class|mod|meth|data|attr|exc|obj|const):`([^`]+)`")
_TITLED = re.compile(r"^(.*?)\s*<([^<>]+)>$")
#: top-level packages whose names are shown as code, unlinked (the site has no inventories: offline build)
EXTERNAL = frozenset({
    "numpy", "np", "scipy", "pinocchio", "pin", "matplotlib", "meshcat", "mujoco", "dask", "distributed",
    "pandas", "tqdm", "example_robot_data", "yourdfpy", "tomllib", "pathlib", "typing", "collections",
    "dataclasses", "logging", "concurrent", "multiprocessing", "json", "csv", "os", "sys",
})


def _lazy_exports(pkg: griffe.Module) -> dict[str, str]:
    """The ``_EXPORTS`` table of the package's ``__init__.py``: name -> submodule."""
    tree = ast.parse(pkg.filepath.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_EXPORTS" for t in node.targets):
            return ast.literal_eval(node.value)
    return {}


def _comment_doc(attr: griffe.Object) -> str:
    """The ``#:`` comment lines just above an attribute's assignment, joined."""
    lines = attr.module.lines
    if not lines or attr.lineno is None:
        return ""
    found = []
    i = attr.lineno - 2  # the line above, 0-based
    while i >= 0 and lines[i].strip().startswith("#:"):
        found.append(lines[i].strip()[2:].strip())
        i -= 1
    return "\n".join(reversed(found))


class SphinxRoles(griffe.Extension):
    """Turn the docstrings' Sphinx roles into autorefs cross-references (see the module docstring)."""

    def __init__(self, package: str = "daejnea") -> None:
        super().__init__()
        self.package = package
        #: (object path, role target) of every role that names nothing
        self.unresolved: list[tuple[str, str]] = []

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        if pkg.name != self.package:
            return
        packages = [pkg]
        while packages:  # the package and every subpackage with a lazy-export table
            p = packages.pop()
            for name, module in _lazy_exports(p).items():
                if name not in p.members:
                    p.set_member(name, griffe.Alias(name, f"{p.path}.{module}.{name}", parent=p))
            packages += [m for m in p.modules.values() if not m.is_alias and m.is_init_module]
        self._collection = loader.modules_collection
        self._walk(pkg)

    # ------------------------------------------------------------------------------------------------

    def _walk(self, obj: griffe.Object) -> None:
        if obj.docstring is None and obj.is_attribute:
            comment = _comment_doc(obj)
            if comment:
                obj.docstring = griffe.Docstring(comment, lineno=obj.lineno, parent=obj)
        if obj.docstring is not None:
            obj.docstring.value = self._rewrite(obj.docstring.value, obj)
        for name, member in obj.members.items():
            # aliases are documented where they are defined; private objects are not documented
            if not member.is_alias and not (name.startswith("_") and not name.startswith("__")):
                self._walk(member)

    def _rewrite(self, text: str, obj: griffe.Object) -> str:
        text = re.sub(r"::\n(?=\n)", ":\n", text)  # reST's literal-block marker; the block stays indented
        return _ROLE.sub(lambda m: self._link(m.group(1), m.group(2), obj), text)

    def _link(self, role: str, target: str, obj: griffe.Object) -> str:
        title = None
        titled = _TITLED.match(target)
        if titled:
            title, target = titled.group(1), titled.group(2)
        target = target.strip()
        short = target.startswith("~")
        target = target.lstrip("~").removesuffix("()")
        shown = title or (target.rsplit(".", 1)[-1] if short else target)
        if target.split(".")[0] in EXTERNAL:
            return f"`{shown}`"
        path = self._resolve(target, obj)
        if path is None:  # autorefs reports it: "Could not find cross-reference target"
            self.unresolved.append((obj.path, target))
            return f"[`{shown}`][{target}]"
        if path.split(".")[0] in EXTERNAL:
            return f"`{shown}`"
        if any(part.startswith("_") and not part.startswith("__") for part in path.split(".")):
            return f"`{shown}`"
        return f"[`{shown}`][{path}]"

    def _resolve(self, target: str, obj: griffe.Object) -> str | None:
        module = obj.module
        candidates = []
        if target.startswith("."):
            candidates.append(module.path + target)
            if module.parent is not None:
                candidates.append(module.parent.path + target)
        else:
            scope = obj
            while scope is not None:  # the object itself, its class, its module, the parent packages
                candidates.append(f"{scope.path}.{target}")
                head, _, rest = target.partition(".")
                if head in scope.members:
                    member = scope.members[head]
                    base = member.target_path if member.is_alias else member.path
                    candidates.append(f"{base}.{rest}" if rest else base)
                scope = scope.parent
            candidates += [f"{self.package}.{target}", target]
        for candidate in candidates:
            path = self._existing(candidate)
            if path is not None:
                return path
        return None

    def _existing(self, path: str) -> str | None:
        """The canonical path of ``path`` if it names an object (aliases followed), else None."""
        if path.split(".")[0] in EXTERNAL:
            return path
        try:
            found = self._collection.get_member(path)
        except (KeyError, ValueError, IndexError):
            return None
        if found.is_alias:
            try:
                return found.final_target.path
            except (griffe.AliasResolutionError, griffe.CyclicAliasError):
                target = found.target_path
                return target if target.split(".")[0] in EXTERNAL else None
        return found.path
