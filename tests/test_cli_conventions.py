"""The flags every command shares (--quiet, --no-progress, --json) and a bare ``simgen``."""

from __future__ import annotations

import argparse
import json

import pytest

from simgen import cli


def parsers(name: str) -> list[tuple[str, argparse.ArgumentParser]]:
    """The parser of a command, or of each of its subcommands (``export coco``, ...)."""
    try:
        parser, _ = cli.command_parser(name)
    except ModuleNotFoundError as e:
        if e.name == "torch":
            pytest.skip("the trainer is not installed")
        raise
    if parser._subparsers is None:
        return [(name, parser)]
    (choices,) = [a.choices for a in parser._subparsers._group_actions]
    return [(f"{name} {sub}", p) for sub, p in choices.items()]


def flags(parser: argparse.ArgumentParser) -> set[str]:
    return set(parser._option_string_actions)


@pytest.mark.parametrize("name", list(cli.COMMANDS))
def test_every_command_has_the_shared_flags(name):
    for label, parser in parsers(name):
        have = flags(parser)
        assert "--quiet" in have, f"simgen {label} lacks --quiet"
        if name in cli.PROGRESS_COMMANDS:
            assert "--no-progress" in have, f"simgen {label} shows a bar but lacks --no-progress"
        if name in cli.JSON_COMMANDS:
            assert "--json" in have, f"simgen {label} lacks --json"


def test_the_flag_tables_name_real_commands():
    assert cli.PROGRESS_COMMANDS <= set(cli.COMMANDS)
    assert cli.JSON_COMMANDS <= set(cli.COMMANDS)


def test_bare_simgen_is_a_usage_error(capsys):
    assert cli.main([]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert len(captured.err.splitlines()) == 1  # one line, as every error (test_hostile.py)
    assert "a command is required" in captured.err and "simgen --help" in captured.err
    for name in cli.COMMANDS:
        assert name in captured.err
    with pytest.raises(SystemExit) as e:
        cli.main(["--help"])
    assert e.value.code == 0


def test_quiet_prints_nothing_and_json_prints_one_object(synthetic_dataset, tmp_path, capsys):
    data = synthetic_dataset("clean", frames=4, frames_per_shard=2)
    commands = [  # each runs twice: --force where the second run replaces the first's output
        ["info", str(data)],
        ["overlap", str(data)],
        ["preview", str(data), "--out", str(tmp_path / "p.png")],
        ["view", str(data), "--out", str(tmp_path / "v.rrd"), "--no-progress", "--force"],
        ["export", "hf", str(data), "--out", str(tmp_path / "hf"), "--split", "train",
         "--no-progress", "--force"],
    ]
    for argv in commands:
        if argv[0] == "view":
            pytest.importorskip("rerun")
        if argv[0] == "export":
            pytest.importorskip("datasets")
        assert cli.main([*argv, "--quiet"]) == 0, argv
        captured = capsys.readouterr()
        assert captured.out == "", argv
        if argv[0] in cli.JSON_COMMANDS:
            assert cli.main([*argv, "--json"]) == 0, argv
            json.loads(capsys.readouterr().out)  # one JSON object, nothing else


def _env_without_a_gl_choice() -> dict[str, str]:
    import os

    return {k: v for k, v in os.environ.items()
            if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "SIMGEN_CLASSIC_DRIVER")}


def test_no_command_imports_mujoco_before_its_gl_backend_is_chosen():
    """MuJoCo binds its OpenGL backend when it is imported: a parser that imports it (as
    simgen scene's once did through the harbour builder) leaves a render without one."""
    import subprocess
    import sys

    code = ("import sys\nfrom simgen import cli\nfor name in cli.COMMANDS:\n"
            "    try:\n        cli.command_parser(name)\n    except ModuleNotFoundError:\n"
            "        pass\n    if 'mujoco' in sys.modules:\n        print(name)\n        break\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=_env_without_a_gl_choice(), timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "", done.stdout + done.stderr


def test_a_classic_render_chooses_its_own_gl_backend(tmp_path):
    """As a user runs it: a fresh shell with no MUJOCO_GL (the tests' own process has one)."""
    import subprocess
    import sys

    out = tmp_path / "c"
    done = subprocess.run([sys.executable, "-m", "simgen", "render", "--renderer", "classic",
                           "--frames", "1", "--height", "16", "--width", "24", "--no-progress",
                           "--out", str(out)], capture_output=True, text=True,
                          env=_env_without_a_gl_choice(), timeout=300)
    assert done.returncode == 0, done.stderr
    assert (out / "dataset.json").is_file()
