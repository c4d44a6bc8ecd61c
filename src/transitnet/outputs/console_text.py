"""Text from files and from the command line, made safe to show through Rich (issue 17).

A route, stop, city or file name is data, not console markup: `Route 6 [Express]`, `[/]` or
`[bold red]x` must print as typed, a newline or an escape sequence in a name must not break a
one-line message or drive the terminal, and an unpaired surrogate (a file name that is not
UTF-8, reaching us through Python's surrogateescape) must not crash the write to stdout.
Every string printed through Rich that holds data is a `plain` Text (never parsed as markup
or emoji codes, so `:bus:` stays text too); `labelled` puts our own style in front of one.
"""

from __future__ import annotations

import re

from rich.text import Text

_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069\ud800-\udfff]")
"""Control characters (C0, DEL, C1), line/paragraph separators, bidirectional embeddings,
overrides and isolates (they reorder the rest of the line), and lone surrogates."""

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape_char(m: re.Match) -> str:
    ch = m.group()
    if ch in _NAMED:
        return _NAMED[ch]
    code = ord(ch)
    if 0xDC80 <= code <= 0xDCFF:  # a byte that is not UTF-8, kept by surrogateescape
        return f"\\x{code - 0xDC00:02x}"
    return f"\\x{code:02x}" if code <= 0xFF else f"\\u{code:04x}"


def one_line(text: object) -> str:
    """`text` as one printable line: the characters above written as Python-style escapes
    (`\\n`, `\\x1b`, `\\u202e`, `\\ud800`; a byte of a file name that is not UTF-8 as `\\xff`);
    letters of every script, combining marks and emoji are kept as they are."""
    return _UNSAFE.sub(_escape_char, str(text))


def plain(text: object, style: str = "") -> Text:
    """`text` as a Rich Text: `one_line`, and never read as markup or emoji codes (a Table
    cell or title, console.print). Escaping brackets instead would show a name's trailing
    backslash twice."""
    return Text(one_line(text), style=style)


def labelled(label: str, style: str, text: object) -> Text:
    """`label` in `style`, a space, then `text` as `plain` ("error: ...", "warning: ...")."""
    return Text.assemble((label, style), " ", plain(text))
