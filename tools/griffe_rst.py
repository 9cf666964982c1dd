"""A griffe extension for the documentation site (mkdocs.yml): the docstrings' reST bits as Markdown.

The code's docstrings are free prose with Sphinx roles (``:func:`score_files```), ``::`` literal
blocks and ``>>>`` examples; mkdocstrings renders docstrings as Markdown, where these come out
raw (and ``x["a"]["b"]`` in an example reads as a broken reference link).  On loading each
docstring this rewrites, outside code:

- a role ``:func:`~spbench.x.name``` (also ``:class:``, ``:meth:``, ``:mod:``, ``:data:``,
  ``:attr:``, ``:exc:``, ``:obj:``, ``:const:``; ``title <target>`` and ``~`` as in Sphinx) as
  code that links to the object's entry when the site renders it, else stays plain code (an
  optional autorefs reference: never a warning);
- a paragraph ending in ``::`` and the indented block after it as a fenced code block;
- a run of ``>>>`` lines (and their output, up to a blank line) as a fenced ``pycon`` block.

Used only by the docs build (``extensions:`` in mkdocs.yml); the docstrings themselves stay reST.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const):`([^`]+)`")
TITLED = re.compile(r"^(?P<title>.*?)\s*<(?P<target>[^<>]+)>$")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _fence(lines: list[str], lang: str, indent: str) -> list[str]:
    body = [ln.rstrip() for ln in lines]
    while body and not body[-1].strip():
        body.pop()
    cut = min((_indent(ln) for ln in body if ln.strip()), default=0)
    return [f"{indent}```{lang}", *(indent + ln[cut:] if ln.strip() else "" for ln in body), f"{indent}```"]


def convert(text: str, scopes: tuple[str, ...] = ()) -> str:
    """The docstring ``text`` with its reST roles, literal blocks and doctests in Markdown.

    ``scopes`` are the dotted paths a bare role target (``score_files``) is tried under, first one
    first (an unresolved target renders as plain code).
    """
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if stripped.startswith("```"):  # an existing fence: copy it untouched
            out.append(line)
            i += 1
            while i < len(lines) and not lines[i].strip().startswith("```"):
                out.append(lines[i])
                i += 1
            if i < len(lines):
                out.append(lines[i])
                i += 1
            continue
        if stripped.startswith(">>>"):
            start = i
            while i < len(lines) and lines[i].strip():
                i += 1
            out.extend(_fence(lines[start:i], "pycon", line[: _indent(line)]))
            continue
        if stripped.endswith("::") and not stripped.endswith(":::"):
            j = i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            if j < len(lines) and _indent(lines[j]) > _indent(line):
                head = stripped[:-2].rstrip()
                if head:
                    head = head if head.endswith(":") else head + ":"
                    out.append(line[: _indent(line)] + _roles(head, scopes))
                    out.append("")
                k = j
                while k < len(lines) and (not lines[k].strip() or _indent(lines[k]) > _indent(line)):
                    k += 1
                out.extend(_fence(lines[j:k], "text", line[: _indent(line)]))
                if k < len(lines):
                    out.append("")
                i = k
                continue
        out.append(_roles(line, scopes))
        i += 1
    return "\n".join(out)


def _roles(line: str, scopes: tuple[str, ...]) -> str:
    def repl(match: re.Match[str]) -> str:
        content = match[1].strip()
        titled = TITLED.match(content)
        if titled:
            title, target = titled["title"], titled["target"]
        else:
            target = content.lstrip("~")
            title = target.rsplit(".", 1)[-1] if content.startswith("~") else target
        target = target.lstrip(".").removesuffix("()")
        if "." in target and target.split(".", 1)[0] in ("benchmark", "baselines", "leaderboard", "spbench"):
            ids = [target]
        else:
            ids = [f"{scope}.{target}" for scope in scopes] or [target]
        slug = f' slug="{html.escape(ids[1])}"' if len(ids) > 1 else ""
        return f'<autoref identifier="{html.escape(ids[0])}"{slug} optional>`{title}`</autoref>'

    # Roles inside ``code`` stay as written.
    parts = re.split(r"(``.*?``)", line)
    return "".join(part if part.startswith("``") else ROLE.sub(repl, part) for part in parts)


class RstToMarkdown(griffe.Extension):
    """Rewrite each loaded docstring with :func:`convert` (module, class, function, attribute)."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is None:
            return
        scope = obj if obj.is_module or obj.is_class else (obj.parent or obj)
        scopes = tuple(dict.fromkeys(s for s in (scope.path, obj.module.path) if s))
        obj.docstring.value = convert(obj.docstring.value, scopes)
