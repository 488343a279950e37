"""The secure lab's configuration: roles into Zenoh's access control, lab files, endpoints."""

import argparse

import pytest

from experiment.core.params import ConfigError
from experiment.wire import bus
from experiment.wire.access import ROLES, acl_config, check_endpoints, load_lab, loopback


def _allowed(acl: dict, role: str, message: str, flow: str) -> set[str]:
    ids = next(p["rules"] for p in acl["policies"] if p["subjects"] == [role])
    rules = [r for r in acl["rules"] if r["id"] in ids and message in r["messages"] and flow in r["flows"]]
    return {k for r in rules for k in r["key_exprs"]}


def test_only_the_session_may_use_trial_control_and_only_the_loop_publish_trial_data():
    acl = acl_config(ROLES)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"]: s["cert_common_names"] for s in acl["subjects"]}["view"] == ["view"]
    queriers = {role for role in ROLES if "hil/*/trial/control" in _allowed(acl, role, "query", "ingress")}
    servers = {role for role in ROLES if "hil/*/trial/control" in _allowed(acl, role, "declare_queryable", "ingress")}
    assert queriers == {"session"} and servers == {"loop"}
    for key in ("trial/ticks", "trial/events", "vehicle", "pedestrians"):
        assert {r for r in ROLES if f"hil/*/{key}" in _allowed(acl, r, "put", "ingress")} == {"loop"}
    readers = {r for r in ROLES if "hil/*/trial/ticks" in _allowed(acl, r, "put", "egress")}
    assert readers == {"session"}  # tick batches name the algorithm's decisions
    views = {"hil/*/vehicle", "hil/*/tracker/*", "hil/*/session/state", "hil/*/session/questionnaire"}
    views |= {"hil/*/joystick/*", "hil/*/pad/*"}  # the gamepad, to answer at the wall
    views |= {"hil/*/trial/scene"}  # the street of the running trial: geometry, calibration, eHMI, color
    views |= {"hil/*/pedestrians"}  # every pedestrian of a trial of several, to draw them
    assert _allowed(acl, "view", "put", "egress") == views  # the participant's page: never the unblinded key
    monitor_only = ("session/progress", "session/unblinded")
    for key in monitor_only:
        assert {r for r in ROLES if f"hil/*/{key}" in _allowed(acl, r, "put", "egress")} == {"monitor"}
    assert {r for r in ROLES if "hil/*/session/answer" in _allowed(acl, r, "query", "ingress")} == {"view", "simulated"}
    assert _allowed(acl, "monitor", "query", "ingress") == {"hil/*/session/command", "hil/*/trial/scene"}
    assert {r for r in ROLES if "hil/*/session/unblinded" in _allowed(acl, r, "put", "egress")} == {"monitor"}
    assert {r for r in ROLES if _allowed(acl, r, "declare_queryable", "ingress")} == {"loop", "session"}


def test_a_lab_file_adds_roles_and_names_what_is_wrong(tmp_path):
    for name in ("ca.pem", "hub.pem", "hub.key"):
        (tmp_path / name).write_text("-")
    lab = tmp_path / "lab.yaml"
    lab.write_text(
        "tls: {ca: ca.pem, cert: hub.pem, key: hub.key}\n"
        "roles:\n  kiosk: {subscribe: ['view/**']}\n  view: {common_names: [view, wall], subscribe: [vehicle]}\n"
    )
    args = argparse.Namespace(mode=None, listen=None, connect=None, lab=str(lab), insecure=False)
    ep = bus.Endpoints.from_flags(args, hub=True)
    assert ep.tls.cert == str(tmp_path / "hub.pem") and ep.listen == (bus.SECURE_ENDPOINT,)
    acl = acl_config(ep.roles)
    assert _allowed(acl, "kiosk", "put", "egress") == {"hil/*/view/**"}
    assert {s["id"]: s["cert_common_names"] for s in acl["subjects"]}["view"] == ["view", "wall"]
    assert _allowed(acl, "view", "put", "egress") == {"hil/*/vehicle"}  # replaced, not merged
    for text, message in (
        ("tls: {ca: ca.pem, cert: hub.pem}\n", "no key"),
        ("tls: {ca: ca.pem, cert: nope.pem, key: hub.key}\n", "nope.pem: no such file"),
        ("roles: {view: {publish: [x]}}\n", "roles.view: allowed keys"),
        ("roles: {view: {put: vehicle}}\n", "roles.view.put: expected a list"),
        ("colours: 3\n", "expected a mapping with the keys tls and roles"),
    ):
        lab.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_lab(lab)


def test_endpoints_beyond_loopback_need_tls_or_insecure():
    assert loopback("tcp/127.0.0.1:7447") and loopback("tcp/[::1]:7447") and loopback("tcp/localhost:1")
    assert not loopback("tcp/0.0.0.0:7447") and not loopback("tcp/10.0.0.2:7447")
    assert check_endpoints(["tcp/127.0.0.1:7447"], [], None, False) == []
    with pytest.raises(ConfigError, match=r"refusing to listen on tcp/0\.0\.0\.0:7447 without TLS"):
        check_endpoints(["tcp/0.0.0.0:7447"], [], None, False)
    assert "without TLS" in check_endpoints([], ["tcp/10.0.0.2:7447"], None, True)[0]
    with pytest.raises(ConfigError, match="needs --tls-ca"):
        check_endpoints(["tls/0.0.0.0:7447"], [], None, False)


def test_wire_md_lists_every_key_and_every_roles_permissions_as_the_code_has_them():
    """A key the code publishes, or a permission of a role, that WIRE.md does not state fails here."""
    import re
    from pathlib import Path

    from experiment.wire import bus

    wire = (Path(__file__).resolve().parents[2] / "docs" / "WIRE.md").read_text()
    keys = bus.Keys("<rig>")
    exprs = {getattr(keys, name) for name in dir(bus.Keys) if isinstance(getattr(bus.Keys, name), property)}
    exprs |= {keys.tracker("<device>"), keys.joystick("<device>"), keys.pad("<device>"), keys.health("<node>")}
    table = {m.group(1) for m in re.finditer(r"^\| `(hil/<rig>/[^`]+)` \|", wire, re.M)}
    assert exprs - {"hil/<rig>/ready/*"} <= table | {"hil/<rig>/ready/<node>"}, sorted(exprs - table)
    for role, allowed in ROLES.items():
        row = re.search(rf"^\| `{role}`[^|]*\|(.*)\|$", wire, re.M)
        assert row, f"WIRE.md has no row for the role {role}"
        put, subscribe, query, serve, last = (c.strip() for c in row.group(1).split("|"))
        listed = lambda cell: re.findall(r"`([^`]+)`", cell)  # noqa: E731
        for kind, cell in (("put", put), ("subscribe", subscribe), ("query", query), ("serve", serve)):
            assert listed(cell) == allowed.get(kind, []), (role, kind, listed(cell))
        assert listed(last) == allowed.get("announce", []) + allowed.get("watch", []), (role, last)


def test_wire_md_names_every_field_of_the_json_messages_the_schemas_close():
    """Health, the trial's scene and every trial event: each field is written in WIRE.md."""
    import json
    import re
    from pathlib import Path

    docs = Path(__file__).resolve().parents[2] / "docs"
    wire = (docs / "WIRE.md").read_text()
    named = set(re.findall(r"`([a-z_]+)`", wire)) | set(re.findall(r'"([a-z_]+)":', wire))
    fields = set()
    for name in ("health", "trial-scene", "trial-event"):
        schema = json.loads((docs / "schemas" / f"{name}.schema.json").read_text())
        for part in [schema, *schema.get("oneOf", [])]:
            fields |= set(part.get("properties", {}))
            fields |= {p.get("const") for p in part.get("properties", {}).values() if isinstance(p.get("const"), str)}
    fields -= {"v", "loop"}
    assert not fields - named, sorted(fields - named)
