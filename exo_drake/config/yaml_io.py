"""Typed YAML with one-line errors: Drake's ``yaml_load_typed`` of a file or
a string, every failure (YAML syntax, an unknown key, a value of the wrong
type, an unreadable file) one line naming the line and column or the
field."""

from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed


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
    its own, with Drake's own loader, to find it)."""
    if isinstance(exc, yaml.YAMLError):
        mark = getattr(exc, "problem_mark", None)
        where = (f" at line {mark.line + 1}, column {mark.column + 1}"
                 if mark is not None else "")
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        return f"YAML syntax error{where}: {problem}"
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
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
            return f"{'.'.join(path)}: cannot read {value!r} ({msg})"
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def load_typed_yaml(schema, *, path: Path | None = None, text: str | None = None,
                    defaults):
    """``yaml_load_typed`` of a file or a YAML string; any failure (unknown
    key, wrong type, YAML syntax, unreadable file) raises ``ValueError``
    with one line naming the field (:func:`yaml_error_message`)."""
    try:
        if path is not None:
            text = Path(path).read_text()
        return yaml_load_typed(schema=schema, data=text, defaults=defaults)
    except OSError as e:
        raise ValueError(f"cannot read ({e.strerror or e})") from e
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError) as e:
        raise ValueError(yaml_error_message(schema, text or "", defaults, e)) \
            from e
