"""Typed configuration: dataclasses with help text → command-line options (and back).

A config is a dataclass whose fields carry `metadata={"help": ...}` (and optionally "choices").
`parse_config(cls, argv)` builds an argparse parser from it, so `--help` documents every option with its
default; ROS nodes declare the same fields as ROS parameters (see each node), so a value can come from the
command line (`--mode lockstep`) or from `--ros-args -p mode:=lockstep`.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any, Sequence, TypeVar

T = TypeVar("T")


def option(default: Any, help: str, choices: Sequence[Any] | None = None):  # noqa: A002 (argparse's name)
    """A dataclass field with help text (and allowed values) for the command line and ROS parameters."""
    metadata = {"help": help}
    if choices is not None:
        metadata["choices"] = tuple(choices)
    return dataclasses.field(default=default, metadata=metadata)


def _field_type(field: dataclasses.Field) -> type:
    return type(field.default)


def build_parser(cls: type, prog: str | None = None, description: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=description or (cls.__doc__ or "").strip(),
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    for field in dataclasses.fields(cls):
        flag = "--" + field.name.replace("_", "-")
        kind = _field_type(field)
        help_text = field.metadata.get("help", "")
        choices = field.metadata.get("choices")
        if kind is bool:
            parser.add_argument(flag, dest=field.name, action=argparse.BooleanOptionalAction,
                                default=field.default, help=help_text)
        else:
            parser.add_argument(flag, dest=field.name, type=kind, default=field.default,
                                choices=choices, help=help_text)
    return parser


def parse_config(cls: type[T], argv: Sequence[str], prog: str | None = None) -> T:
    """Parse command-line options into a `cls` instance; exits with usage on bad input (argparse)."""
    namespace = build_parser(cls, prog).parse_args(list(argv))
    return cls(**vars(namespace))


def explicit_fields(cls: type, argv: Sequence[str]) -> set[str]:
    """Names of the fields given explicitly on the command line (these win over ROS parameters)."""
    given = set()
    for field in dataclasses.fields(cls):
        flag = "--" + field.name.replace("_", "-")
        if any(arg == flag or arg.startswith(flag + "=") or arg == "--no-" + flag[2:] for arg in argv):
            given.add(field.name)
    return given


def validate_choices(config: Any) -> None:
    """Raise ValueError naming the field when a value is not among its declared choices."""
    for field in dataclasses.fields(config):
        choices = field.metadata.get("choices")
        value = getattr(config, field.name)
        if choices is not None and value not in choices:
            raise ValueError(f"{field.name}: {value!r} is not one of {', '.join(map(str, choices))}")
