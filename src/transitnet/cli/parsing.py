"""How the command line reads its words: list options by position, usage errors in one line.

Click gives an option one value per flag. transitnet's list options (`experiment --alpha`,
`--init`, `--sim-seed`, `--fleet-budget`) also take the space-separated form
`--alpha 0.3 1.0`. `ListOptionsCommand` reads that form **by position**, before Click parses:
every bare word belongs to the list option written before it, so
`--alpha 0.3 --sim-seed 0 1` is α = (0.3,) with seeds (0, 1) — never a guess from what a word
looks like. A word after an option that takes a single value, or after a flag, is a stray word
and is refused. Repeated flags (`--alpha 0.3 --alpha 1.0`) mean the same as the list form.

`OneLineUsageErrors` is the app's group class: a usage error anywhere (a stray word, an unknown
option, a value of the wrong type) is printed as one line `error: …`, exit code 2, like every
other bad input (transitnet.cli.errors), instead of Click's usage box.
"""

from __future__ import annotations

import re

import typer
from typer.core import TyperCommand, TyperGroup

from transitnet.cli.errors import EXIT_BAD_INPUT, report_error

# Click's usage error, whether typer vendors Click or depends on it: BadParameter's base
UsageError = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
_NUMBER = re.compile(r"^-\d|^-\.\d|^-(inf|nan)", re.IGNORECASE)


def _is_option_word(word: str) -> bool:
    """An option name (`--alpha`, `-h`), not a negative number (`-1`, `-0.5`)."""
    return word.startswith("-") and word != "-" and not _NUMBER.match(word)


def expand_list_options(words: list[str], params) -> list[str]:
    """Rewrite `--opt a b` as `--opt a --opt b` for every option with `multiple=True`.

    `params` are the command's Click parameters. Values are assigned by position only: a bare
    word belongs to the list option before it; after a single-value option's value or a flag
    it is left in place, where Click refuses it as an unexpected extra argument."""
    takes_value, lists = {}, set()
    for p in params:
        if getattr(p, "param_type_name", "") != "option":
            continue
        value = not (getattr(p, "is_flag", False) or getattr(p, "count", False))
        for name in (*p.opts, *p.secondary_opts):
            takes_value[name] = value
            if p.multiple:
                lists.add(name)
    out: list[str] = []
    current = None  # the list option that a bare word continues
    i = 0
    while i < len(words):
        word = words[i]
        if word == "--":
            out.extend(words[i:])
            break
        if _is_option_word(word):
            name, eq, _ = word.partition("=")
            out.append(word)
            i += 1
            current = None
            if name not in takes_value:  # unknown: Click names it
                continue
            if takes_value[name] and not eq and i < len(words):
                out.append(words[i])  # its value, whatever it looks like
                i += 1
            if name in lists and takes_value[name]:
                current = name
            continue
        if current is not None:
            out.extend((current, word))
        else:
            out.append(word)
        i += 1
    return out


class ListOptionsCommand(TyperCommand):
    """A command whose list options also take `--opt a b c` (see `expand_list_options`)."""

    def parse_args(self, ctx, args):
        return super().parse_args(ctx, expand_list_options(list(args), self.get_params(ctx)))


class OneLineUsageErrors(TyperGroup):
    """The app's group: usage errors of any command become one line and exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except UsageError as exc:
            where = exc.ctx.command_path if exc.ctx is not None else ctx.command_path
            message = exc.format_message().replace("Value error, ", "")  # Typer's Literal check
            report_error(f"{message} (see '{where} --help')")
            raise typer.Exit(code=EXIT_BAD_INPUT) from None
