"""Load and validate the workflow configuration.

The schema is package data, ``icon/schemas/config.schema.yaml`` (JSON Schema written in
YAML, with a description and a default for every key, ``additionalProperties: false`` at
every level), so that it travels with the package into a wheel; the workflow reads the same
file through ``workflow/schemas/config.schema.yaml``, a symbolic link to it.
:func:`validate_config` fills the defaults and checks the result; every problem is reported
with the dotted path of the key it concerns, for example::

    config key 'frames.strid' is not allowed (allowed keys: stride, fps, max_frames, max_side)
    config key 'segment.margin' = -1: must be >= 0
"""

from __future__ import annotations

import copy
import difflib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from icon.errors import UserError

#: The schema shipped inside the package (editable install or wheel alike).
DEFAULT_SCHEMA_PATH = Path(__file__).resolve().parent / "schemas" / "config.schema.yaml"

#: How JSON-schema type names read in an error message.
_TYPE_WORDS = {
    "integer": "an integer",
    "number": "a number",
    "string": "a string",
    "boolean": "true or false",
    "object": "a mapping of keys to values",
    "array": "a list",
    "null": "null",
}

#: Comparison keywords and the operator they mean in an error message.
_BOUND_WORDS = {
    "minimum": ">=",
    "maximum": "<=",
    "exclusiveMinimum": ">",
    "exclusiveMaximum": "<",
}


class ConfigError(UserError):
    """The configuration is missing, unreadable or does not match the schema."""


def load_schema(schema_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Read the config schema (default: :data:`DEFAULT_SCHEMA_PATH`)."""
    path = Path(schema_path) if schema_path is not None else DEFAULT_SCHEMA_PATH
    if not path.is_file():
        raise ConfigError(f"config schema {path} not found (an incomplete installation of "
                          "the icon package? pass schema_path explicitly)")
    return yaml.safe_load(path.read_text(encoding="utf-8"))


def load_config(path: str | os.PathLike,
                schema_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Read a YAML config file and return it validated, with defaults filled.

    Raises:
        ConfigError: the file is missing, is not YAML, is not a mapping or is invalid.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {path} not found")
    try:
        cfg = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {exc}") from exc
    if cfg is None:
        cfg = {}
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"config file {path} must hold a mapping of keys to values, "
                          f"not {type(cfg).__name__}")
    try:
        return validate_config(dict(cfg), schema_path=schema_path)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def validate_config(cfg: Mapping[str, Any],
                    schema_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Return a validated deep copy of ``cfg`` with every default filled in.

    A nested section given as ``null`` (a YAML key with all its children commented out)
    counts as empty. ``cfg`` itself is not modified.

    Raises:
        ConfigError: one line per problem, each naming the dotted key path.
    """
    import jsonschema  # lazy: 0.1 s to import; of this module, only validating needs it

    schema = load_schema(schema_path)
    filled = copy.deepcopy(dict(cfg))
    _coerce_strings(filled, schema)
    _fill_defaults(filled, schema)
    validator_cls = jsonschema.validators.validator_for(schema)
    validator = validator_cls(schema)
    errors = sorted(validator.iter_errors(filled), key=lambda e: [str(p) for p in e.path])
    messages: list[str] = []
    for error in errors:
        for message in _describe(error):
            if message not in messages:
                messages.append(message)
    if messages:
        raise ConfigError("\n".join(messages))
    return filled


def _coerce_strings(instance: dict[str, Any], schema: Mapping[str, Any]) -> None:
    """Turn strings into the booleans, numbers and nulls the schema asks for, in place.

    Snakemake's ``--config key='{...}'`` reads nested values with YAML's base loader,
    which gives every scalar as a string (``--config colour='{"texture": true}'`` holds
    ``"true"``); a string that spells exactly one value of a type the key accepts
    becomes that value, anything else stays and fails validation as before."""
    for key, sub in schema.get("properties", {}).items():
        if key not in instance:
            continue
        value = instance[key]
        if isinstance(value, dict) and _is_object_schema(sub):
            _coerce_strings(value, sub)
        elif isinstance(value, str):
            kinds = sub.get("type")
            kinds = [kinds] if isinstance(kinds, str) else list(kinds or [])
            if "string" not in kinds:
                instance[key] = _parse_scalar(value, kinds)


def _parse_scalar(text: str, kinds: list[str]) -> Any:
    """``text`` as the first of ``kinds`` (JSON-schema type names) it spells, else itself."""
    word = text.strip()
    for kind in kinds:
        if kind == "boolean" and word.lower() in ("true", "false"):
            return word.lower() == "true"
        if kind == "null" and word.lower() in ("null", "none", "~"):
            return None
        if kind == "integer":
            try:
                return int(word)
            except ValueError:
                pass
        if kind == "number":
            try:
                number = float(word)
            except ValueError:
                continue
            return int(word) if word.lstrip("+-").isdigit() else number
    return text


def _fill_defaults(instance: dict[str, Any], schema: Mapping[str, Any]) -> None:
    """Fill missing keys from ``default`` recursively, in place."""
    for key, sub in schema.get("properties", {}).items():
        if instance.get(key) is None and _is_object_schema(sub) and key in instance:
            instance[key] = {}
        if key not in instance and "default" in sub:
            instance[key] = copy.deepcopy(sub["default"])
        if isinstance(instance.get(key), dict) and _is_object_schema(sub):
            _fill_defaults(instance[key], sub)


def _is_object_schema(schema: Mapping[str, Any]) -> bool:
    return schema.get("type") == "object" or "properties" in schema


def _key_path(path: Any, extra: str | None = None) -> str:
    parts = [str(p) for p in path]
    if extra is not None:
        parts.append(extra)
    return ".".join(parts) if parts else "<top level>"


def _show(value: Any) -> str:
    """A value as the user would have written it in YAML."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (dict, list)):
        return type(value).__name__
    return repr(value)


def _describe(error: Any) -> list[str]:
    """Turn one jsonschema error into messages naming the key path."""
    kind = error.validator
    schema = error.schema
    value = error.instance
    if kind == "additionalProperties" and isinstance(value, Mapping):
        allowed = list(schema.get("properties", {}))
        extras = [k for k in value if k not in allowed]
        out = []
        for key in extras:
            hint = difflib.get_close_matches(str(key), allowed, n=1)
            did_you_mean = f"; did you mean '{hint[0]}'?" if hint else ""
            out.append(f"config key '{_key_path(error.path, str(key))}' is not allowed "
                       f"(allowed keys: {', '.join(allowed)}){did_you_mean}")
        return out
    if kind == "required":
        missing = [k for k in error.validator_value if k not in value]
        return [f"config key '{_key_path(error.path, k)}' is required but missing"
                for k in missing]
    where = f"config key '{_key_path(error.path)}' = {_show(value)}"
    if kind == "type":
        types = error.validator_value
        types = [types] if isinstance(types, str) else list(types)
        return [f"{where}: must be {' or '.join(_TYPE_WORDS.get(t, t) for t in types)}"]
    if kind in _BOUND_WORDS:
        return [f"{where}: must be {_BOUND_WORDS[kind]} {error.validator_value}"]
    if kind == "enum":
        choices = ", ".join(_show(v) for v in error.validator_value)
        return [f"{where}: must be one of {choices}"]
    if kind == "minLength":
        return [f"{where}: must not be empty" if error.validator_value == 1
                else f"{where}: must have at least {error.validator_value} characters"]
    return [f"{where}: {error.message}"]
