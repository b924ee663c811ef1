"""Defaults that agree: each settings class's default is its flag's, and a class built from a
settings class (the network from TrainConfig) defaults to what the settings default to."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
from pathlib import Path

import pytest

from simgen.cli import command_parser
from simgen.core.flags import cli_fields, values_from_args

REPO = Path(__file__).resolve().parents[1]

#: Settings class -> the commands whose parsers carry its flags: (command, argv it needs, the
#: command's own function from parsed flags to the settings, None: values_from_args).
COMMANDS: dict[str, list[tuple[str, list[str], str | None]]] = {
    "simgen.render.shard.RenderPlan": [("render", [], None)],
    "simgen.harbour.config.SceneConfig": [("render", [], None), ("scene", [], None)],
    "simgen.harbour.look.LookConfig": [("render", [], None)],
    "simgen.render.sensor.SensorConfig": [("render", [], None)],
    "simgen.formations.FormationConfig": [("render", [], None), ("overlap", [], None)],
    "simgen.corrupt.settings.CorruptSettings": [
        ("corrupt", ["--noisy", "2"], "simgen.corrupt.cli.settings_from_args")],
    "train.config.TrainConfig": [("train", ["--data", "d"], "train.cli.config_from_args")],
}
#: (command, class, field) whose flag's default is not the field's on purpose, and why.
DIFFERENT = {
    # --renderer's None picks Filament where it starts, else classic with a notice
    ("render", "RenderPlan", "renderer"),
    # None tells "--formation given" apart from a DIR's own formation
    ("overlap", "FormationConfig", "formation"),
}


def settings_classes() -> set[str]:
    """Every dataclass in simgen, train and lab with a field made by ``setting()``."""
    found = set()
    for package in ("simgen", "train", "lab"):
        for path in sorted((REPO / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.ClassDef) and any(
                        isinstance(call, ast.Call) and getattr(call.func, "id", "") == "setting"
                        for call in ast.walk(node)):
                    module = ".".join(path.relative_to(REPO).with_suffix("").parts)
                    found.add(f"{module}.{node.name}")
    return found


def load(name: str) -> type:
    module, _, cls = name.rpartition(".")
    return getattr(importlib.import_module(module), cls)


def test_every_settings_class_is_checked_here():
    assert settings_classes() == set(COMMANDS)


@pytest.mark.parametrize("name, command, argv, convert",
                         [(n, *use) for n, uses in COMMANDS.items() for use in uses])
def test_each_field_default_is_its_flags(name, command, argv, convert):
    cls = load(name)
    parser, _ = command_parser(command)
    args = parser.parse_args(argv)
    if convert is None:
        parsed = values_from_args(cls, args)
    else:  # the settings the command builds: compare every field
        settings = load(convert)(args)
        parsed = {f.name: getattr(settings, f.name) for f in cli_fields(cls)}
    fields = {f.name: f for f in cli_fields(cls)}
    given = {arg[2:].replace("-", "_") for arg in argv if arg.startswith("--")}
    assert parsed, f"simgen {command} has no flag of {cls.__name__}"
    wrong = {k: (v, fields[k].default) for k, v in parsed.items()
             if (command, cls.__name__, k) not in DIFFERENT and k not in given
             and fields[k].default is not dataclasses.MISSING and v != fields[k].default}
    assert wrong == {}, f"simgen {command}: flag default != {cls.__name__} default"


def disagreements(function, settings: type) -> dict[str, tuple]:
    """Parameters of ``function`` named as fields of ``settings`` whose defaults differ."""
    defaults = {f.name: f.default for f in dataclasses.fields(settings)
                if f.default is not dataclasses.MISSING}
    return {p.name: (p.default, defaults[p.name])
            for p in inspect.signature(function).parameters.values()
            if p.name in defaults and p.default is not inspect.Parameter.empty
            and p.default != defaults[p.name]}


def test_the_network_defaults_to_the_configs_settings():
    pytest.importorskip("torch")
    from train.config import TrainConfig
    from train.models.net import CollaborativeNet

    assert disagreements(CollaborativeNet.__init__, TrainConfig) == {}

    def paper_net(model: str, decoder: str = "paper", levels: int = 1) -> None:
        """A constructor whose decoder default is not the config's."""

    assert disagreements(paper_net, TrainConfig) == {"decoder": ("paper", "skip")}
