"""What a scenario file may name (docs/security.md): the fields that name
files the commands read (:data:`PATH_FIELDS`) and the LCM buses, by where
each field came from (:class:`Origin`): the rows of the one checker for
them (:func:`file_rows`, :func:`lcm_url_spec`, in :mod:`exo_drake.config.
scenario_table`) and the relative paths of a file taken from its folder
(:func:`files_beside`)."""

from __future__ import annotations

import dataclasses as dc
import os
from pathlib import Path
from typing import Optional

from exo_drake.config.checker import Table, get, rule, short
from exo_drake.config.params import MODELS_DIR
from exo_drake.ports import FILE_LCM_URL, LCM_URL

# the scenario fields that name a file the commands read
PATH_FIELDS = ("person.gait_file", "person.impedance_file", "params_file")


@dc.dataclass(frozen=True)
class Origin:
    """Where a loaded scenario's fields came from: ``folder``, the folder of
    its file (``None``: no file -- the defaults, a scenario built in code or
    one a run recorded), and ``given``, the fields the command line (or the
    calling code) set on top (:func:`~exo_drake.config.scenario.
    override_fields` of each override). A field read from the file may name
    only files under ``folder`` or the project's ``models/`` and only the
    LCM URLs of :data:`~exo_drake.ports.FILE_LCM_URL`; a field given on the
    command line, any file and any LCM provider (the user named it)."""

    folder: Optional[Path] = None
    given: frozenset = frozenset()

    def from_file(self, field: str) -> bool:
        return self.folder is not None and not any(
            field == g or field.startswith(g + ".") for g in self.given)


def _under(path: str, roots) -> bool:
    p = Path(path).resolve()
    return any(p.is_relative_to(r.resolve()) for r in roots)


def file_rows(field: str, origin: Origin) -> Table:
    """A file field: from a scenario file, under its folder or models/
    (checked before the file is looked at); a file that exists ('' = the
    default of models/)."""
    roots = (origin.folder, MODELS_DIR) if origin.folder else ()
    return ((field, rule(
                lambda x, _: (x == "" or not origin.from_file(field)
                              or _under(x, roots)),
                lambda x, _: f"{short(x)} is outside the scenario's folder "
                             f"{origin.folder} and the project's models/: a "
                             "scenario file may name files there only (name "
                             f"it on the command line, --set {field}=PATH)")),
            (field, rule(lambda x, _: x == "" or Path(x).is_file(),
                         lambda x, _: f"{short(x)} does not exist")))


def lcm_url_spec(field: str, origin: Origin):
    """The rule of the LCM URL ``field`` (``lcm_buses.NAME.lcm_url``)."""
    if origin.from_file(field):
        return rule(
            lambda u, _: isinstance(u, str) and bool(FILE_LCM_URL.match(u)),
            "must be udpm://GROUP:PORT?OPTIONS (e.g. "
            "udpm://239.255.76.67:7667?ttl=0) or memq://NAME in a scenario "
            "file (other LCM providers only from the command line, "
            "--lcm-url)", got=True)
    return rule(
        lambda u, _: isinstance(u, str) and bool(LCM_URL.match(u)),
        "must look like memq://..., udpm://HOST:PORT?ttl=0, "
        "tcpq://... or file://...", got=True)


def files_beside(s, folder: Path):
    """The scenario ``s`` with each relative path of :data:`PATH_FIELDS` (as
    read from the scenario file in ``folder``) taken from that folder."""
    for field in PATH_FIELDS:
        v = get(s, field)
        if v and not Path(v).is_absolute():
            owner, _, name = field.rpartition(".")
            setattr(get(s, owner) if owner else s, name,
                    str(Path(os.path.normpath(folder / v))))
    return s
