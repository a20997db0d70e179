"""Small settings files: one flat TOML table or one JSON object of ``key = value`` (numbers, strings, booleans and
lists of them), read and written the same way by every file gyroref keeps a physical description in
(:meth:`imu.sensor.SensorModel.load`, :meth:`smoother.device.DeviceProfile.load`).

Errors are :class:`~imu.errors.ImuError` whose message starts with ``"<what> <path>:"`` (e.g. ``sensor file
dev.toml: not valid TOML (...)``); the caller checks the keys and values and names the bad key the same way.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from imu.atomic import atomic_write
from imu.errors import ImuError

#: The file types a settings file may have (by its extension).
SETTINGS_SUFFIXES = (".toml", ".json")


def _suffix(path: Path, what: str) -> str:
    suffix = path.suffix.lower()
    if suffix not in SETTINGS_SUFFIXES:
        raise ImuError(f"{what} {path}: unknown extension '{path.suffix}'; use .toml or .json")
    return suffix


def read_settings(path: str | Path, what: str) -> dict[str, Any]:
    """The table of the settings file ``path`` (``.toml``: a flat table; ``.json``: one object).

    ``what`` names the kind of file in messages (``"sensor file"``). Raises :class:`ImuError` for an unknown
    extension, an unreadable file, invalid TOML/JSON or a file that is not one table/object.
    """
    path = Path(path)
    suffix = _suffix(path, what)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ImuError(f"{what} {path}: cannot read it ({exc.strerror})") from None
    try:
        values = tomllib.loads(raw.decode("utf-8")) if suffix == ".toml" else json.loads(raw)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ImuError(f"{what} {path}: not valid {suffix[1:].upper()} ({exc})") from None
    if not isinstance(values, dict):
        raise ImuError(f"{what} {path}: expected one table/object of field = value")
    return values


def settings_text(values: Mapping[str, Any], suffix: str) -> str:
    """``values`` as the text of a ``.toml`` (one ``key = value`` line each; ``None`` values left out, as TOML has
    no null) or ``.json`` file (indented; ``None`` as null)."""
    if suffix == ".json":
        return json.dumps(dict(values), indent=2) + "\n"
    return "".join(f"{key} = {toml_value(value)}\n" for key, value in values.items() if value is not None)


def write_settings(path: str | Path, values: Mapping[str, Any], what: str, overwrite: bool = False) -> Path:
    """Write ``values`` as the settings file ``path`` (type by its extension), atomically; refuses to replace an
    existing file unless ``overwrite`` (:func:`imu.atomic.atomic_write`). Returns the path."""
    path = Path(path)
    text = settings_text(values, _suffix(path, what))

    def write(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")

    return atomic_write(path, write, overwrite=overwrite)


def toml_value(value: Any) -> str:
    """One TOML value: a string, bool, int, float (nan, ±inf) or a list of those."""
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, Sequence):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise ImuError(f"settings file: cannot write {value!r} ({type(value).__name__}) as a TOML value")
