"""From parsed flags to a scenario: the one rule for a field given twice,
the overrides in the order that makes it hold, the scenario loaded.

Imported by the commands when they run (it loads the scenario module, and
with it Drake's config structs); the flags themselves are
:mod:`exo_drake.cli.flags`.
"""

from __future__ import annotations

import argparse
import dataclasses as dc

import yaml

from exo_drake.cli.flags import FLAG_FIELDS, fail
from exo_drake.config.params import ExoParams, ParamError
from exo_drake.hardware.auth import AuthError, MessageAuth
from exo_drake.config.scenario import (DEFAULT_SCENARIO_FILE, Scenario,
                                       ScenarioError, load_scenario,
                                       override_fields)
from exo_drake.config.yaml_io import safe_load
from exo_drake.hardware.x2.config import (INTERFACES, X2Config,
                                          check_x2_config, load_x2_config)
from exo_drake.runs.lockstep import subject_params


def _fields(key: str) -> frozenset[str]:
    return frozenset(override_fields(key))


def _within(a: frozenset[str], b: frozenset[str]) -> bool:
    """Every field of ``a`` is a field of ``b`` or below one."""
    return all(any(x == y or x.startswith(y + ".") for y in b) for x in a)


def flag_items(args: argparse.Namespace) -> list[tuple[str, str, str]]:
    """(key, value, how it was given) for every scenario field on the
    command line: the ``--set`` items in order, then the flags given."""
    items = []
    for o in getattr(args, "overrides", ()):
        key, eq, value = o.partition("=")
        if not eq:
            raise ScenarioError(f"override {o!r}: expected key=value")
        items.append((key.strip(), value, f"--set {o}"))
    for flag, (dest, key) in FLAG_FIELDS.items():
        v = getattr(args, dest, None)
        if v is None or v is False:
            continue
        if flag == "--no-drive":
            items.append((key, "no-drive", flag))
        else:
            items.append((key, f"{v!r}" if isinstance(v, float) else str(v),
                          f"{flag} {v:g}" if isinstance(v, float) else
                          f"{flag} {v}"))
    return items


def given_once(command: str, args: argparse.Namespace) -> None:
    """SystemExit (one line naming both) if the command line gives a
    scenario field twice: two keys that set the same fields (``--duration``
    and ``--set duration=``, ``--mode`` and ``--set controller.mode=``, a
    key in two ``--set``). A key that sets part of what another sets
    (``controller.form`` within ``controller``, ``subject.body_mass``
    within ``subject``) refines it (:func:`ordered_overrides`)."""
    try:
        items = flag_items(args)
    except ScenarioError as e:
        raise fail(command, str(e))
    for i, (key, _, how) in enumerate(items):
        for other, _, how_other in items[:i]:
            if _fields(key) == _fields(other):
                field = ", ".join(sorted(_fields(key)))
                raise fail(command, f"{how_other} and {how} both give "
                                    f"{field}; give it once")


def ordered_overrides(items: list[tuple[str, str, str]]) -> list[str]:
    """``key=value`` overrides with every key before the keys that refine
    it (``controller=simplified`` before ``controller.form=diagram``,
    whatever their order on the command line), else in order."""
    out: list[tuple[str, str, str]] = []
    for it in items:
        mine = _fields(it[0])
        # before the first one it contains (a broader key applies first)
        at = next((j for j, o in enumerate(out)
                   if _within(_fields(o[0]), mine) and _fields(o[0]) != mine),
                  len(out))
        out.insert(at, it)
    return [f"{k}={v}" for k, v, _ in out]


def take_from_set(command: str, args: argparse.Namespace, flag: str) -> None:
    """A ``--set`` of the field of ``flag`` (``--set duration=4`` for
    ``--duration``) moved into the flag's attribute, for a command that has
    its own default for the field: the value given on the command line,
    either way, is the one the command uses. Call after
    :func:`given_once`."""
    dest, key = FLAG_FIELDS[flag]
    if getattr(args, dest, None) is not None:
        return
    for o in list(args.overrides):
        k, _, value = o.partition("=")
        if _fields(k.strip()) == _fields(key):
            try:
                number = safe_load(value)
                ok = isinstance(number, (int, float)) and not isinstance(number, bool)
            except (yaml.YAMLError, ValueError):
                ok = False
            if not ok:
                raise fail(command, f"--set {o}: {key} must be a number")
            setattr(args, dest, float(number))
            args.overrides.remove(o)


def trial_fields(command: str, args: argparse.Namespace) -> dict:
    """For a command that runs many trials (experiment, sweep, tune): the
    one rule applied (:func:`given_once`), a ``--set`` of ``--duration``'s
    or ``--noise``'s field moved into the flag (:func:`take_from_set`), and
    ``{"duration": ...}`` when the command line gave one (else the
    command's own default stands)."""
    given_once(command, args)
    for flag in ("--duration", "--noise"):
        take_from_set(command, args, flag)
    return {} if args.duration is None else {"duration": args.duration}


def resolve_scenario(args: argparse.Namespace, *, command: str = "") -> Scenario:
    """The scenario of the flags (``--scenario``, then the ``--set`` items
    and the flags, :func:`ordered_overrides`), a field given twice refused
    (:func:`given_once`); ``ScenarioError`` (one line, naming the file or
    override and the field) if it cannot be loaded."""
    given_once(command or getattr(args, "command", "") or "?", args)
    return load_scenario(args.scenario or DEFAULT_SCENARIO_FILE,
                         ordered_overrides(flag_items(args)))


def resolve(command: str, args: argparse.Namespace
            ) -> tuple[Scenario, ExoParams]:
    """(scenario, subject-fitted params) from the scenario flags."""
    try:
        scenario = resolve_scenario(args, command=command)
        params = subject_params(scenario)
    except (ScenarioError, ParamError) as e:
        raise fail(command, str(e))
    return scenario, params


def x2_config(args: argparse.Namespace) -> X2Config:
    """The X2 network config of ``--x2-config`` with ``--can``'s bus
    (ParamError naming the field or flag)."""
    c = load_x2_config(args.x2_config)
    if args.can:
        parts = args.can.split(":")
        if parts[0] not in INTERFACES or len(parts) not in (2, 3):
            raise ParamError(f"--can: must be INTERFACE:CHANNEL[:PORT] with "
                             f"INTERFACE one of {', '.join(INTERFACES)}, got "
                             f"{args.can!r}")
        bus = dc.replace(c.bus, interface=parts[0], channel=parts[1])
        if len(parts) == 3:
            try:
                bus = dc.replace(bus, port=int(parts[2]))
            except ValueError:
                raise ParamError(f"--can: port must be an integer, got "
                                 f"{parts[2]!r}") from None
        c = dc.replace(c, bus=bus)
        if bus.interface != "socketcan":
            # a separate IMU bus (imu.channel, e.g. can1) exists only on a
            # robot: a simulated network carries the IMU's frames itself
            c = dc.replace(c, imu=dc.replace(c.imu, channel=""))
        try:
            check_x2_config(c)
        except ParamError as e:
            raise ParamError(f"--can: {e}") from e
    return c


def security_of(command: str, args: argparse.Namespace, *,
                optional: bool = False) -> MessageAuth:
    """The :class:`~exo_drake.hardware.auth.MessageAuth` of ``--key`` /
    ``--insecure`` (:func:`exo_drake.cli.flags.add_security_flags`), or
    SystemExit with one line."""
    insecure = getattr(args, "insecure", False)
    if args.key and insecure:
        raise fail(command, "--key and --insecure: give one of them")
    if args.key:
        try:
            return MessageAuth.from_key_file(args.key)
        except AuthError as e:
            raise fail(command, f"--key: {e}")
    if insecure or optional:
        return MessageAuth.insecure()
    raise fail(command, "no --key: the exo's messages are authenticated "
                        "with a key file (`exo-drake keygen FILE` makes "
                        "one); --insecure runs without (anyone on the bus "
                        "could command the exo)")
