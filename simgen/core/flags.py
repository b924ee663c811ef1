"""Settings that carry their own flags: one declaration per setting, as ``train/config.py``.

A field made with :func:`setting` holds its flag's name, help, group, choices and numeric
bounds. From the fields alone come the flags (:func:`add_setting_arguments`), the values read back
from them (:func:`values_from_args`), the bounds check every settings class runs in
``__post_init__`` (:func:`check_bounds`), and the flags of a remake command built from a
shard's recorded JSON (:func:`command_flags`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from simgen.core.errors import UsageError


def setting(default: Any = dataclasses.MISSING, help: str | None = None, *,
            flag: str | None = None, group: str | None = None, metavar: str | None = None,
            choices: tuple[Any, ...] | None = None, low: float | None = None,
            high: float | None = None, type: Callable[[str], Any] | None = None,
            cli: bool = True) -> Any:
    """A dataclass field with what its flag needs.

    Args:
        default: the field's default.
        help: the flag's help text.
        flag: the flag's name when not ``--field-name`` (``--fovy`` for ``fovy_deg``).
        group: argparse group title (None: the group the caller passes).
        metavar: shown in help; ``a|b|c`` for choices.
        choices: the valid values (checked by the class).
        low, high: inclusive bounds of a number (checked by :func:`check_bounds`, which also
            refuses NaN and infinities); None: unbounded on that side.
        type: how the flag's text becomes the value (default: the default's type).
        cli: False for fields with no flag.
    """
    meta = {"help": help, "flag": flag, "group": group, "metavar": metavar, "choices": choices,
            "low": low, "high": high, "type": type, "cli": cli}
    return dataclasses.field(default=default, metadata=meta)


def flag_of(field: dataclasses.Field) -> str:
    """``--fovy`` (the metadata's flag) or ``--field-name``."""
    return field.metadata.get("flag") or "--" + field.name.replace("_", "-")


def cli_fields(cls: type) -> list[dataclasses.Field]:
    """The fields of ``cls`` that have a flag."""
    return [f for f in dataclasses.fields(cls) if f.metadata.get("cli", False)]


def add_setting_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
                  skip: Iterable[str] = (), groups: dict | None = None) -> None:
    """One flag per field of ``cls`` with flag metadata (but ``skip``).

    Args:
        parser: the parser or group flags without a ``group`` go to.
        cls: a settings dataclass whose fields were made with :func:`setting`.
        skip: field names declared elsewhere (``--seed``, shared by several settings).
        groups: argparse groups by title, shared between calls (filled in here).
    """
    groups = {} if groups is None else groups
    skip = set(skip)
    for f in cli_fields(cls):
        if f.name in skip:
            continue
        meta = f.metadata
        target = parser
        if meta["group"] is not None:
            if meta["group"] not in groups:
                groups[meta["group"]] = parser.add_argument_group(meta["group"])
            target = groups[meta["group"]]
        default = None if f.default is dataclasses.MISSING else f.default
        kw: dict[str, Any] = {"dest": f.name, "default": default, "help": meta["help"]}
        if isinstance(default, bool):
            kw["action"] = "store_true"
        else:
            kw["type"] = meta["type"] or (type(default) if default is not None else str)
            kw["metavar"] = meta["metavar"] or (
                "|".join(map(str, meta["choices"])) if meta["choices"]
                else flag_of(f)[2:].upper().replace("-", "_"))
        target.add_argument(flag_of(f), **kw)


def values_from_args(cls: type, args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of ``cls`` from the flags :func:`add_setting_arguments` added."""
    return {f.name: getattr(args, f.name) for f in cli_fields(cls) if hasattr(args, f.name)}


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _bounds(low: float | None, high: float | None) -> str:
    if low is not None and high is not None:
        return f"in {_number(low)}..{_number(high)}"
    return f">= {_number(low)}" if low is not None else f"<= {_number(high)}"


def check_bounds(obj: Any, names: Iterable[str] | None = None,
                 word: Callable[[dataclasses.Field], str] = flag_of) -> None:
    """Refuse a number that is not finite or lies outside its field's ``low``/``high``.

    Integers (a field whose default or ``type`` is int) must be integers. None passes (the
    field's "default of the formation" and the like).

    Args:
        obj: a settings dataclass instance.
        names: the fields to check (None: all with bounds).
        word: how a field is named in the message (its flag by default).

    Raises:
        UsageError: ``--frames 0: must be an integer in 1..1000000``.
    """
    chosen = None if names is None else set(names)
    for f in dataclasses.fields(obj):
        low, high = f.metadata.get("low"), f.metadata.get("high")
        if (low is None and high is None) or (chosen is not None and f.name not in chosen):
            continue
        value = getattr(obj, f.name)
        if value is None:
            continue
        integer = (isinstance(f.default, int) and not isinstance(f.default, bool)) \
            or f.metadata.get("type") is int
        what = "an integer" if integer else "a finite number"
        if integer:
            ok = not isinstance(value, bool) and isinstance(value, (int, np.integer))
        else:
            ok = (not isinstance(value, bool) and isinstance(value, (int, float, np.number))
                  and math.isfinite(value))
        ok = ok and (low is None or value >= low) and (high is None or value <= high)
        if not ok:
            raise UsageError(f"{word(f)} {value!r}: must be {what} {_bounds(low, high)}")


def command_flags(cls: type, values: Mapping[str, Any], skip: Iterable[str] = (),
                  changed_only: bool = False) -> list[str]:
    """``--flag value`` for each flagged field of ``cls`` found in ``values`` (a shard's
    recorded JSON); None values are left out, and with ``changed_only`` the defaults too."""
    parts = []
    skip = set(skip)
    for f in cli_fields(cls):
        if f.name in skip or f.name not in values or values[f.name] is None:
            continue
        value = values[f.name]
        if changed_only and f.default is not dataclasses.MISSING and value == f.default:
            continue
        if isinstance(f.default, bool):
            if value:
                parts.append(flag_of(f))
        else:
            parts.append(f"{flag_of(f)} {value}")
    return parts


# ---------------------------------------------------------------------------------------------
# Flags several commands share, declared once

#: name -> (flag, keyword arguments of ``add_argument``); help may be given per command.
SHARED_FLAGS: dict[str, tuple[str, dict[str, Any]]] = {
    "renderer": ("--renderer", {
        "default": None, "metavar": "filament|classic",
        "help": "filament: physically based (Vulkan); classic: MuJoCo's OpenGL (default: "
                "filament where it starts, else classic with a notice)"}),
    "seed": ("--seed", {"type": int, "default": 0, "help": "seed"}),
    "no_progress": ("--no-progress", {"action": "store_true", "help": "no progress bar"}),
    "workers": ("--workers", {"type": int, "default": 1, "help": "worker processes"}),
}


def add_shared_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup, name: str,
                        **overrides: Any) -> None:
    """Add the shared flag ``name`` (:data:`SHARED_FLAGS`), with this command's help text or
    metavar in ``overrides``."""
    flag, kw = SHARED_FLAGS[name]
    parser.add_argument(flag, dest=name, **{**kw, **overrides})
