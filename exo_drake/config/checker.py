"""The one field-table checker of every config.

A config's rules are rows ``(field, spec)``, checked in order: ``field`` a
dotted attribute path, ``spec`` one of :func:`number` (finite, in a range
whose bounds may be :func:`ref` or :func:`derived`; ``integer=True``),
:func:`one_of`, :data:`BOOL`, :func:`vector`, :func:`rule` (a predicate of
the value and the config, with its message). :func:`check` raises the
config's error with one line, ``<prefix><field>: <what is allowed>, got
<value>`` (the value cut short: :func:`short`), for the first failing row.
Each config is checked once, where it is loaded (tests/test_configs.py
counts the calls).
"""

from __future__ import annotations

import dataclasses as dc
import math
import reprlib
from typing import Any, Callable, Sequence


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxtuple, _SHORT.maxdict = 3, 6, 6, 6
_SHORT.maxstring = _SHORT.maxother = _SHORT.maxlong = 60


def short(value, limit: int = 80) -> str:
    """``repr(value)`` cut short to about ``limit`` characters, in time and
    memory bounded whatever the value (a nested list of a billion items, a
    megabyte string): every error message shows values through this."""
    text = _SHORT.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


@dc.dataclass(frozen=True)
class Bound:
    """A range bound that depends on the config: ``value(root)``, shown as
    ``label=value`` (or as the value alone when ``label`` is empty)."""

    value: Callable[[Any], float]
    label: str = ""

    def text(self, root) -> str:
        v = f"{self.value(root):g}"
        return f"{self.label}={v}" if self.label else v


def ref(field: str) -> Bound:
    """The value of another ``field`` of the same config as a bound."""
    return Bound(lambda root: get(root, field), field)


def derived(fn: Callable[[Any], float], label: str = "") -> Bound:
    """``fn(config)`` as a bound (``label``: how the message names it)."""
    return Bound(fn, label)


@dc.dataclass(frozen=True)
class Spec:
    """One row's rule (made by :func:`number`, :func:`one_of`, ...)."""

    ok: Callable[[Any, Any], bool]           # (value, root) -> allowed
    what: Callable[[Any, Any], str]          # (value, root) -> the message
    got: bool = True                         # append ", got <value>"
    names: tuple[str, ...] = ()              # the fields the message names
    whole: bool = False                      # the message names its field


def _finite(x) -> bool:
    return (isinstance(x, (int, float)) and not isinstance(x, bool)
            and math.isfinite(x))


def _value(b, root) -> float:
    return b.value(root) if isinstance(b, Bound) else b


def _text(b, root) -> str:
    if isinstance(b, Bound):
        return b.text(root)
    if isinstance(b, tuple):            # (value, how it is written)
        return b[1]
    return f"{b:g}"


def number(lo=None, hi=None, *, lo_open: bool = False, hi_open: bool = False,
           unit: str = "", integer: bool = False) -> Spec:
    """A finite number in [lo, hi] (``lo_open`` / ``hi_open``: ``(`` ``)``;
    ``None``: unbounded on that side), of ``unit`` (shown after the range,
    e.g. ``" m"``); ``integer``: an int. A bound may be a :class:`Bound` or
    ``(value, "how it is written")``."""
    def num(b, root):
        if b is None:
            return None
        return _value(b[0] if isinstance(b, tuple) else b, root)

    def ok(x, root) -> bool:
        if integer and not (isinstance(x, int) and not isinstance(x, bool)):
            return False
        if not _finite(x):
            return False
        a, b = num(lo, root), num(hi, root)
        return ((a is None or (x > a if lo_open else x >= a))
                and (b is None or (x < b if hi_open else x <= b)))

    def what(x, root) -> str:
        kind = "an integer " if integer else ""
        if lo is not None and hi is not None:
            return (f"must be {kind}in {'(' if lo_open else '['}"
                    f"{_text(lo, root)}, {_text(hi, root)}"
                    f"{')' if hi_open else ']'}{unit}")
        if lo is not None:
            return (f"must be {kind}{'>' if lo_open else '>='} "
                    f"{_text(lo, root)}{unit}")
        if hi is not None:
            return (f"must be {kind}{'<' if hi_open else '<='} "
                    f"{_text(hi, root)}{unit}")
        return f"must be a finite {'integer' if integer else 'number'}{unit}"
    return Spec(ok, what)


def one_of(*values, allowed: Callable[[Any], Sequence] | None = None) -> Spec:
    """One of ``values`` (or of ``allowed(config)``); a bool is never one
    of numbers."""
    def choices(root):
        return list(allowed(root) if allowed is not None else values)

    def ok(x, root) -> bool:
        return not isinstance(x, bool) and x in choices(root)
    return Spec(ok, lambda x, root: f"must be one of {choices(root)}")


BOOL = Spec(lambda x, root: isinstance(x, bool),
            lambda x, root: "must be true or false")


def vector(n: int, each: Spec, *, names: str = "") -> Spec:
    """A list of ``n`` entries (``names``: how the message lists them,
    e.g. ``"[LH, LK, RH, RK]"``), each allowed by ``each``."""
    def ok(x, root) -> bool:
        return (isinstance(x, (list, tuple)) and len(x) == n
                and all(each.ok(v, root) for v in x))

    def what(x, root) -> str:
        if not isinstance(x, (list, tuple)) or len(x) != n:
            size = len(x) if isinstance(x, (list, tuple)) else type(x).__name__
            return (f"must have {n} entries{' ' + names if names else ''}, "
                    f"got {size}")
        return "entries " + each.what(None, root) + f", got {short(list(x))}"
    return Spec(ok, what, got=False)


def rule(ok: Callable[[Any, Any], bool],
         message: str | Callable[[Any, Any], str], *, got: bool = False,
         names: Sequence[str] = (), whole: bool = False) -> Spec:
    """``ok(value, config)``; ``message`` (or ``message(value, config)``)
    when it fails (``got``: append the value; ``names``: the fields the
    message names, when not only the row's; ``whole``: the message is the
    whole line, its own field name included)."""
    what = message if callable(message) else (lambda x, root: message)
    return Spec(ok, what, got=got, names=tuple(names), whole=whole)


Table = Sequence[tuple[str, Spec]]


def within(path: str, table: Table) -> Table:
    """The rows of a nested config's ``table`` as rows of the config that
    holds it at ``path`` (``within("controller", controller_table(...))``):
    the fields prefixed, each rule given the nested config."""
    def wrap(spec: Spec) -> Spec:
        return dc.replace(
            spec, ok=lambda x, root: spec.ok(x, get(root, path)),
            what=lambda x, root: spec.what(x, get(root, path)),
            names=tuple(f"{path}.{n}" for n in spec.names))
    return tuple((f"{path}.{field}", wrap(spec)) for field, spec in table)


def get(obj, field: str):
    """``obj.a.b`` for ``field`` ``"a.b"`` (mapping keys and list indices
    too: ``"shapes.0.hip"``)."""
    for part in field.split("."):
        if isinstance(obj, dict):
            obj = obj[part]
        elif isinstance(obj, (list, tuple)) and part.isdigit():
            obj = obj[int(part)]
        else:
            obj = getattr(obj, part)
    return obj


def check(obj, table: Table, error: type[Exception], *, prefix: str = ""):
    """``obj`` if every row of ``table`` allows it, else ``error`` naming
    the first field that fails (``prefix`` + its path) in one line."""
    for field, spec in table:
        x = get(obj, field)
        if not spec.ok(x, obj):
            shown = ", ".join(prefix + n for n in spec.names or (field,))
            msg = spec.what(x, obj) if spec.whole else \
                f"{shown}: {spec.what(x, obj)}"
            raise error(msg + (f", got {short(x)}" if spec.got else ""))
    return obj
