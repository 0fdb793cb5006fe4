"""The machinery of the frozen, validated config dataclasses (:mod:`multiuav.config`):
:class:`ConfigError`, the field checks that name the dotted field and the bad value, the
``_Config`` mixin (validation with dotted paths, strict dict round trip, nested overrides) and
:func:`merge_overrides`."""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
from collections.abc import Iterator, Mapping
from dataclasses import fields
from typing import Any, ClassVar, get_args, get_origin, get_type_hints

__all__ = ["ConfigError", "merge_overrides"]


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the dotted field and the value."""


# --------------------------------------------------------------------------- helpers


def merge_overrides(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict:
    """A new nested override mapping: ``extra`` merged into a deep copy of ``base`` (nested
    mappings merge key by key, anything else replaces)."""
    out = {k: merge_overrides(v, {}) if isinstance(v, Mapping) else v for k, v in base.items()}
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_overrides(out[key], value)
        else:
            out[key] = value
    return out


def _fail(path: str, requirement: str, value: Any) -> None:
    raise ConfigError(f"{path} {requirement}, got {value!r}")


def _finite(path: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        _fail(path, "must be a finite number", value)


def _positive(path: str, value: Any) -> None:
    _finite(path, value)
    if value <= 0:
        _fail(path, "must be > 0", value)


def _non_negative(path: str, value: Any) -> None:
    _finite(path, value)
    if value < 0:
        _fail(path, "must be >= 0", value)


def _choice(path: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        _fail(path, f"must be one of {allowed}", value)


def _int_at_least(path: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        _fail(path, f"must be an integer >= {low}", value)


def _on_grid(path: str, value: float, step: float) -> bool:
    return abs(value / step - round(value / step)) < 1e-9


# While a nested config is rebuilt (from_dict, with_overrides) the inner objects skip their own
# validation, so that the outermost call validates once with the full dotted path.
_deferred = contextvars.ContextVar("multiuav_config_deferred", default=False)


@contextlib.contextmanager
def _deferring() -> Iterator[bool]:
    """Yield True if this is the outermost rebuild (which must validate at the end)."""
    outermost = not _deferred.get()
    token = _deferred.set(True)
    try:
        yield outermost
    finally:
        _deferred.reset(token)


class _Config:
    """Mixin: validation with dotted paths, dict round trip and nested overrides."""

    _path: ClassVar[str] = "config"

    def __post_init__(self) -> None:
        if not _deferred.get():
            self.validate(self._path)

    def validate(self, path: str) -> None:  # overridden by each config
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, _Config):
                value.validate(f"{path}.{f.name}")
            elif isinstance(value, tuple):
                for i, item in enumerate(value):
                    if isinstance(item, _Config):
                        item.validate(f"{path}.{f.name}[{i}]")

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible nested dict (tuples become lists)."""
        return _to_jsonable(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str | None = None):
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`ConfigError`."""
        path = path or cls._path
        if not isinstance(data, Mapping):
            _fail(path, "must be a mapping", data)
        hints = get_type_hints(cls)
        known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(
                f"unknown field {path}.{unknown[0]}; known fields: {sorted(known)}"
            )
        with _deferring() as outermost:
            kwargs = {
                name: _from_jsonable(hints[name], value, f"{path}.{name}")
                for name, value in data.items()
            }
            try:
                obj = cls(**kwargs)
            except TypeError as exc:  # a required field is missing
                raise ConfigError(f"{path}: {exc}") from exc
        if outermost:
            obj.validate(path)
        return obj

    def with_overrides(self, overrides: Mapping[str, Any] | None, path: str | None = None):
        """A copy with nested changes applied; unknown keys raise :class:`ConfigError`.

        Values for nested configs may be mappings (merged field by field) or config objects.
        """
        if not overrides:
            return self
        path = path or self._path
        if not isinstance(overrides, Mapping):
            _fail(path, "overrides must be a mapping", overrides)
        hints = get_type_hints(type(self))
        known = {f.name for f in fields(self)}  # type: ignore[arg-type]
        changes: dict[str, Any] = {}
        with _deferring() as outermost:
            for name, value in overrides.items():
                if name not in known:
                    raise ConfigError(
                        f"unknown field {path}.{name}; known fields: {sorted(known)}"
                    )
                current = getattr(self, name)
                if isinstance(current, _Config) and isinstance(value, Mapping):
                    changes[name] = current.with_overrides(value, f"{path}.{name}")
                else:
                    changes[name] = _from_jsonable(hints[name], value, f"{path}.{name}")
            new = dataclasses.replace(self, **changes)  # type: ignore[type-var]
        if outermost:
            new.validate(path)
        return new


def _to_jsonable(value: Any) -> Any:
    if isinstance(value, _Config):
        return {f.name: _to_jsonable(getattr(value, f.name)) for f in fields(value)}  # type: ignore[arg-type]
    if isinstance(value, tuple | list):
        return [_to_jsonable(v) for v in value]
    return value


def _from_jsonable(hint: Any, value: Any, path: str) -> Any:
    """Convert JSON data to the annotated type: nested configs and (nested) tuples."""
    origin = get_origin(hint)
    args = get_args(hint)
    if isinstance(hint, type) and issubclass(hint, _Config):
        if isinstance(value, hint):
            return value
        return hint.from_dict(value, path)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            _fail(path, "must be a list", value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_from_jsonable(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            _fail(path, f"must have {len(args)} elements", value)
        return tuple(
            _from_jsonable(a, v, f"{path}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    # Union types (X | None) and scalars: keep the value; validate() checks it.
    if args and type(None) in args and value is not None:
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _from_jsonable(inner[0], value, path)
    return value
