"""A report's markdown as a web page: rendered by a markdown library (markdown-it-py, CommonMark with GFM
tables; raw HTML such as ``<details>`` passed through) into a Jinja2 template (doctype, a small stylesheet).

>>> page = to_html(["# Title", "", "| a | b |", "|---|---|", "| 1 | `2` |"], "T")
>>> page.startswith("<!doctype html>"), "<th>a</th>" in page, "<code>2</code>" in page
(True, True, True)
"""

from __future__ import annotations

import functools


@functools.lru_cache(maxsize=1)
def _renderers():
    import jinja2
    from markdown_it import MarkdownIt

    env = jinja2.Environment(loader=jinja2.PackageLoader("flexdesign.report", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]))
    return MarkdownIt("commonmark", {"html": True}).enable("table"), env.get_template("report.html.j2")


def to_html(lines: list[str], title: str) -> str:
    """The page of a report's markdown ``lines`` (a list of lines, as the reports build them)."""
    from markupsafe import Markup

    from .. import __version__

    markdown, template = _renderers()
    return template.render(title=title, body=Markup(markdown.render("\n".join(lines))), version=__version__)


def view_lines(name: str) -> list[str]:
    """A report's markdown lines embedding an interactive view (``name``, beside the report) in its page, with
    a plain link for markdown viewers that drop frames.

    >>> view_lines("view.html")[0]
    '<iframe class="view" src="view.html" title="interactive 3-D view"></iframe>'
    """
    return [f'<iframe class="view" src="{name}" title="interactive 3-D view"></iframe>', "",
            f"[The interactive 3-D view]({name}) (one self-contained page, offline: turn with the mouse, scroll to "
            "zoom)", ""]
