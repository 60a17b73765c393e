"""Griffe extension for the API reference: nftsm's docstrings are numpydoc with a few reST
constructs (Sphinx roles, ``.. math::`` / ``.. code-block::`` directives, ``::`` literal blocks),
which mkdocstrings would show verbatim. This turns them into Markdown before rendering:

- ``:func:`~nftsm.x.f``` (and ``:class:``, ``:mod:``, ``:meth:``, ``:data:``, ``:attr:``,
  ``:exc:``, ``:obj:``) becomes a cross-reference when the target is rendered in the API
  reference (a ``:::`` directive of ``docs/api/*.md``, public, with a docstring), else inline
  code, so a strict build never meets a dangling link;
- a reST simple table (``===  ===`` borders) becomes a text block, its columns kept aligned;
- ``:math:`x``` becomes inline code, ``.. math::`` a ``latex`` code block (nothing is fetched to
  typeset it), ``.. code-block:: lang`` a fenced block, and a paragraph ending in ``::`` a
  colon followed by a code block.

Loaded from ``mkdocs.yml`` (``plugins.mkdocstrings.handlers.python.options.extensions``); not
part of the package and not copied into the site (``exclude_docs``).
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import griffe

API_PAGES = Path(__file__).resolve().parents[1] / "api"
DIRECTIVE = re.compile(r"^::: *([\w.]+)[ \t]*\n((?:[ \t]+.*\n?)*)", re.M)
ROLE = re.compile(r":(func|class|mod|meth|data|attr|exc|obj|math):`([^`]+)`")
BLOCK = re.compile(r"^([ \t]*)\.\. (math|code-block)::[ \t]*(.*)\n")
LITERAL = re.compile(r"(\S)[ \t]*::[ \t]*$")
TABLE_BORDER = re.compile(r"^[ \t]*=+(?:[ \t]+=+)+[ \t]*$")


def documented_modules() -> tuple[set[str], set[str]]:
    """Modules of the API pages' ``:::`` directives: all of them, and those whose members are rendered."""
    headings, rendered = set(), set()
    for page in API_PAGES.glob("*.md"):
        for match in DIRECTIVE.finditer(page.read_text()):
            headings.add(match.group(1))
            if not re.search(r"^\s*members:\s*false\s*$", match.group(2), re.M):
                rendered.add(match.group(1))
    return headings, rendered


def _member(scope, name: str):
    """``scope.members[name]`` with an alias followed to its target (None if unknown)."""
    member = scope.members.get(name) if hasattr(scope, "members") else None
    if member is not None and member.is_alias:
        try:
            member = member.final_target
        except (griffe.AliasResolutionError, griffe.CyclicAliasError):
            return None
    return member


def _resolve(target: str, owner, root):
    """The object ``target`` names, seen from the docstring of ``owner`` (None if unknown)."""
    parts = target.lstrip(".").split(".")
    if parts[0] == root.name:
        scopes, parts = [root], parts[1:]
    else:
        scopes, scope = [], owner
        while scope is not None:
            if scope.is_module or scope.is_class:
                scopes.append(scope)
            scope = scope.parent
    for scope in scopes:
        obj = scope
        for part in parts:
            obj = _member(obj, part)
            if obj is None:
                break
        if obj is not None:
            return obj
    return None


class RestToMarkdown(griffe.Extension):
    """Rewrite every docstring of the package before mkdocstrings parses it (module docstring)."""

    def __init__(self) -> None:
        self.headings, self.rendered = documented_modules()

    def on_package(self, *, pkg, **kwargs) -> None:
        self._visit(pkg, pkg)

    def _visit(self, obj, root) -> None:
        if obj.docstring is not None:
            obj.docstring.value = self.convert(obj.docstring.value, obj, root)
        for member in obj.members.values():
            if not member.is_alias:
                self._visit(member, root)

    def _linkable(self, obj) -> bool:
        if obj.is_module:
            return obj.path in self.headings
        public = not any(part.startswith("_") for part in obj.path.split("."))
        return public and obj.module.path in self.rendered and obj.docstring is not None

    def _role(self, match, owner, root) -> str:
        kind, text = match.groups()
        if kind == "math":
            return f"`{text}`"
        titled = re.fullmatch(r"(.*?)\s*<(.+)>", text)
        title, target = (titled.groups() if titled else (None, text))
        short = target.startswith("~")
        target = target.lstrip("~")
        label = title or (target.rsplit(".", 1)[-1] if short else target.lstrip("."))
        if kind in ("func", "meth") and not title:
            label += "()"
        obj = _resolve(target, owner, root)
        if obj is not None and self._linkable(obj):
            return f"[`{label}`][{obj.path}]"
        return f"`{label}`"

    def convert(self, text: str, owner, root) -> str:
        """``text`` with the module's reST constructs turned into Markdown."""
        lines = text.splitlines()
        out: list[str] = []
        i = 0
        while i < len(lines):
            line = lines[i]
            if TABLE_BORDER.match(line):
                indent = re.match(r"[ \t]*", line).group(0)
                table, borders = [], 0
                while i < len(lines) and borders < 3 and (lines[i].strip() or borders == 0):
                    borders += bool(TABLE_BORDER.match(lines[i]))
                    table.append(lines[i])
                    i += 1
                out += ["", f"{indent}```text", *table, f"{indent}```", ""]
                continue
            block = BLOCK.match(line + "\n")
            literal = LITERAL.search(line) if not block else None
            if block or literal:
                if block:
                    indent, kind, argument = block.groups()
                    language = "latex" if kind == "math" else (argument.strip() or "text")
                    body = [argument] if kind == "math" and argument.strip() else []
                else:
                    indent = re.match(r"[ \t]*", line).group(0)
                    head = line[:literal.start()] + literal.group(1) + ":"
                    out.append(ROLE.sub(lambda m: self._role(m, owner, root), head))
                    language, body = "text", []
                i += 1
                while i < len(lines) and (not lines[i].strip() or len(lines[i]) - len(lines[i].lstrip()) > len(indent)):
                    body.append(lines[i])
                    i += 1
                code = textwrap.dedent("\n".join(body)).strip("\n")
                if code:
                    out += ["", f"{indent}```{language}", *(indent + c if c else c for c in code.splitlines()), f"{indent}```", ""]
                continue
            out.append(ROLE.sub(lambda m: self._role(m, owner, root), line))
            i += 1
        return "\n".join(out)
