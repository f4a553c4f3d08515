"""Strict YAML loading shared by model files and run files.

* :func:`load_yaml` rejects duplicate keys (PyYAML silently keeps the last one) and reports the
  line of the duplicate.
* :func:`validate` turns a dict into a frozen pydantic model and converts pydantic's errors into a
  :class:`~gaitopt.errors.ConfigError` that names the file, the dotted key, the bad value and what is
  allowed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from gaitopt.errors import ConfigError, ConfigProblem

T = TypeVar("T", bound=BaseModel)


class _StrictLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """SafeLoader (libyaml's parser when PyYAML has it: the rabbit model and run files parse in
    4 ms instead of 45) that refuses duplicate mapping keys."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    out: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in out:
            raise _DuplicateKey(str(key), key_node.start_mark.line + 1)
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


class _DuplicateKey(Exception):
    def __init__(self, key: str, line: int):
        super().__init__(key)
        self.key = key
        self.line = line


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping from ``path`` strictly.

    Raises :class:`ConfigError` if the file is missing, is not valid YAML, has a duplicate key or
    does not hold a mapping at its top level.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError.single(path, "", "file not found") from None
    except OSError as exc:
        raise ConfigError.single(path, "", f"cannot read file: {exc.strerror}") from None
    return parse_yaml(text, path)


def parse_yaml(text: str, path: str | Path | None = None) -> dict[str, Any]:
    """Parse YAML text strictly (see :func:`load_yaml`); ``path`` is used in error messages."""
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - SafeLoader subclass
    except _DuplicateKey as exc:
        raise ConfigError.single(path, exc.key, f"duplicate key on line {exc.line}",
                                 allowed="each name once") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ConfigError.single(path, "", f"not valid YAML{where}: "
                                 f"{getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError.single(path, "", "the file must hold a mapping at its top level",
                                 value=type(data).__name__, allowed="a YAML mapping")
    return data


def _dotted(loc: tuple) -> str:
    parts = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts)


_ALLOWED_BY_TYPE = {
    "extra_forbidden": "only the keys this section declares",
    "missing": "this key is required",
    "float_parsing": "a number",
    "float_type": "a number",
    "int_parsing": "an integer",
    "int_type": "an integer",
    "string_type": "a string",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "list_type": "a list",
    "dict_type": "a mapping",
    "model_type": "a mapping",
    "tuple_type": "a list",
}


class FieldError(ValueError):
    """Raised by a schema's cross-field validator to blame one key of its section: ``key``
    (dotted, relative to the section), the bad ``value`` and what is ``allowed``;
    :func:`validate` reports it at that key instead of at the section."""

    def __init__(self, key: str, message: str, value: Any, allowed: str | None = None):
        super().__init__(message)
        self.key, self.value, self.allowed = key, value, allowed


def validate(model: type[T], data: Any, path: str | Path | None) -> T:
    """Validate ``data`` against the pydantic ``model``; raise :class:`ConfigError` on failure."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors(include_url=False):
            loc = err["loc"]
            # pydantic appends a synthetic "function-after[...]" step for validators: drop it.
            loc = tuple(x for x in loc if not (isinstance(x, str) and "[" in x and "(" in x))
            msg = err["msg"]
            if msg.startswith("Value error, "):
                msg = msg[len("Value error, "):]
            cause = (err.get("ctx") or {}).get("error")
            if isinstance(cause, FieldError):
                problems.append(ConfigProblem(
                    key=_dotted(loc + tuple(cause.key.split("."))), message=str(cause),
                    value=cause.value, allowed=cause.allowed))
                continue
            problems.append(ConfigProblem(
                key=_dotted(loc), message=msg,
                value=err.get("input"),
                allowed=_ALLOWED_BY_TYPE.get(err["type"])))
        raise ConfigError(path, problems) from None
