"""``docs/cli.md``, the command-line reference, generated from the real parsers.

Every command of :data:`simgen.cli.COMMANDS` (and each subcommand, ``export coco`` ...) gets a
section, in the CLI's order: its one-line description, a usage line and a table of its flags
(flag | value | default | meaning), in ``--help``'s order. Choices come from the parser;
numeric bounds from the parser's action (a ``type`` carrying ``low``/``high``) or else from the
settings field the flag was made from (:func:`simgen.core.flags.setting`'s ``low``/``high``
metadata; the trainer's ``BOUNDS`` table while it has one).

The page depends on nothing but the parsers: no terminal width, no machine paths (a path default
is shown relative to the checkout or home, else as a placeholder).

Regenerate with ``python -m simgen.cli_reference > docs/cli.md``; ``--check`` exits 1 when the
committed page differs (``tests/test_cli_reference.py`` checks the same).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from simgen import cli

ROOT = Path(__file__).resolve().parents[1]
#: The committed page.
DOC = ROOT / "docs" / "cli.md"
#: The command that rewrites it (also the tests' remedy).
REGENERATE = "python -m simgen.cli_reference > docs/cli.md"
#: Packages whose settings dataclasses may have made a flag.
_PACKAGES = ("simgen", "train", "lab")

HEADER = f"""# Command-line reference

This page is generated from the command line's own parsers by

```sh
{REGENERATE}
```

so do not edit it by hand; `tests/test_cli_reference.py` fails when it is out of date. Every
command also takes `-h`, `--help`. A bound such as `1..8192` is inclusive; a flag without a
value is off unless given.
"""


# ---------------------------------------------------------------------------------------------
# The parsers


def subcommands(parser: argparse.ArgumentParser) -> Iterator[tuple[str, str | None,
                                                                   argparse.ArgumentParser]]:
    """``(name, one-line help, parser)`` of each subcommand of ``parser``, in its order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, helps.get(name), sub


def parsers() -> Iterator[tuple[str, str, argparse.ArgumentParser]]:
    """``(prog, one-line description, parser)`` of every command and subcommand, in the CLI's
    order; a command with subcommands comes before them."""
    for name, spec in cli.COMMANDS.items():
        parser, _ = cli.command_parser(name)
        yield parser.prog, spec[3], parser
        for _sub, text, sub in subcommands(parser):
            yield sub.prog, text or sub.description or "", sub


def documented_actions(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The actions the page lists: all but help, hidden ones and the subcommand choice."""
    return [a for a in parser._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
            and a.help != argparse.SUPPRESS]


# ---------------------------------------------------------------------------------------------
# Bounds and choices the settings fields know


@dataclasses.dataclass(frozen=True)
class _Known:
    low: float | None = None
    high: float | None = None
    choices: tuple[Any, ...] | None = None


def _settings() -> dict[tuple[str, str], list[tuple[str, dataclasses.Field, _Known]]]:
    """(flag, dest) -> the settings fields of the loaded project modules that make it."""
    out: dict[tuple[str, str], list[tuple[str, dataclasses.Field, _Known]]] = {}
    for module_name in sorted(sys.modules):
        if module_name.split(".")[0] not in _PACKAGES:
            continue
        module = sys.modules[module_name]
        table = getattr(module, "BOUNDS", None)
        table = table if isinstance(table, dict) else {}
        for value in list(vars(module).values()):
            if not (isinstance(value, type) and dataclasses.is_dataclass(value)
                    and value.__module__ == module_name):
                continue
            for f in dataclasses.fields(value):
                meta = f.metadata
                if "help" not in meta:
                    continue
                low, high = meta.get("low"), meta.get("high")
                if low is None and high is None and f.name in table:
                    low, high = table[f.name][:2]
                flag = meta.get("flag") or "--" + f.name.replace("_", "-")
                known = _Known(low, high, tuple(meta["choices"]) if meta.get("choices") else None)
                out.setdefault((flag, f.name), []).append(
                    (f"{module_name}.{value.__qualname__}", f, known))
    return out


def _known(action: argparse.Action, fields: dict) -> _Known:
    """What the parser or the field the flag was made from knows of its values."""
    low, high = getattr(action.type, "low", None), getattr(action.type, "high", None)
    found = {known for flag in action.option_strings
             for _, f, known in fields.get((flag, action.dest), ())
             if f.metadata.get("help") == action.help}  # made from the field, as declared
    field = found.pop() if len(found) == 1 else _Known()
    if low is None and high is None:
        low, high = field.low, field.high
    choices = tuple(action.choices) if action.choices is not None else field.choices
    return _Known(low, high, choices)


# ---------------------------------------------------------------------------------------------
# Markdown


def _escape(text: str) -> str:
    """Text for a table cell (outside code spans)."""
    text = " ".join(str(text).split())
    for char, escaped in (("\\", "\\\\"), ("|", "\\|"), ("*", "\\*"), ("<", "&lt;"),
                          (">", "&gt;")):
        text = text.replace(char, escaped)
    return text


def _code(text: Any) -> str:
    text = str(text)
    return f"`` {text} ``" if "`" in text else f"`{text}`"


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _bounds(low: float | None, high: float | None) -> str:
    if low is not None and high is not None:
        return f"{_number(low)}..{_number(high)}"
    if low is not None:
        return f">= {_number(low)}"
    return f"<= {_number(high)}" if high is not None else ""


def _path(value: os.PathLike | str) -> str:
    """A path default as no machine's path: relative to the checkout or home, else ``<path>``."""
    path = Path(value)
    if not path.is_absolute():
        return path.as_posix()
    for base, shown in ((ROOT, "."), (Path.home(), "~")):
        if path.is_relative_to(base):
            rest = path.relative_to(base).as_posix()
            return shown if rest == "." else f"{shown}/{rest}"
    return "<path>"


def _default_text(value: Any) -> str:
    if isinstance(value, os.PathLike):
        return _path(value)
    if isinstance(value, str) and os.path.isabs(value):
        return _path(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (tuple, list)):
        return ",".join(_default_text(v) for v in value)
    return str(value)


def _takes_value(action: argparse.Action) -> bool:
    return action.nargs != 0


def _metavar(action: argparse.Action) -> str:
    if isinstance(action.metavar, tuple):
        return " ".join(action.metavar)
    if action.metavar is not None:
        return action.metavar
    return action.dest.upper() if action.option_strings else action.dest


def _value(action: argparse.Action, known: _Known) -> str:
    if not _takes_value(action):
        return ""
    if known.choices:
        text = "one of " + ", ".join(_code(c) for c in known.choices)
    else:
        kind = {int: "integer", float: "number"}.get(action.type)  # type: ignore[call-overload]
        what = " ".join(w for w in (kind, _bounds(known.low, known.high)) if w)
        name = _escape(_metavar(action)) if action.option_strings else ""  # a positional's is
        text = ": ".join(w for w in (name, what) if w)                    # in the flag column
    if isinstance(action, argparse._AppendAction):
        text += " (repeatable)"
    elif action.nargs in ("*", "+"):
        text += " (one or more)" if action.nargs == "+" else " (any number)"
    return text


def _default(action: argparse.Action) -> str:
    if action.required:
        return "required"
    if not _takes_value(action):
        return "off"
    if action.default is None or action.default is argparse.SUPPRESS or (
            isinstance(action.default, (tuple, list)) and not action.default):
        return ""
    return _code(_default_text(action.default))


def _flag(action: argparse.Action) -> str:
    if action.option_strings:
        return ", ".join(_code(s) for s in action.option_strings)
    where = "positional, optional" if action.nargs == "?" else "positional"
    return f"{_escape(_metavar(action))} ({where})"  # no code span: DIR|SHARD has a pipe


def _meaning(action: argparse.Action, prog: str) -> str:
    if not action.help:
        return ""
    return _escape(argparse.HelpFormatter(prog)._expand_help(action))


def usage(parser: argparse.ArgumentParser) -> str:
    """``simgen export hf [OPTIONS] DIR --out DIR2``: the command, what it requires."""
    parts = [parser.prog]
    actions = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]
    if any(a.option_strings and not a.required for a in actions):
        parts.append("[OPTIONS]")
    for a in actions:
        if a.option_strings and a.required:
            parts.append(f"{a.option_strings[-1]} {_metavar(a)}")
    for a in actions:
        if isinstance(a, argparse._SubParsersAction):
            parts.append(f"{_metavar(a)} ...")
        elif not a.option_strings:
            parts.append(f"[{_metavar(a)}]" if a.nargs == "?" else _metavar(a))
    return " ".join(parts)


def _table(actions: list[argparse.Action], prog: str, fields: dict) -> list[str]:
    lines = ["| flag | value | default | meaning |", "|---|---|---|---|"]
    for a in actions:
        lines.append(f"| {_flag(a)} | {_value(a, _known(a, fields))} | {_default(a)} | "
                     f"{_meaning(a, prog)} |")
    return lines


def section(prog: str, description: str, parser: argparse.ArgumentParser,
            fields: dict) -> str:
    """One command's section: heading, description, usage, its flags by argparse group."""
    level = "##" if prog.count(" ") <= 1 else "###"
    lines = [f"{level} {prog}", "", _escape(description), "", "```text", usage(parser), "```"]
    listed = documented_actions(parser)
    own = [a for g in parser._action_groups[:2] for a in g._group_actions if a in listed]
    if own:  # argparse's own groups (positionals, then options) as one table
        lines += ["", *_table(own, prog, fields)]
    for group in parser._action_groups[2:]:  # then each titled group, as --help shows them
        actions = [a for a in group._group_actions if a in listed]
        if actions:
            lines += ["", f"**{_escape(group.title)}**" + (
                f": {_escape(group.description)}" if group.description else ""),
                "", *_table(actions, prog, fields)]
    rest = [a for a in listed if not any(a in g._group_actions for g in parser._action_groups)]
    if rest:  # actions of no group (none today)
        lines += ["", *_table(rest, prog, fields)]
    return "\n".join(lines) + "\n"


def markdown() -> str:
    """The whole of ``docs/cli.md``."""
    sections = list(parsers())  # imports every command's module, so their settings are loaded
    fields = _settings()
    top = cli._top_parser()
    commands = ["| command | what it does |", "|---|---|"]
    commands += [f"| [`{name}`](#simgen-{name}) | {_escape(spec[3])} |"
                 for name, spec in cli.COMMANDS.items()]
    version = [a for a in top._actions if isinstance(a, argparse._VersionAction)]
    head = ["## simgen", "", _escape(top.description or ""), "", "```text",
            "simgen COMMAND [OPTIONS]", "```", "", *commands, "",
            *_table(version, "simgen", fields)]
    body = [section(prog, text, parser, fields) for prog, text, parser in sections]
    return "\n".join([HEADER, "\n".join(head) + "\n", *body]).rstrip("\n") + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m simgen.cli_reference [--check]``: print the page, or check the committed one."""
    parser = argparse.ArgumentParser(
        prog="python -m simgen.cli_reference",
        description=f"print docs/cli.md (regenerate it with: {REGENERATE})")
    parser.add_argument("--check", action="store_true",
                        help="print nothing; exit 1 if docs/cli.md differs from the parsers")
    args = parser.parse_args(argv)
    text = markdown()
    if args.check:
        if not DOC.is_file() or DOC.read_text(encoding="utf-8") != text:
            print(f"docs/cli.md is out of date: run {REGENERATE}", file=sys.stderr)
            return 1
        return 0
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
