"""Settings that carry their own flags: one declaration per setting, for the generator's
settings and the trainer's (``train/config.py``) alike.

A field made with :func:`setting` holds its flag's name, help, group, choices and numeric
bounds. From the fields alone come the flags (:func:`add_setting_arguments`), the values read back
from them (:func:`values_from_args`), the bounds check every settings class runs in
``__post_init__`` (:func:`check_bounds`), and the flags of a remake command built from a
shard's recorded JSON (:func:`command_flags`).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from simgen.core.errors import UsageError


def setting(default: Any = dataclasses.MISSING, help: str | None = None, *,
            flag: str | None = None, group: str | None = None,
            metavar: str | tuple[str, ...] | None = None,
            choices: tuple[Any, ...] | None = None, low: float | None = None,
            high: float | None = None, type: Callable[[str], Any] | None = None,
            cli: bool = True) -> Any:
    """A dataclass field with what its flag needs.

    Args:
        default: the field's default.
        help: the flag's help text.
        flag: the flag's name when not ``--field-name`` (``--fovy`` for ``fovy_deg``).
        group: argparse group title (None: the group the caller passes).
        metavar: shown in help; ``a|b|c`` for choices; a tuple for a flag of several values.
        choices: the valid values (checked by the class).
        low, high: inclusive bounds of a number (checked by :func:`check_bounds`, which also
            refuses NaN and infinities); None: unbounded on that side.
        type: how the flag's text becomes the value (default: from the annotation, see
            :func:`setting_argument`).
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


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """The evaluated annotations of ``cls`` ({} where one names a type not importable here)."""
    try:
        return typing.get_type_hints(cls)
    except (NameError, TypeError):
        return {}


def _unwrap_optional(hint: Any) -> Any:
    """``int | None`` -> ``int``."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return args[0] if len(args) == 1 else hint
    return hint


def _ints(text: str) -> tuple[int, ...]:
    """``8,8,4`` -> ``(8, 8, 4)``: the flag of a ``tuple[int, ...]`` field."""
    try:
        return tuple(int(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated integers") from None


def _scalar_type(cls: type, f: dataclasses.Field) -> Any:
    """The type of one value of ``f``: its ``type``, else its annotation's (an element's for
    a tuple), else its default's; None where none says."""
    if f.metadata.get("type") is not None:
        return f.metadata["type"]
    hint = _unwrap_optional(_hints(cls).get(f.name))
    if typing.get_origin(hint) is tuple:
        hint = typing.get_args(hint)[0]
    if isinstance(hint, type):
        return hint
    return None if f.default is dataclasses.MISSING or f.default is None else type(f.default)


def setting_argument(cls: type, f: dataclasses.Field,
                     **overrides: Any) -> tuple[str, dict[str, Any]]:
    """The ``add_argument`` call of one field of ``cls``: its flag and keyword arguments.

    A bool is a switch (``store_false`` when it defaults to True, as ``--no-progress``); a
    ``tuple[str, ...]`` a repeated flag (``--data a --data b``); a ``tuple[int, ...]`` one
    comma-separated flag (``--decoder-channels 8,8,8,8,4``); a ``tuple[float, ...]`` one flag
    of several values (``--distortion -0.1 0.06 0 0``); a ``tuple[int, int]`` a flag of
    two values (``--resize H W``); anything else one value of the field's :func:`setting`
    ``type``, else its annotation's, else its default's. ``overrides`` replace keyword
    arguments (another command's help or default).
    """
    meta = f.metadata
    required = f.default is dataclasses.MISSING
    default = None if required else f.default
    kw: dict[str, Any] = {"dest": f.name, "default": default, "help": meta["help"]}
    hint = _unwrap_optional(_hints(cls).get(f.name))
    args = typing.get_args(hint)
    if isinstance(default, bool) or hint is bool:
        kw["action"] = "store_false" if default else "store_true"
    else:
        kw["metavar"] = meta["metavar"] or (
            "|".join(map(str, meta["choices"])) if meta["choices"]
            else flag_of(f)[2:].upper().replace("-", "_"))
        if meta["type"] is None and typing.get_origin(hint) is tuple and args[-1] is Ellipsis:
            if args[0] is str:
                kw.update(action="append", required=required, default=None)
            elif args[0] is float:  # several floats after one flag (--distortion k1 k2 p1 p2)
                kw.update(type=float, nargs="+", default=default)
            else:
                kw.update(type=_ints, default=",".join(map(str, default)) if default else None)
        elif meta["type"] is None and typing.get_origin(hint) is tuple:
            kw.update(type=args[0], nargs=len(args))
        else:
            kw["type"] = _scalar_type(cls, f) or str
    kw.update(overrides)
    return flag_of(f), kw


def add_setting_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
                          skip: Iterable[str] = (), groups: dict | None = None) -> None:
    """One flag per field of ``cls`` with flag metadata (but ``skip``); see
    :func:`setting_argument` for how a field's type becomes its flag's.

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
        target = parser
        group = f.metadata["group"]
        if group is not None:
            if group not in groups:
                groups[group] = parser.add_argument_group(group)
            target = groups[group]
        flag, kw = setting_argument(cls, f)
        target.add_argument(flag, **kw)


def add_setting_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
                         name: str, **overrides: Any) -> None:
    """The flag of the one field ``name`` of ``cls`` (another command's use of a setting:
    ``simgen evaluate``'s ``--batch-size``), with ``overrides`` of its keyword arguments."""
    flag, kw = setting_argument(cls, settings_field(cls, name), **overrides)
    parser.add_argument(flag, **kw)


def settings_field(cls: type, name: str) -> dataclasses.Field:
    """The field ``name`` of the settings dataclass ``cls``."""
    return next(f for f in dataclasses.fields(cls) if f.name == name)


def values_from_args(cls: type, args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of ``cls`` from the flags :func:`add_setting_arguments` added."""
    return {f.name: getattr(args, f.name) for f in cli_fields(cls) if hasattr(args, f.name)}


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _bounds(low: float | None, high: float | None) -> str:
    if low is not None and high is not None:
        return f"in {_number(low)}..{_number(high)}"
    return f">= {_number(low)}" if low is not None else f"<= {_number(high)}"


def bounded_fields(cls: type) -> list[dataclasses.Field]:
    """The fields of ``cls`` with a ``low`` or ``high`` bound."""
    return [f for f in dataclasses.fields(cls)
            if f.metadata.get("low") is not None or f.metadata.get("high") is not None]


def bound_reason(cls: type, f: dataclasses.Field, value: Any) -> str | None:
    """Why ``value`` is not a valid value of the bounded field ``f`` of ``cls``
    (``must be an integer in 1..8192``), or None where it is (None always is: the field's
    "default of the formation" and the like). A tuple's values are checked one by one."""
    if value is None:
        return None
    low, high = f.metadata.get("low"), f.metadata.get("high")
    integer = _scalar_type(cls, f) is int
    what = "an integer" if integer else "a finite number"
    for v in value if isinstance(value, (tuple, list)) else (value,):
        if integer:
            ok = not isinstance(v, bool) and isinstance(v, (int, np.integer))
        else:
            ok = (not isinstance(v, bool) and isinstance(v, (int, float, np.number))
                  and math.isfinite(v))
        if not (ok and (low is None or v >= low) and (high is None or v <= high)):
            return f"must be {what} {_bounds(low, high)}"
    return None


def check_bounds(obj: Any, names: Iterable[str] | None = None,
                 word: Callable[[dataclasses.Field], str] = flag_of,
                 error: type[Exception] = UsageError) -> None:
    """Refuse a number that is not finite or lies outside its field's ``low``/``high``.

    Integers (a field whose ``type``, annotation or default is int) must be integers.

    Args:
        obj: a settings dataclass instance.
        names: the fields to check (None: all with bounds).
        word: how a field is named in the message (its flag by default).
        error: the exception raised (a subclass of UsageError: ``SceneConfigError``).

    Raises:
        error: ``--frames 0: must be an integer in 1..1000000``.
    """
    chosen = None if names is None else set(names)
    for f in bounded_fields(type(obj)):
        if chosen is not None and f.name not in chosen:
            continue
        value = getattr(obj, f.name)
        if (reason := bound_reason(type(obj), f, value)) is not None:
            raise error(f"{word(f)} {value!r}: {reason}")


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
        elif isinstance(value, (list, tuple)):  # a flag of several values (--area 0 0.4)
            parts.append(f"{flag_of(f)} {' '.join(map(str, value))}")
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
    "force": ("--force", {"action": "store_true", "help": "overwrite an existing output"}),
    "resume": ("--resume", {
        "action": "store_true",
        "help": "keep the shards an interrupted run of the same settings finished; an output "
                "already complete with these settings is left as it is"}),
    "verify": ("--verify", {"action": "store_true",
                            "help": "check every shard's sha256 against dataset.json first"}),
    # a range of a dataset's frames (the formation's --frames is a count, FormationConfig's)
    "shard_index": ("--shard-index", {
        "type": int, "default": 0, "metavar": "I",
        "help": "work on the shards i with i %% num-shards == I only (a batch scheduler's task "
                "index); whichever slice finishes last writes dataset.json"}),
    "num_shards": ("--num-shards", {
        "type": int, "default": 1, "metavar": "S",
        "help": "the number of slices the shards are split into"}),
    "frames": ("--frames", {"default": None, "metavar": "A:B",
                            "help": "frames to read, B excluded; default all"}),
}


def add_shared_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup, name: str,
                        **overrides: Any) -> None:
    """Add the shared flag ``name`` (:data:`SHARED_FLAGS`), with this command's help text or
    metavar in ``overrides``."""
    flag, kw = SHARED_FLAGS[name]
    parser.add_argument(flag, dest=name, **{**kw, **overrides})
