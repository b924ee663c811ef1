"""docs/cli.md is generated from the real parsers (simgen.cli_reference) and kept in step."""

from __future__ import annotations

import argparse
import dataclasses
import re

import pytest

from simgen import cli, cli_reference

STALE = f"docs/cli.md is out of date: run {cli_reference.REGENERATE}"


@pytest.fixture(scope="module")
def page() -> str:
    try:
        return cli_reference.markdown()
    except ModuleNotFoundError as e:
        if e.name == "torch":
            pytest.skip("the trainer is not installed")
        raise


@pytest.fixture(scope="module")
def all_parsers(page) -> list[tuple[str, argparse.ArgumentParser]]:
    return [(prog, parser) for prog, _, parser in cli_reference.parsers()]


def sections(text: str) -> dict[str, str]:
    """prog ("simgen render", "simgen export coco") -> the text of its section."""
    parts = re.split(r"^#{2,3} (simgen[^\n]*)\n", text, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def row(section: str, flag: str) -> list[str]:
    """The cells of the table row of ``flag`` (``--frames``) in a section."""
    for line in section.splitlines():
        if line.startswith(f"| `{flag}`"):
            return [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
    raise AssertionError(f"no row for {flag}")


def test_the_committed_page_is_the_generated_one(page):
    assert cli_reference.DOC.is_file(), STALE
    assert cli_reference.DOC.read_text(encoding="utf-8") == page, STALE


def test_check_says_how_to_regenerate(page, tmp_path, monkeypatch, capsys):
    stale = tmp_path / "cli.md"
    stale.write_text(page + "a hand edit\n", encoding="utf-8")
    monkeypatch.setattr(cli_reference, "DOC", stale)
    assert cli_reference.main(["--check"]) == 1
    assert capsys.readouterr().err.strip() == STALE
    stale.write_text(page, encoding="utf-8")
    assert cli_reference.main(["--check"]) == 0
    assert capsys.readouterr().out == ""


def test_every_command_and_subcommand_has_a_section(page, all_parsers):
    found = sections(page)
    for name in cli.COMMANDS:
        parser, _ = cli.command_parser(name)
        assert f"simgen {name}" in found, name
        for sub, _, _ in cli_reference.subcommands(parser):
            assert f"simgen {name} {sub}" in found, (name, sub)
    assert list(found) == ["simgen", *(prog for prog, _ in all_parsers)]  # in the CLI's order


def test_no_flag_of_any_parser_is_missing(page, all_parsers):
    found = sections(page)
    for prog, parser in [("simgen", cli._top_parser()), *all_parsers]:
        text = found[prog]
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if prog == "simgen" and not action.option_strings:
                continue  # COMMAND: the commands table
            if action.option_strings:
                for flag in action.option_strings:
                    assert f"`{flag}`" in text, f"{prog} {flag} is not on docs/cli.md"
            else:
                name = cli_reference._escape(cli_reference._metavar(action))
                assert f"| {name} (positional" in text, f"{prog} {name} is not on docs/cli.md"


def test_a_default_and_bounds_come_from_the_settings(page):
    from simgen.formations import FormationConfig

    fields = {f.name: f for f in dataclasses.fields(FormationConfig)}
    render = sections(page)["simgen render"]
    frames = row(render, "--frames")
    assert frames[2] == f"`{fields['frames'].default}`"
    assert f"integer {fields['frames'].metadata['low']}..{fields['frames'].metadata['high']}" \
        in frames[1]
    height = row(render, "--height")
    low, high = fields["height"].metadata["low"], fields["height"].metadata["high"]
    assert f"HEIGHT: integer {low}..{high}" == height[1]
    assert row(render, "--formation")[1] == "one of " + ", ".join(
        f"`{c}`" for c in fields["formation"].metadata["choices"])
    assert row(render, "--instances")[2] == "off"  # a flag without a value
    assert row(sections(page)["simgen evaluate"], "--split")[1] == \
        "one of `all`, `train`, `val`, `test`"  # the parser's own choices


def test_the_page_names_no_machine_path(page):
    assert not re.search(r"(?<![\w.])/(home|root|tmp|work|Users|usr)/", page)
