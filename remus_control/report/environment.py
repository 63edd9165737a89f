"""The report templates and the filters they use (jinja2): HTML autoescaped, user text made inert in Markdown."""

from __future__ import annotations

import re

import jinja2

from ..formatting import format_value

__all__ = ["environment", "md_escape", "complex_list_text"]


def complex_list_text(values) -> str:
    """``[[re, im], ...]`` as ``a, b+cj, ...`` (4 significant digits)."""
    out = []
    for real, im in values:
        f = format_value(real, symbols=True)
        out.append(f if abs(im) < 1e-12 else f"{f}{'+' if im >= 0 else '-'}{format_value(abs(im), symbols=True)}j")
    return ", ".join(out) or "none"


_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|~])")


def md_escape(text) -> str:
    """User text made inert in Markdown: its markup characters backslash-escaped, HTML made entities, one line."""
    text = " ".join(str(text).split())
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _MD_SPECIAL.sub(r"\\\1", text)


def environment() -> jinja2.Environment:
    """The templates: every ``*.html.j2`` autoescaped (user text is data, never markup); Markdown uses ``|md``."""
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("remus_control.report", "templates"),
        autoescape=jinja2.select_autoescape(enabled_extensions=("html", "html.j2"), default_for_string=True),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )
    env.filters["f"] = lambda v: format_value(v, symbols=True)
    env.filters["r"] = lambda v: format_value(v, 6, symbols=True)
    env.filters["cl"] = complex_list_text
    env.filters["md"] = md_escape
    return env
