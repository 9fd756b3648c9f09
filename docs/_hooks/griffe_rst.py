"""A griffe extension for ballplate's docstrings, written for ``help()`` readers:

- reST roles (``:func:`simulate```, ``:data:`LAWS```), which Markdown would print as they are, become
  inline code, and a paragraph's closing ``::`` (a literal block follows) a colon;
- a parameter line ``name : what it is`` (the project's way: the signature carries the type) becomes
  ``name`` with its description under it, so that the reference takes each type from the annotation
  instead of showing the description as one.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|meth|data|attr|mod|obj|exc|const):`~?([^`]+)`")
LITERAL = re.compile(r"(?<=\w)::$", re.M)   # reST's "text::" before a literal block: Markdown shows "text:"
PARAM = re.compile(r"^( *)([A-Za-z_]\w*(?:, [A-Za-z_]\w*)*) : (.+)$", re.M)


class RstRoles(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:
        d = obj.docstring
        if d is None:
            return
        text = ROLE.sub(lambda m: f"`{m.group(1)}`", d.value)
        text = PARAM.sub(lambda m: f"{m.group(1)}{m.group(2)}\n{m.group(1)}    {m.group(3)}", text)
        d.value = LITERAL.sub(":", text)
