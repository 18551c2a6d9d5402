"""Exceptions raised by quadafc.

Every configuration problem is a :class:`ConfigError` that names the field, the value that was
given and what is allowed, so the CLI can print it on one line.
"""

from __future__ import annotations

import functools
import numbers
import warnings
from collections.abc import Callable
from types import MappingProxyType
from typing import Any, TypeVar

__all__ = [
    "ConfigError",
    "Hidden",
    "QuadafcWarning",
    "ReferenceClippedWarning",
    "SimulationDiverged",
    "from_kind_table",
    "hide_value",
    "renamed",
    "renamed_keys",
    "require_int",
    "require_number",
    "require_seed",
    "same_key",
]

#: Longest value representation a message quotes; longer ones are cut (a message is one line
#: naming a field, never a dump of what a file held).
MAX_VALUE_CHARS = 80


class ConfigError(ValueError):
    """A parameter, scenario or command-line value is not acceptable.

    Parameters
    ----------
    field : str
        Dotted name of the offending field, e.g. ``"vehicle.mass"``.
    value : Any
        The value that was given.
    allowed : str
        What would have been accepted, in words, e.g. ``"a number > 0"``.
    """

    def __init__(self, field: str, value: Any, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(_one_line(f"{field}: got {_short_repr(value)}; allowed: {allowed}"))


_KINDS = {dict: "table", list: "array", tuple: "array", str: "string", bool: "boolean",
          int: "integer", float: "float"}  # fmt: skip


class Hidden:
    """What an error shows in place of a value read from a file the user only pointed at
    (``base_file``): its type and where it came from, never its content (such a file may
    be anything: a credentials file's token must not reach a terminal or a log)."""

    __slots__ = ("kind", "source")

    def __init__(self, value: Any, source: str) -> None:
        self.kind = next((k for t, k in _KINDS.items() if type(value) is t), type(value).__name__)
        self.source = source

    def __repr__(self) -> str:
        return f"a {self.kind} (from {self.source}, not shown)"


def hide_value(e: ConfigError, source: str, field: str | None = None) -> ConfigError:
    """``e`` naming ``field`` (default: its own field), its value shown as :class:`Hidden`."""
    return ConfigError(field or e.field, Hidden(e.value, source), e.allowed)


def _short_repr(value: Any) -> str:
    text = repr(value)
    if len(text) > MAX_VALUE_CHARS:
        text = text[: MAX_VALUE_CHARS - 15] + f"... ({len(text)} chars)"
    return text


def _one_line(text: str) -> str:
    return " ".join(text.split()) if "\n" in text or "\r" in text else text


class QuadafcWarning(UserWarning):
    """A setting quadafc accepts but that probably does not do what was meant. Filter all of
    quadafc's warnings with ``warnings.simplefilter("ignore", QuadafcWarning)`` (or turn them
    into errors with ``"error"``)."""


class ReferenceClippedWarning(QuadafcWarning):
    """A reference the controller cannot follow because it clips its set-point: e.g. a yaw
    reference beyond ``pid.attitude_limit_deg``."""


class SimulationDiverged(RuntimeError):
    """Raised on request (``raise_on_divergence=True``) when a scenario diverges."""


def require_number(
    field: str, value: Any, *, positive: bool = False, nonneg: bool = False, finite: bool = True
) -> float:
    """Return ``value`` as float or raise :class:`ConfigError` naming ``field``.

    Any real number is accepted, NumPy scalars too (``np.int64``, ``np.float32``); booleans
    (Python's or NumPy's) are not numbers here."""
    if not is_real(value):
        raise ConfigError(field, value, _number_words(positive, nonneg))
    v = float(value)
    if finite and not (v == v and abs(v) != float("inf")):
        raise ConfigError(field, value, _number_words(positive, nonneg))
    if positive and not v > 0:
        raise ConfigError(field, value, _number_words(positive, nonneg))
    if nonneg and not v >= 0:
        raise ConfigError(field, value, _number_words(positive, nonneg))
    return v


def is_real(value: Any) -> bool:
    """True for int, float and NumPy integer/float scalars; False for bool and np.bool_."""
    return (
        isinstance(value, numbers.Real)
        and not isinstance(value, bool)
        and (
            type(value).__name__ != "bool_"  # np.bool_ is not registered as a number; be explicit
        )
    )


def require_int(field: str, value: Any, *, minimum: int | None = None) -> int:
    """Return ``value`` as int (NumPy integers too) or raise :class:`ConfigError`."""
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise ConfigError(
            field, value, "an integer" + (f" >= {minimum}" if minimum is not None else "")
        )
    v = int(value)
    if minimum is not None and v < minimum:
        raise ConfigError(field, value, f"an integer >= {minimum}")
    return v


#: Seeds are 64-bit (the noise key, numpy's SeedSequence of a sweep): 2**64 would wrap to
#: seed 0's noise, so it is refused.
SEED_LIMIT = 1 << 64


def require_seed(field: str, value: Any) -> int:
    """Return ``value`` as an int seed, 0 <= seed < 2**64, or raise :class:`ConfigError`."""
    allowed = "an integer with 0 <= seed < 2**64"
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise ConfigError(field, value, allowed)
    v = int(value)
    if not 0 <= v < SEED_LIMIT:
        raise ConfigError(field, value, allowed)
    return v


def _number_words(positive: bool, nonneg: bool) -> str:
    if positive:
        return "a finite number > 0"
    if nonneg:
        return "a finite number >= 0"
    return "a finite number"


def require_choice(field: str, value: Any, choices: tuple[str, ...] | list[str]) -> str:
    """Return ``value`` if it is one of ``choices`` or raise :class:`ConfigError`."""
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(field, value, "one of " + ", ".join(repr(c) for c in choices))
    return value


def from_kind_table(data: Any, field: str, kinds: dict[str, type], default: str | None = None):
    """Split a TOML table with a ``kind`` key into (class, remaining keys), refusing keys the
    chosen class does not have."""
    if not isinstance(data, dict):
        raise ConfigError(field, data, "a table with a 'kind' key")
    data = dict(data)
    kind = require_choice(f"{field}.kind", data.pop("kind", default), tuple(kinds))
    cls = kinds[kind]
    data = renamed_keys(cls, data, field)
    allowed = [k for k in cls.__dataclass_fields__ if k != "kind"]
    for key in data:
        if key not in allowed:
            raise ConfigError(f"{field}.{key}", data[key], f"a {kind} key: " + ", ".join(allowed))
    return cls, data


_C = TypeVar("_C", bound=type)

#: Every key's other spellings across the renamed classes (``delay`` -> {``start_time``}).
_SPELLINGS: dict[str, set[str]] = {}


def renamed(**old_to_new: str) -> Callable[[_C], _C]:
    """Class decorator for a (frozen) dataclass one of whose fields has a new name.

    ``@renamed(delay="start_time")``: the constructor still takes ``delay=`` (and warns with
    a :class:`DeprecationWarning`), reading ``obj.delay`` gives ``obj.start_time`` (and
    warns), and a table loader given the old key takes it silently (:func:`renamed_keys`):
    files and saved manifests written with the old key keep loading unchanged. The class
    gains ``RENAMED``, the mapping from old to new names."""

    def wrap(cls: _C) -> _C:
        fields = getattr(cls, "__dataclass_fields__", {})
        for old, new in old_to_new.items():
            if new not in fields or old in fields:
                raise TypeError(f"{cls.__name__}: {old} -> {new} is not a renamed field")
        init = cls.__init__

        @functools.wraps(init)
        def __init__(self: Any, *args: Any, **kw: Any) -> None:
            for old, new in old_to_new.items():
                if old in kw:
                    if new in kw:
                        raise TypeError(
                            f"{cls.__name__}() got both {new}= and {old}= (its old name)"
                        )
                    warnings.warn(
                        f"{cls.__name__}({old}=...) is now {cls.__name__}({new}=...)",
                        DeprecationWarning,
                        stacklevel=2,
                    )
                    kw[new] = kw.pop(old)
            init(self, *args, **kw)

        cls.__init__ = __init__  # type: ignore[misc]
        for old, new in old_to_new.items():
            setattr(cls, old, property(_old_reader(cls.__name__, old, new),
                                       doc=f"The old name of ``{new}``."))  # fmt: skip
        cls.RENAMED = MappingProxyType(dict(old_to_new))  # type: ignore[attr-defined]
        for old, new in old_to_new.items():
            _SPELLINGS.setdefault(old, set()).add(new)
            _SPELLINGS.setdefault(new, set()).add(old)
        return cls

    return wrap


def _old_reader(owner: str, old: str, new: str) -> Callable[[Any], Any]:
    def get(self: Any) -> Any:
        warnings.warn(f"{owner}.{old} is now {owner}.{new}", DeprecationWarning, stacklevel=2)
        return getattr(self, new)

    return get


def renamed_keys(cls: type, data: dict[str, Any], field: str) -> dict[str, Any]:
    """``data`` (a table for ``cls``) with every old key of ``cls.RENAMED`` under its new
    name; both spellings at once are a :class:`ConfigError` naming ``field.old``."""
    names = getattr(cls, "RENAMED", None)
    if not names or not any(old in data for old in names):
        return data
    out = dict(data)
    for old, new in names.items():
        if old in out:
            if new in out:
                why = f"{new} (the name now) or {old} (its old name), not both"
                raise ConfigError(f"{field}.{old}", out[old], f"{why}; {new} = {out[new]!r}")
            out[new] = out.pop(old)
    return out


def same_key(table: dict[str, Any], key: str) -> str:
    """The key of ``table`` that ``key`` names: ``key`` itself, or the other spelling of a
    renamed key that ``table`` already holds (then a value set there replaces it rather than
    standing beside it, which :func:`renamed_keys` would refuse)."""
    if key in table:
        return key
    return next((k for k in sorted(_SPELLINGS.get(key, ())) if k in table), key)
