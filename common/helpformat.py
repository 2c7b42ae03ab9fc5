"""How every ``--help`` of the project reads: plain words, defaults shown, paragraphs kept.

Descriptions are often a module's docstring: :class:`HelpFormatter` turns its reStructuredText
markup (double backquotes, roles such as ``:func:``) into plain text, keeps paragraphs and indented
example lines as they are, and adds ``(default: X)`` to every option that has a default its help
does not already state.
"""
from __future__ import annotations

import argparse
import re
import textwrap

_ROLE = re.compile(r":(?:func|mod|class|meth|attr|data|obj|exc|ref|doc|py:\w+):`~?([^`]+)`")


def plain(text: str) -> str:
    """``text`` without reStructuredText markup (``x`` and :func:`x` become 'x')."""
    text = _ROLE.sub(r"'\1'", text)
    text = re.sub(r"``([^`]+)``", r"'\1'", text)
    return text.replace("::\n", ":\n")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults shown, no markup, description paragraphs and indented lines kept."""

    def _fill_text(self, text, width, indent):
        out = []
        for para in plain(text).strip("\n").split("\n\n"):
            lines = para.splitlines()
            if any(ln.startswith(" ") for ln in lines) or any(ln.lstrip().startswith(("* ", "- ")) for ln in lines):
                out.append("\n".join(indent + ln for ln in lines))  # examples and lists as written
            else:
                out.append(textwrap.fill(" ".join(para.split()), width, initial_indent=indent,
                                         subsequent_indent=indent))
        return "\n\n".join(out)

    def _get_help_string(self, action):
        text = plain(action.help or "")
        default = action.default
        if (default is None or default is False or default == [] or default is argparse.SUPPRESS
                or not action.option_strings or "default" in text.lower()):
            return text
        return text + " (default: %(default)s)"
