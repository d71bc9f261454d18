"""Checks of what a user hands in: command-line numbers, fields read from files, output paths.

Every stage reads numbers from somewhere a person typed them (an option, a `camera.json`, a
calibration file). A wrong one should stop the work before it starts, with a message that names
where it came from and what was expected, not a traceback from deep inside NumPy an hour later.

    number(value, where, ...)       a finite int or float in a range, or a FieldError naming `where`
    field(data, key, where, ...)    the same for data[key] of a JSON object read from a file
    json_object(data, where)        the parsed file must be a JSON object (not a list, not a number)
    option(kind, ...)               an argparse `type=` that refuses NaN, inf and out-of-range values
    output_file(path, what, ...)    an output file's location, checked (and its folder made) up front
    distinct_outputs(paths, ...)    no two outputs, and no output and input, are the same file

This module imports nothing heavy (no NumPy, no torch): the command line uses it before loading
any stage.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

_MISSING = object()


class FieldError(ValueError):
    """A value read from an option or a file that is missing, of the wrong type, not finite or out of range."""


def number(value: Any, where: str, *, integer: bool = False, minimum: float | None = None,
           maximum: float | None = None, above: float | None = None) -> int | float:
    """`value` as a finite int (`integer`) or float, within [`minimum`, `maximum`] and > `above`.

    Booleans and strings are refused (JSON `true` is not 1, `"0.5"` is not a number), as are an
    integer field given as 2.5 and NaN or infinity. `where` names the value in the error
    ("camera.json: fx", "--grasp").
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "null" if value is None else type(value).__name__
        raise FieldError(f"{where} must be {'an integer' if integer else 'a number'}, got {kind} {_show(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise FieldError(f"{where} must be finite, got {_show(value)}")
    if integer:
        if value != int(value):
            raise FieldError(f"{where} must be an integer, got {_show(value)}")
        value = int(value)
    else:
        try:
            value = float(value)
        except OverflowError:  # an integer with hundreds of digits
            raise FieldError(f"{where} is out of range: {str(value)[:20]}... ({len(str(value))} digits)") from None
    if minimum is not None and value < minimum:
        raise FieldError(f"{where} must be >= {minimum}, got {_show(value)}")
    if maximum is not None and value > maximum:
        raise FieldError(f"{where} must be <= {maximum}, got {_show(value)}")
    if above is not None and value <= above:
        raise FieldError(f"{where} must be > {above}, got {_show(value)}")
    return value


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"


def json_object(data: Any, where: str) -> dict:
    """`data` (a parsed JSON file) if it is an object; FieldError otherwise."""
    if not isinstance(data, dict):
        raise FieldError(f"{where} must hold a JSON object ({{...}}), got a JSON {_json_kind(data)}")
    return data


def field(data: Mapping, key: str, where: str, default: Any = _MISSING, **limits) -> int | float:
    """data[key] checked by `number` (limits as there); `default` when the key is absent, if given."""
    if key not in data:
        if default is _MISSING:
            raise FieldError(f"{where} lacks the field {key!r}")
        return default
    return number(data[key], f"{where}: {key}", **limits)


def number_list(value: Any, where: str, length: int | None = None, **limits) -> list:
    """A JSON list of numbers (each checked by `number`), of `length` items if given."""
    if not isinstance(value, list):
        raise FieldError(f"{where} must be a list of numbers, got {_json_kind(value)} {value!r}")
    if length is not None and len(value) != length:
        raise FieldError(f"{where} must hold {length} numbers, got {len(value)}")
    return [number(v, f"{where}[{k}]", **limits) for k, v in enumerate(value)]


def _json_kind(value: Any) -> str:
    names = {dict: "object", list: "list", str: "string", bool: "boolean", type(None): "null"}
    return names.get(type(value), "number" if isinstance(value, (int, float)) else type(value).__name__)


def option(kind: type = float, minimum: float | None = None, maximum: float | None = None,
           above: float | None = None):
    """An argparse `type=` for a number option: refuses non-numbers, NaN, inf and values out of range.

    argparse names the option in its message (`argument --grasp: invalid value: ...`) and exits 2.
    """
    def parse(text: str) -> int | float:
        if len(text) > 40:  # no option of handfold's takes a number that long
            raise argparse.ArgumentTypeError(f"{text[:20]}... ({len(text)} characters) is out of range")
        try:
            value = int(text) if kind is int else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}")
        try:
            return number(value, "the value", integer=kind is int, minimum=minimum, maximum=maximum, above=above)
        except FieldError as err:
            raise argparse.ArgumentTypeError(str(err).replace("the value ", "", 1))

    parse.__name__ = kind.__name__  # argparse shows the type's name in some messages
    return parse


def output_file(path: str | Path, what: str, make_parent: bool = True) -> Path:
    """Check, before any work, that a file can be written at `path`; make its folder if missing.

    Refuses (OSError naming `what` and the path) a path that is a folder, a parent that is a file,
    and a folder that cannot be written into.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder; give a file name")
    parent = path.parent
    for folder in (parent, *parent.parents):
        if folder.exists():
            if not folder.is_dir():
                raise NotADirectoryError(f"{what} {path}: {folder} is a file, not a folder")
            break
    if not parent.exists():
        if not make_parent:
            raise FileNotFoundError(f"{what} {path}: the folder {parent} does not exist")
        parent.mkdir(parents=True, exist_ok=True)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"{what} {path}: cannot write into {parent}")
    if path.exists() and not os.access(path, os.W_OK):
        raise PermissionError(f"{what} {path} exists and cannot be replaced (read-only)")
    return path


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file (after resolving links and `..`), existing or not."""
    a, b = Path(a), Path(b)
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def distinct_outputs(outputs: Mapping[str, str | Path], inputs: Iterable[str | Path] = ()) -> None:
    """Refuse (ValueError) when two named outputs are one file, or an output is one of `inputs`."""
    named = list(outputs.items())
    for k, (name_a, a) in enumerate(named):
        for name_b, b in named[k + 1:]:
            if same_file(a, b):
                raise ValueError(f"the {name_a} and the {name_b} would both be {a}: choose another name")
        for source in inputs:
            if same_file(a, source):
                raise ValueError(f"the {name_a} {a} is an input of this command; writing it would destroy it")
