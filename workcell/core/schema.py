"""The strict TOML-to-dataclass loader behind the scenario files: typed conversion, numeric bounds
with their reasons, and errors that name the file and the dotted field.

:mod:`workcell.core.scenario` declares the sections as frozen dataclasses; this module knows nothing of
what they mean. A field's bounds come from :func:`bounded` (``gt`` = strictly greater, ...), a section's
cross-field checks from its ``_validate(ctx)`` method.
"""

from __future__ import annotations

import math
import types
import typing
from dataclasses import MISSING, field, fields, is_dataclass
from typing import Any, Literal

from workcell.core.errors import InputError


def bounded(default: Any = MISSING, *, gt: float | None = None, ge: float | None = None,
          lt: float | None = None, le: float | None = None, why: str | None = None) -> Any:
    """A dataclass field with numeric bounds that the loader enforces (``gt`` = strictly greater, ...);
    ``why``: the reason for the bounds, quoted in the error (docs/scenarios.md lists them all)."""
    meta: dict[str, Any] = {k: v for k, v in (("gt", gt), ("ge", ge), ("lt", lt), ("le", le)) if v is not None}
    if why is not None:
        meta["why"] = why
    return field(default=default, metadata=meta)


class Context:
    """Where a value came from: the file and the dotted path of the table being read."""

    def __init__(self, source: str, prefix: str = "") -> None:
        self.source = source
        self.prefix = prefix

    def child(self, key: str | int) -> Context:
        if isinstance(key, int):
            return Context(self.source, f"{self.prefix}[{key}]")
        name = key if key.replace("_", "a").isalnum() and key.isascii() else repr(key)  # a quoted TOML key as such
        return Context(self.source, f"{self.prefix}.{name}" if self.prefix else name)

    def fail(self, problem: str, key: str | None = None) -> typing.NoReturn:
        where = self.child(key).prefix if key else self.prefix
        raise InputError(self.source, where or None, problem)


_HINTS: dict[type, dict[str, Any]] = {}


def hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def build(cls: type, data: Any, ctx: Context) -> Any:
    if not isinstance(data, dict):
        ctx.fail(f"expected a table, got {_type_name(data)}")
    known = {f.name for f in fields(cls) if f.name != "source"}
    for key in data:
        if key not in known:
            ctx.fail("unknown key", key)
    type_hints = hints(cls)
    values: dict[str, Any] = {}
    for f in fields(cls):
        if f.name == "source":
            continue
        if f.name not in data:
            if f.default is MISSING and f.default_factory is MISSING:
                ctx.fail("missing required key", f.name)
            continue
        value = _convert(type_hints[f.name], data[f.name], ctx.child(f.name))
        check_bounds(f.metadata, value, ctx.child(f.name))
        values[f.name] = value
    obj = cls(**values)
    validate = getattr(obj, "_validate", None)
    if validate is not None:
        validate(ctx)
    return obj


def check_bounds(meta: typing.Mapping[str, Any], value: Any, ctx: Context) -> None:
    if value is None or not meta:
        return
    counted = isinstance(value, tuple)  # a list's bounds are on its length
    if counted:
        value = len(value)
    noun = " entries" if counted else ""
    for key, ok, op in (("gt", lambda b: value > b, ">"), ("ge", lambda b: value >= b, ">="),
                        ("lt", lambda b: value < b, "<"), ("le", lambda b: value <= b, "<=")):
        if key in meta and not ok(meta[key]):
            shown = f"{value}{noun}" if counted else repr(value)
            ctx.fail(f"{shown} must be {op} {meta[key]:g} ({allowed_range(meta)}{noun})"
                     + (f": {meta['why']}" if "why" in meta else ""))


def allowed_range(meta: typing.Mapping[str, Any]) -> str:
    """The allowed range of a bounded field, as the loader's errors and docs/scenarios.md state it."""
    lo = f"> {meta['gt']:g}" if "gt" in meta else f">= {meta['ge']:g}" if "ge" in meta else ""
    hi = f"< {meta['lt']:g}" if "lt" in meta else f"<= {meta['le']:g}" if "le" in meta else ""
    return "allowed " + (f"{lo} and {hi}" if lo and hi else lo or hi)


def _type_name(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)


def _convert(hint: Any, value: Any, ctx: Context) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, ctx)
    if origin is Literal:
        if not isinstance(value, str) or value not in args:
            ctx.fail(f"{value!r} is not one of {', '.join(repr(a) for a in args)}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            ctx.fail(f"expected a list, got {_type_name(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            if not value:
                ctx.fail("must not be empty")
            return tuple(_convert(args[0], v, ctx.child(i)) for i, v in enumerate(value))
        if len(value) != len(args):
            ctx.fail(f"expected {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, ctx.child(i)) for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if is_dataclass(hint):
        return build(hint, value, ctx)
    if hint is bool:
        if not isinstance(value, bool):
            ctx.fail(f"expected true or false, got {_type_name(value)}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            ctx.fail(f"expected a whole number, got {_type_name(value)}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            ctx.fail(f"expected a number, got {_type_name(value)}")
        if not math.isfinite(value):
            ctx.fail(f"{value!r} is not a finite number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            ctx.fail(f"expected a string, got {_type_name(value)}")
        if not value.strip():
            ctx.fail("must not be empty")
        return value
    raise TypeError(f"scenario loader cannot convert {hint!r}")  # a bug in this module, not user input
