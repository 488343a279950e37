"""A secure lab: who may do what on the bus, as Zenoh's own mutual TLS and access control.

Every machine holds the lab's CA certificate and its own certificate and key; the
certificate's common name is the node's *role*. The hub (the node that listens)
admits only TLS links whose certificate the CA signed, and lets each role put,
subscribe to, query or serve only its own keys (below, under ``hil/<rig>/``); what no
role allows is denied. A lab adds roles or changes one in its lab file (``roles:``).

Plain data in, plain data out: :mod:`experiment.wire.bus` turns it into the session's
configuration.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

import yaml

from ..core.params import ConfigError

KINDS = ("put", "subscribe", "query", "serve", "announce", "watch")  # what a role may do with a key expression
# announce: declare a readiness token (Zenoh liveliness); watch: hear the tokens (a liveliness subscriber or query)

# The built-in roles; key expressions are relative to hil/<rig>/ (any rig of this hub). Only
# the session and the loop see what names an algorithm: start requests, tick batches.
ROLES: dict[str, dict[str, list[str]]] = {
    "loop": {  # the decision loop, when it is not itself the hub
        "put": ["vehicle", "pedestrians", "trial/ticks", "trial/events", "trial/scene", "health/*"],
        "subscribe": ["tracker/*", "joystick/*"],
        "serve": ["trial/control", "trial/scene"],
        "announce": ["ready/loop"],
    },
    "session": {  # the session manager: the only one that starts and stops trials and stores their data
        "query": ["trial/control", "trial/scene"],
        "subscribe": [
            "trial/ticks",
            "trial/events",
            "trial/scene",
            "health/*",
            "vehicle",
            "pedestrians",
            "tracker/*",
            "joystick/*",
        ],
        "put": ["session/state", "session/questionnaire", "session/progress", "session/unblinded"],
        "serve": ["session/answer", "session/command"],
        "watch": ["ready/*"],
    },
    "device": {  # a tracker or gamepad bridge: it only publishes (an LSL bridge its health too)
        "put": ["tracker/*", "joystick/*", "pad/*", "health/bridge-$*"],
        "announce": ["ready/bridge-$*"],
    },
    "lsl": {  # the rig's LSL outlet (lsl-out): what a view hears, and the trial events; no key names an algorithm
        "subscribe": ["vehicle", "pedestrians", "trial/events", "trial/scene", "session/state"],
        "announce": ["ready/lsl-out"],
    },
    "simulated": {  # a simulated participant, told each trial's scenario by its events (no event names an algorithm);
        "put": [
            "tracker/*",
            "joystick/*",
            "pad/*",
        ],  # it answers the questionnaires its page would show, as a view does
        "subscribe": [
            "vehicle",
            "pedestrians",
            "trial/events",
            "trial/scene",
            "session/state",
            "session/questionnaire",
        ],
        "query": ["session/answer", "trial/scene"],
        "announce": ["ready/sim-$*"],
    },
    "view": {  # the participant's page: what it draws and asks, and its answers; never trial data or the key
        "subscribe": [
            "vehicle",
            "pedestrians",
            "trial/scene",
            "tracker/*",
            "joystick/*",
            "pad/*",
            "session/state",
            "session/questionnaire",
        ],
        "query": ["session/answer", "trial/scene"],
        "announce": ["ready/view-participant", "ready/view-participant-$*"],  # -K: pedestrian K's page (K > 1)
    },
    "monitor": {  # the experimenter's monitor: its buttons, the loop's health, the key only if the session unblinds
        "subscribe": [
            "vehicle",
            "pedestrians",
            "trial/scene",
            "health/*",
            "session/state",
            "session/progress",
            "session/unblinded",
        ],
        "query": ["session/command", "trial/scene"],
        "announce": ["ready/view-monitor"],
    },
}

# Zenoh messages at the hub for each kind of permission: (flow, messages)
_MESSAGES = {
    "put": (("ingress", ["put"]), ("egress", ["declare_subscriber"])),
    "subscribe": (("ingress", ["declare_subscriber"]), ("egress", ["put"])),
    "query": (("ingress", ["query"]), ("egress", ["declare_queryable", "reply"])),
    "serve": (("ingress", ["declare_queryable", "reply"]), ("egress", ["query"])),
    "announce": (("ingress", ["liveliness_token"]), ("egress", ["declare_liveliness_subscriber", "liveliness_query"])),
    "watch": (("ingress", ["declare_liveliness_subscriber", "liveliness_query"]), ("egress", ["liveliness_token"])),
}


@dataclass(frozen=True)
class Tls:
    """This node's TLS credentials: the lab's CA certificate, its own certificate and key (PEM files)."""

    ca: str
    cert: str
    key: str


class Secure(TypedDict, total=False):
    """A node's security, as :meth:`experiment.wire.bus.Endpoints.hub` and ``node`` take it."""

    tls: Tls | None
    roles: dict[str, dict[str, list[str]]] | None  # the lab's (None: ROLES)
    insecure: bool  # plain TCP beyond loopback, knowingly


def tls_from(ca: str | None, cert: str | None, key: str | None, where: str = "--tls") -> Tls | None:
    """Credentials from flags or a lab file; all three or none, and every file readable."""
    given = {"ca": ca, "cert": cert, "key": key}
    if not any(given.values()):
        return None
    missing = [k for k, v in given.items() if not v]
    if missing:
        raise ConfigError(f"{where}: TLS needs the CA certificate, a certificate and its key; no {', '.join(missing)}")
    for k, v in given.items():
        if not Path(str(v)).is_file():
            raise ConfigError(f"{where}-{k} {v}: no such file (experiment lab-certs makes them)")
    return Tls(str(ca), str(cert), str(key))


def load_lab(path: str | Path) -> tuple[Tls | None, dict[str, dict[str, list[str]]]]:
    """A lab file (YAML): ``tls: {ca, cert, key}`` (paths relative to the file) and
    ``roles:`` that add to or replace the built-in ones, each ``{common_names, put,
    subscribe, query, serve}``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as e:
        raise ConfigError(f"{path}: {e}") from None
    if not isinstance(data, dict) or set(data) - {"tls", "roles"}:
        raise ConfigError(f"{path}: expected a mapping with the keys tls and roles")
    tls = data.get("tls") or {}
    if not isinstance(tls, dict) or set(tls) - {"ca", "cert", "key"}:
        raise ConfigError(f"{path}: tls: expected a mapping with the keys ca, cert and key")
    files = {k: str(path.parent / v) if v else None for k, v in tls.items()}
    return tls_from(files.get("ca"), files.get("cert"), files.get("key"), f"{path}: tls"), roles_from(
        data.get("roles") or {}, f"{path}: roles"
    )


def roles_from(extra: Mapping[str, Any], where: str) -> dict[str, dict[str, list[str]]]:
    """The built-in roles with a lab's additions and changes, every field checked."""
    if not isinstance(extra, Mapping):
        raise ConfigError(f"{where}: expected a mapping of role names to their permissions")
    roles = {name: dict(perms) for name, perms in ROLES.items()}
    for name, perms in extra.items():
        if not isinstance(perms, Mapping) or set(perms) - {*KINDS, "common_names"}:
            raise ConfigError(f"{where}.{name}: allowed keys: common_names, {', '.join(KINDS)}")
        for kind, keys in perms.items():
            if not (isinstance(keys, list) and keys and all(isinstance(k, str) and k for k in keys)):
                raise ConfigError(f"{where}.{name}.{kind}: expected a list of key expressions under hil/<rig>/")
        roles[str(name)] = {k: list(v) for k, v in perms.items()}
    return roles


def tls_config(tls: Tls, listening: bool, connecting: bool) -> dict[str, Any]:
    """Zenoh's ``transport.link`` for mutual TLS, TLS links only."""
    link: dict[str, Any] = {"root_ca_certificate": tls.ca, "enable_mtls": True, "verify_name_on_connect": True}
    if listening:
        link |= {"listen_private_key": tls.key, "listen_certificate": tls.cert}
    if connecting:
        link |= {"connect_private_key": tls.key, "connect_certificate": tls.cert}
    return {"link": {"protocols": ["tls"], "tls": link}}


def acl_config(roles: Mapping[str, Mapping[str, Sequence[str]]]) -> dict[str, Any]:
    """Zenoh's ``access_control``: deny by default, each role (certificate common name)
    allowed exactly its keys."""
    rules, subjects, policies = [], [], []
    for role, perms in roles.items():
        ids = []
        for kind in KINDS:
            keys = [f"hil/*/{k}" for k in perms.get(kind, ())]
            for flow, messages in _MESSAGES[kind] if keys else ():
                rid = f"{role}:{kind}:{flow}"
                rule = {"id": rid, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": keys}
                rules.append(rule)
                ids.append(rid)
        subjects.append({"id": role, "cert_common_names": list(perms.get("common_names", [role]))})
        if ids:
            policies.append({"id": f"role:{role}", "rules": ids, "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def host_of(endpoint: str) -> str:
    """The host of ``proto/host:port[#options]``."""
    address = endpoint.partition("/")[2].partition("#")[0]
    return address.rpartition(":")[0] or address


def loopback(endpoint: str) -> bool:
    host = host_of(endpoint).strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


def check_endpoints(listen: Sequence[str], connect: Sequence[str], tls: Tls | None, insecure: bool) -> list[str]:
    """Refuse what would expose a lab; the warnings to print for what ``insecure`` allows."""
    warnings = []
    for e in (*listen, *connect):
        proto = e.partition("/")[0]
        if proto == "tls" and tls is None:
            raise ConfigError(f"{e}: a tls/ endpoint needs --tls-ca, --tls-cert and --tls-key (or --lab FILE)")
        if tls is not None and proto != "tls":
            raise ConfigError(f"{e}: with TLS configured every endpoint is tls/HOST:PORT")
        if proto != "tls" and not loopback(e):
            what = "listen on" if e in listen else "connect to"
            if not insecure:
                raise ConfigError(
                    f"refusing to {what} {e} without TLS: anyone on that network could start trials, read the "
                    "color key and forge data. Give --tls-ca/--tls-cert/--tls-key or --lab FILE (README: a secure "
                    "lab), or --insecure to accept that"
                )
            warnings.append(f"warning: --insecure: {what} {e} without TLS or access control")
    return warnings
