"""Reading a scenario file (:func:`read_toml`), ``--set`` overrides (:func:`parse_value`,
:func:`apply_overrides`) and both together, resolved (:func:`load_scenario`)."""

from __future__ import annotations

import copy
import os
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from handplan.exceptions import ScenarioError
from handplan.nesting import toml_nesting
from handplan.scenario.resolve import resolve
from handplan.scenario.schema import DEFAULT_SCENARIO, MAX_SCENARIO_BYTES, MAX_TOML_DEPTH, SCHEMA, _err, _suggest


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (number, bool, array, quoted string), else a bare string."""
    depth, _ = toml_nesting(f"v = {text}")
    if depth > MAX_TOML_DEPTH:
        raise ScenarioError(f"the value nests {depth} levels deep, more than {MAX_TOML_DEPTH}", source="--set",
                            value=text[:40])
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: dict, source: str | None = None) -> dict:
    """Set dotted keys (``{"contact.mu": 0.3}``) in a raw scenario.

    Raises:
        ScenarioError: For a key that is not ``section.field`` of the schema (nearest name suggested).
    """
    data = copy.deepcopy(data)
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) != 2:
            raise _err("--set keys are 'section.field', e.g. contact.mu=0.3", key, None, "--set")
        section, field = parts
        if section not in SCHEMA:
            raise _err(f"unknown section '{section}'{_suggest(section, SCHEMA)}", key, None, "--set")
        if field not in SCHEMA[section]:
            raise _err(f"unknown key '{field}'{_suggest(field, SCHEMA[section])}", key, None, "--set")
        if not isinstance(data.get(section, {}), dict):
            raise _err(f"'{section}' must be a table ([{section}])", section, data[section], source)
        data.setdefault(section, {})[field] = value
    return data


def load_scenario(path: str | os.PathLike | None = None, overrides: dict | None = None) -> tuple[dict, Path]:
    """Read, override and resolve a scenario file (default: the paper's task).

    Returns:
        ``(resolved, path)``.

    Raises:
        ScenarioError: Missing or unparsable file, or an invalid field.
    """
    path = DEFAULT_SCENARIO if path is None else Path(path)
    if path.is_dir():
        raise ScenarioError("is a folder, not a scenario file (.toml)", source=str(path))
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}", source=str(path))
    try:
        data = read_toml(path)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ScenarioError(f"not valid TOML: {err}", source=str(path)) from None
    except OSError as err:
        raise ScenarioError(f"cannot read the scenario file: {err.strerror or err}", source=str(path)) from None
    overrides = overrides or {}
    data = apply_overrides(data, overrides, source=str(path))
    try:
        resolved = resolve(data, source=str(path))
    except ScenarioError as err:
        key = _overridden(err.field, overrides)
        if key is None:
            raise
        text = str(err).split(f"field '{err.field}': ", 1)[-1]
        raise ScenarioError(text, field=err.field, value=err.value, source=f"{path} (--set {key})") from None
    resolved["_source"] = str(path.resolve())
    return resolved, path


def read_toml(path: Path) -> dict:
    """A TOML file's data, its size and nesting checked before it is parsed (:mod:`handplan.nesting`).

    Raises:
        ScenarioError: A file over :data:`MAX_SCENARIO_BYTES`, or nested more than :data:`MAX_TOML_DEPTH`.
        tomllib.TOMLDecodeError, UnicodeDecodeError, OSError: As reading and parsing raise them.
    """
    size = path.stat().st_size
    if size > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"is {size} bytes, more than the {MAX_SCENARIO_BYTES} a scenario file may have",
                            source=str(path))
    text = path.read_text(encoding="utf-8")
    depth, line = toml_nesting(text)
    if depth > MAX_TOML_DEPTH:
        raise ScenarioError(f"line {line}: nests {depth} levels deep (tables, keys, arrays), more than "
                            f"{MAX_TOML_DEPTH}: not a scenario", source=str(path))
    return tomllib.loads(text)


def _overridden(field: str | None, overrides: dict) -> str | None:
    """The ``--set`` key that set ``field`` (or the table holding it), if any."""
    if not field:
        return None
    for key in overrides:
        if field == key or field.startswith(key + ".") or field.startswith(key + "["):
            return key
    return None
