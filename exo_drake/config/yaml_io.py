"""Typed YAML with one-line errors and bounded input: Drake's
``yaml_load_typed`` of a file or a string, every failure (YAML syntax, an
unknown key, a value of the wrong type, an unreadable file, a file too big
or too deep) one line naming the line and column or the field.

Every YAML the project reads from a file or a command line goes through
:func:`read_yaml` / :func:`check_bounds` first: at most
:data:`MAX_BYTES`, :data:`MAX_DEPTH` levels of nesting, :data:`MAX_ALIASES`
aliases and :data:`MAX_NODES` nodes once the aliases are expanded, counted
on the parser's events, before anything is expanded or built (a 470-byte
"billion laughs" of nine aliases nine deep stands for 9^9 nodes).
"""

from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

from exo_drake.config.checker import short

MAX_BYTES = 1 << 20      # characters; the biggest YAML of models/ has 9,563
MAX_DEPTH = 32           # levels; the deepest of models/ has 4
MAX_ALIASES = 100        # models/ uses none
MAX_NODES = 100_000      # the biggest of models/ has 615 (gait_reference.yaml)


class YamlBoundsError(ValueError):
    """A YAML text over one of the bounds (the message says which)."""


def check_bounds(text: str) -> str:
    """``text`` if it is within the bounds, else :class:`YamlBoundsError`;
    a syntax error is left to the loader that follows (its message has the
    line and column)."""
    if len(text) > MAX_BYTES:
        raise YamlBoundsError(f"YAML longer than {MAX_BYTES} characters "
                              f"({len(text)})")
    # expanded node counts: one frame per open collection; an anchor's
    # count is known when its node ends, an alias adds it again
    frames: list[list] = []       # [anchor, count]
    anchors: dict[str, int] = {}
    total = aliases = 0
    try:
        for ev in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(ev, (yaml.SequenceStartEvent,
                               yaml.MappingStartEvent)):
                frames.append([ev.anchor, 1])
                if len(frames) > MAX_DEPTH:
                    raise YamlBoundsError(f"YAML nested deeper than "
                                          f"{MAX_DEPTH} levels at line "
                                          f"{ev.start_mark.line + 1}")
                continue
            if isinstance(ev, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                anchor, n = frames.pop()
            elif isinstance(ev, yaml.ScalarEvent):
                anchor, n = ev.anchor, 1
            elif isinstance(ev, yaml.AliasEvent):
                aliases += 1
                if aliases > MAX_ALIASES:
                    raise YamlBoundsError(f"YAML with more than {MAX_ALIASES}"
                                          f" aliases (line "
                                          f"{ev.start_mark.line + 1})")
                anchor, n = None, anchors.get(ev.anchor, 1)
            else:
                continue
            if anchor is not None:
                anchors[anchor] = n
            total += n if not frames else 0
            if frames:
                frames[-1][1] += n
            if total + sum(f[1] for f in frames) > MAX_NODES:
                raise YamlBoundsError(f"YAML of more than {MAX_NODES} nodes "
                                      "once its aliases are expanded (line "
                                      f"{ev.start_mark.line + 1})")
    except yaml.YAMLError:
        pass
    return text


def read_yaml(path: str | Path) -> str:
    """The text of the YAML file ``path``, read no further than the size
    bound, :func:`check_bounds` checked; OSError if it cannot be read,
    :class:`YamlBoundsError` if it is over a bound."""
    with open(path, encoding="utf-8", errors="replace") as f:
        text = f.read(MAX_BYTES + 1)
    return check_bounds(text)


def safe_load(text: str):
    """``yaml.safe_load`` of ``text`` within the bounds
    (:class:`YamlBoundsError`, else yaml's own errors)."""
    return yaml.safe_load(check_bounds(text))


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, str(k)))
    else:
        yield path, node


def yaml_error_message(schema, text: str, defaults, exc: Exception) -> str:
    """One line saying why ``yaml_load_typed(schema, text)`` failed with
    ``exc``: the line and column of a YAML syntax error, or the field whose
    value cannot be read as its type (each field of ``text`` is loaded on
    its own, with Drake's own loader, to find it); values cut short
    (:func:`~exo_drake.config.checker.short`)."""
    if isinstance(exc, YamlBoundsError):
        return str(exc)
    if isinstance(exc, yaml.YAMLError):
        mark = getattr(exc, "problem_mark", None)
        where = (f" at line {mark.line + 1}, column {mark.column + 1}"
                 if mark is not None else "")
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        return f"YAML syntax error{where}: {problem}"
    try:
        data = safe_load(text)
    except (yaml.YAMLError, ValueError):
        data = None
    for path, value in _leaves(data if isinstance(data, dict) else {}):
        node = value
        for k in reversed(path):
            node = {k: node}
        try:
            yaml_load_typed(schema=schema, data=yaml.safe_dump(node),
                            defaults=defaults)
        except Exception as e:
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            if "unknown to the schema" in msg:
                return f"{'.'.join(path)}: unknown field"
            return (f"{'.'.join(path)}: cannot read {short(value)} "
                    f"({msg[:120]})")
    return (str(exc).splitlines()[0][:200] if str(exc)
            else type(exc).__name__)


def load_typed_yaml(schema, *, path: Path | None = None, text: str | None = None,
                    defaults):
    """``yaml_load_typed`` of a file or a YAML string within the bounds;
    any failure (unknown key, wrong type, YAML syntax, unreadable file, over
    a bound) raises ``ValueError`` with one line naming the field
    (:func:`yaml_error_message`)."""
    try:
        text = read_yaml(path) if path is not None else check_bounds(text or "")
        return yaml_load_typed(schema=schema, data=text, defaults=defaults)
    except OSError as e:
        raise ValueError(f"cannot read ({e.strerror or e})") from e
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError) as e:
        raise ValueError(yaml_error_message(schema, text or "", defaults, e)) \
            from e
