"""A griffe extension for the API pages: docstrings as the source writes them, read as markdown.

Three things the package's docstrings do that mkdocstrings would otherwise show raw:

- fields and constants documented by a trailing comment (``q: jax.Array  # (N, n) rad``) or by
  ``#:`` lines just above them: the comment becomes the docstring (without this the page shows
  an empty box holding the name);
- Sphinx roles (``:func:`load```, ``:mod:`~jaxfinger.io.files```): shown as code, ``~`` keeping
  the last component;
- usage examples written flush in the text (a paragraph of shell commands starting with
  ``jaxfinger ``/``python ``, or of Python statements such as ``ctrl = jf.controllers.get(...)``,
  or ``>>>`` lines): shown as a code block instead of one run-on paragraph.

Loaded by mkdocs.yml (``extensions: [docs/griffe_comments.py]``); the package is not changed.
"""

from __future__ import annotations

import io
import re
import tokenize

import griffe


def _trailing_comment(line: str) -> str | None:
    """The comment ending one source line, found by the tokenizer (a `#` in a string is not
    one); None when the line has none or does not tokenize alone."""
    try:
        tokens = list(tokenize.generate_tokens(io.StringIO(line.strip() + "\n").readline))
    except (tokenize.TokenError, SyntaxError, IndentationError):
        return None
    comments = [t.string for t in tokens if t.type == tokenize.COMMENT]
    return comments[-1].lstrip("#").strip() or None if comments else None


_ROLE = re.compile(r":(?:py:)?(?:func|mod|class|meth|attr|obj|data|exc|const):`(~?)([^`]+)`")
_SHELL = re.compile(r"^(jaxfinger|python|pip|bash) [-\w]")
_PY = re.compile(
    r"^(>>> |\.\.\. |(from|import|for|with|if|print)\b"
    r"|[A-Za-z_][\w.]*(\[[^\]]*\])?(\s*,\s*[A-Za-z_][\w.]*)*\s*=\s*\S.*[(\[{]"
    r"|[A-Za-z_][\w.]*(\[[^\]]*\])?\(.*\)\s*(#.*)?$"
    r"|[A-Za-z_][\w.\[\]\"']*(\s*,\s*[\w.\[\]\"']+)*\s{2,}#\s"
    r"|[A-Za-z_][\w.\[\]\"']*(,\s*[A-Za-z_][\w.\[\]\"']*)*\s*$)"  # a bare expression
)


def _role(match: re.Match) -> str:
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


def _is_code(paragraph: list[str]) -> bool:
    """Whether a paragraph flush with the text is a usage example: all shell commands, or
    all Python lines (statements, calls, `>>>`), the last not ending a sentence."""
    if any(line[:1].isspace() and not line.startswith("    ") for line in paragraph):
        return False
    flush = [line for line in paragraph if not line[:1].isspace()]
    if not flush or flush[-1].rstrip().endswith((".", ":")) and "#" not in flush[-1]:
        return False
    if all(_SHELL.match(line) for line in flush):
        return True
    return all(_PY.match(line) for line in flush) and (
        len(flush) > 1 or "#" in flush[0] or flush[0].startswith(">>>")
    )


def fence_examples(text: str) -> str:
    """`text` with Sphinx roles as code spans and flush usage examples fenced (see module)."""
    text = _ROLE.sub(_role, text)
    # google style's doctest section is `Examples:`; `Example:` would be an admonition of text
    text = re.sub(r"(?m)^Example:\n(?=\s+>>>)", "Examples:\n", text)
    out, block, in_fence = [], [], False

    def flush():
        if block and not in_fence and _is_code(block):
            lang = "bash" if _SHELL.match(block[0]) else "python"
            out.extend([f"```{lang}", *block, "```"])
        else:
            out.extend(block)
        block.clear()

    for line in text.split("\n"):
        if line.lstrip().startswith("```"):
            flush()
            in_fence = not in_fence
            out.append(line)
        elif in_fence:
            out.append(line)
        elif line.strip():
            block.append(line)
        else:
            flush()
            out.append(line)
    flush()
    return "\n".join(out)


class CommentDocstrings(griffe.Extension):
    """Docstrings for comment-documented attributes; Sphinx roles and flush examples fixed."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None and not obj.is_alias:
            obj.docstring.value = fence_examples(obj.docstring.value)

    def on_attribute_instance(self, *, attr: griffe.Attribute, **kwargs) -> None:
        if attr.docstring is not None or attr.lineno is None:
            return
        try:
            lines = attr.lines_collection[attr.filepath]
        except (KeyError, TypeError):
            return
        above = []
        k = attr.lineno - 2  # the line above, 0-based
        while k >= 0 and lines[k].strip().startswith("#:"):
            above.insert(0, lines[k].strip()[2:].strip())
            k -= 1
        text = " ".join(above) if above else None
        if text is None and attr.endlineno == attr.lineno:
            text = _trailing_comment(lines[attr.lineno - 1])
            if text and text.lower().startswith(("noqa", "type:", "pragma", "ty:")):
                text = None
        if text:
            attr.docstring = griffe.Docstring(
                fence_examples(text), lineno=attr.lineno, endlineno=attr.lineno, parent=attr
            )
