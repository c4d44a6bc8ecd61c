"""Escaping for the HTML pages (the map, report.html): every string that comes from data (route,
stop, city and file names) goes through one of these, chosen by where it lands.

- `html_text(s)`: HTML text or a quoted attribute value (`html.escape`, quotes included);
- `js_string(s)`: a JavaScript string literal inside a `<script>` element: JSON with every
  `<`, `>` and `&` written as `\\u003c` … (so neither `</script>` nor `<!--` can end or
  change the script), U+2028/U+2029 escaped (line breaks to older JavaScript) and all
  non-ASCII as `\\uXXXX` (an unpaired surrogate from a JSON escape stays writable);
- `markdown_html(text)`: python-markdown without its raw-HTML pass-through and with only
  http(s), mailto and relative links (a summary.md quotes names from data).

Lone surrogates cannot be written as UTF-8: `html_text` shows them as U+FFFD.
"""

from __future__ import annotations

import html
import json
import re

_SURROGATE = re.compile("[\ud800-\udfff]")


def html_text(text) -> str:
    """`text` as HTML text or attribute value (quotes escaped; lone surrogates → U+FFFD)."""
    return html.escape(_SURROGATE.sub("\ufffd", str(text)), quote=True)


def js_string(text) -> str:
    """`text` as a JavaScript string literal that is safe inside an HTML <script> element."""
    s = json.dumps(str(text), ensure_ascii=True)
    return s.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


_SAFE_URL = re.compile(r"^(https?:|mailto:|#|[^:]*$)", re.IGNORECASE)


def markdown_html(text: str) -> str:
    """Markdown (with tables) as HTML where raw HTML in the text stays text and a link can only
    lead to http(s), mailto or a relative address."""
    import markdown

    md = markdown.Markdown(extensions=["tables"])
    md.preprocessors.deregister("html_block")  # raw HTML blocks are then escaped as text
    md.inlinePatterns.deregister("html")  # inline tags too
    out = md.convert(_SURROGATE.sub("\ufffd", str(text)))

    def check(m):
        url = html.unescape(m.group(2))
        return m.group(0) if _SAFE_URL.match(url.strip()) else f'{m.group(1)}"#"'

    return re.sub(r'(\s(?:href|src)=)"([^"]*)"', check, out)
