"""The ``simgen`` command line: a thin dispatcher over the library modules.

Each command lives in the module that does its work; that module provides
``add_arguments(parser)`` and ``main(args) -> int`` (or the names given in :data:`COMMANDS`).
Only the module of the command being run is imported, so ``simgen render`` never loads torch
and ``simgen --help`` loads nothing heavy.

Shared flags: every command takes ``--quiet``; those with a progress bar ``--no-progress``;
those whose result is data ``--json`` (see :data:`PROGRESS_COMMANDS`, :data:`JSON_COMMANDS`).
A bare ``simgen`` names the commands in one line on stderr and exits 2.

Errors: :class:`simgen.core.errors.UsageError` is printed as one line,
``simgen <command>: error: <message>``, with exit status 2 (argparse does the same for bad
flags); a :class:`simgen.core.errors.ResourceError` (no GL backend, a full disk, a dead worker,
another process writing the output) the same way with exit status 1. Ctrl-C exits with
130 after the command has removed its partial files; SIGTERM and SIGHUP (what ``kill``,
SLURM, systemd and docker send) are handled as Ctrl-C, with exit status 143 and 129.

numpy's CPU dispatch is pinned to an AVX2 host's before any command imports numpy, so every
x86-64 host computes a dataset's bytes alike (:mod:`simgen.core.dispatch`).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from typing import NoReturn

from simgen import __version__
from simgen.core.dispatch import pin_numpy_dispatch
from simgen.core.errors import ResourceError, UsageError
from simgen.core.files import os_error_message

#: command -> (module, add-arguments function, main function, one-line help)
COMMANDS: dict[str, tuple[str, str, str, str]] = {
    "render": ("simgen.render.cli", "add_arguments", "main",
               "render a multi-drone dataset (RGB, depth, segmentation, poses) into HDF5 shards"),
    "scene": ("simgen.harbour.cli", "add_arguments", "main",
              "write the harbour scene as MJCF (with its textures) for MuJoCo's viewer"),
    "corrupt": ("simgen.corrupt.cli", "add_arguments", "main",
                "perturb the first N cameras of a dataset into a new dataset"),
    "overlap": ("simgen.overlap", "add_arguments", "main",
                "field-of-view overlap of the cameras on the ground plane"),
    "preview": ("simgen.preview", "add_arguments", "main",
                "a PNG of one frame: RGB, depth and segmentation of every camera"),
    "info": ("simgen.info", "add_arguments", "main",
             "summarise a dataset or shard and validate it against the schema"),
    "export": ("simgen.export", "add_arguments", "main",
               "export a dataset: coco (instance labels, COCO JSON), hf (a Hugging Face dataset)"),
    "view": ("simgen.view", "add_arguments", "main",
             "a Rerun recording (.rrd) of a dataset: poses, frustums, depth in 3-D, seg, boxes"),
    "train": ("train.cli", "add_train_arguments", "train_main",
              "train a GNN (baseline, baseline-mp, mp, mp-pose, mp-att) on datasets"),
    "evaluate": ("train.cli", "add_evaluate_arguments", "evaluate_main",
                 "evaluate a checkpoint on a dataset (depth errors, mIoU)"),
    "demo": ("lab.demo", "add_arguments", "main",
             "the whole pipeline, small, on the CPU: render, corrupt, train, evaluate, report"),
    "experiment": ("lab.experiment", "add_arguments", "main",
                   "reproduce the paper's tables on generated data"),
}


#: Commands that render: the OpenGL backend is chosen before they import mujoco (their
#: modules import it lazily).
GL_COMMANDS = {"render", "demo", "experiment"}

#: The flags every command shares (tests/test_cli_conventions.py checks each parser):
#: commands that show a progress bar take ``--no-progress``;
PROGRESS_COMMANDS = {"render", "corrupt", "export", "view", "train", "evaluate", "demo",
                     "experiment"}
#: commands whose result is data take ``--json`` (one JSON object on stdout; ``evaluate``
#: prints its metrics as JSON always, and its ``--json FILE`` also writes them to a file);
JSON_COMMANDS = {"overlap", "info", "export", "view", "evaluate"}
#: and every command takes ``--quiet`` (nothing on stdout; errors still go to stderr), added
#: here to the commands that do not define it (a command of subcommands, ``export``, defines
#: it on each subcommand).
QUIET_HELP = "print nothing but errors (which go to stderr); no progress bar"


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a flag's default unless it is None or the help text already states it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default is None or "default" in text or action.default is argparse.SUPPRESS:
            return text
        if isinstance(action.default, bool) and not action.default:
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage is one ``--help`` away)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}; see {self.prog} --help\n")


def _top_parser() -> argparse.ArgumentParser:
    lines = "\n".join(f"  {name:<11} {spec[3]}" for name, spec in COMMANDS.items())
    parser = _Parser(
        prog="simgen",
        description="Multi-drone harbour datasets on MuJoCo, and the GNN trainer.",
        epilog=f"commands:\n{lines}\n\nRun 'simgen COMMAND --help' for a command's options.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"simgen {__version__}")
    parser.add_argument("command", choices=list(COMMANDS), metavar="COMMAND")
    return parser


def _no_torch(command: str) -> int:
    print(f"simgen {command}: error: torch is not installed; install the trainer with: "
          "pip install torch==2.13.0 'simgen[train]' (scripts/setup.sh does this)",
          file=sys.stderr)
    return 2


def command_parser(name: str) -> tuple[argparse.ArgumentParser, object]:
    """The parser of command ``name`` (with the shared flags) and its module."""
    module_name, add_name, _, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    parser = _Parser(
        prog=f"simgen {name}", description=help_text,
        formatter_class=_HelpFormatter,
    )
    getattr(module, add_name)(parser)
    if "--quiet" not in parser._option_string_actions and parser._subparsers is None:
        parser.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    return parser, module


@contextlib.contextmanager
def _quiet(args: argparse.Namespace) -> Iterator[None]:
    """With ``--quiet``: stdout to /dev/null and the progress bar off for the block."""
    if not getattr(args, "quiet", False):
        yield
        return
    if hasattr(args, "no_progress"):
        args.no_progress = True
    if isinstance(getattr(args, "progress", None), bool):
        args.progress = False
    with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
        yield


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised wherever the process is, as Ctrl-C raises KeyboardInterrupt:
    the same clean-up runs (partial files, locks, worker pools)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


#: The signals a command treats as Ctrl-C.
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def signals_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` (in the main thread
    only; elsewhere nothing changes). A second signal during the clean-up is ignored, so the
    clean-up finishes; the handlers before the block come back after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise Terminated(signum)

    before = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in before.items():
            signal.signal(s, h)


def exit_status(prog: str, command, *args: object) -> int:
    """Run ``command(*args)`` and answer its failures the command line's way: one line
    ``<prog>: error: <message>`` on stderr, exit status 2 for :class:`UsageError`, 1 for
    :class:`ResourceError` and OS errors (read-only file system, permission denied, ...),
    130 for Ctrl-C and 128 + the signal's number for SIGTERM (143) and SIGHUP (129), each
    after the command has removed its partial files.

    The one mapping of ``simgen <command>`` and ``python -m train``.

    Returns:
        the command's own status (None = 0), or the error's.
    """
    try:
        with signals_as_interrupt():
            return int(command(*args) or 0)
    except Terminated as e:
        print(f"{prog}: stopped by {signal.Signals(e.signum).name}; partial files were "
              "removed (where the command takes --resume, it finishes the rest)", file=sys.stderr)
        return 128 + e.signum
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; partial files were removed", file=sys.stderr)
        return 130
    except UsageError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except ResourceError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"{prog}: error: {os_error_message(e)}", file=sys.stderr)
        return 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``simgen`` console script; returns the exit status."""
    pin_numpy_dispatch()  # before any command imports numpy (simgen.core.dispatch)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        print(f"simgen: error: a command is required ({', '.join(COMMANDS)}); run "
              "'simgen --help' for what each does", file=sys.stderr)
        return 2
    if argv[0].startswith("-") or argv[0] not in COMMANDS:
        _top_parser().parse_args(argv[:1] or ["--help"])
        return 2
    name, rest = argv[0], argv[1:]
    main_name = COMMANDS[name][2]
    try:
        parser, module = command_parser(name)  # none of them imports mujoco yet
    except ModuleNotFoundError as e:
        if e.name == "torch":
            return _no_torch(name)
        raise
    args = parser.parse_args(rest)
    command = getattr(module, main_name)
    if name in GL_COMMANDS:  # the one place a command's OpenGL backend is chosen
        def command(args, run=command):
            from simgen.render.backend import select_gl_backend

            select_gl_backend()  # a bad MUJOCO_GL is one line, as any other error
            return run(args)
    try:
        with _quiet(args):
            return exit_status(f"simgen {name}", command, args)
    except ModuleNotFoundError as e:
        if e.name != "torch":
            raise
        return _no_torch(name)
    except KeyboardInterrupt:
        print(f"simgen {name}: interrupted; partial files were removed", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
