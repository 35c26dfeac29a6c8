"""``[foxglove]``'s rights keys: read, checked with located errors, and the zenoh account the
launcher gives the server under an ACL (no more than what it serves)."""

import pytest

from genomz.deploy.foxglove_process import RIGHTS_FILE, ZENOH_USER, FoxgloveServer
from genomz.deploy.model import DeploymentError, load
from genomz.deploy.network import acl_config, write_owner_only
from genomz.foxglove.access import read_rights
from tests.support import ROOT

FIXTURES = ROOT / "tests" / "fixtures" / "deploy"

REFUSED = [
    ("foxglove_remote_host.toml", "foxglove.host", "0.0.0.0 is not a loopback address"),
    ("foxglove_services_entry.toml", "foxglove.services.allow.0", "expected SERVICE or COMPONENT/SERVICE, got 'kill now'"),
    ("foxglove_services_both.toml", "foxglove.services.deny", "'kill' is both allowed and denied"),
    ("foxglove_services_key.toml", "foxglove.services.alow", "unknown key (did you mean 'allow'?)"),
    ("foxglove_anonymous_call.toml", "foxglove.anonymous", "a client without a token never calls"),
    ("foxglove_origin_bad.toml", "foxglove.origins.0", "expected an origin (scheme://host[:port]), got 'evil'"),
    ("foxglove_user_unknown.toml", "foxglove.user", "expected a user of [zenoh.acl], got 'nobody'"),
]


@pytest.mark.parametrize("fixture,key,message", REFUSED, ids=[c[0] for c in REFUSED])
def test_each_bad_rights_key_is_refused_with_its_file_line_and_key(fixture, key, message):
    with pytest.raises(DeploymentError) as e:
        load(FIXTURES / fixture)
    assert e.value.file.endswith(fixture) and e.value.key == key and e.value.line is not None, str(e.value)
    assert message in e.value.message and "\n" not in str(e.value)


def test_a_remote_host_is_taken_with_allow_remote():
    d = load(FIXTURES / "foxglove_remote_host.toml", ["foxglove.allow_remote=true"])
    assert (d.foxglove.host, d.foxglove.allow_remote) == ("0.0.0.0", True)


def test_the_rights_keys_are_read():
    fox = load(FIXTURES / "foxglove_rights.toml").foxglove
    assert (fox.user, fox.anonymous, fox.origins) == ("viewer", ("read",), ("http://lab.example:8080",))
    assert (fox.allow_services, fox.deny_services) == (("kill",), ("demo/SetSpeed",))


def test_under_an_acl_the_server_gets_an_account_of_its_own_not_the_components(tmp_path):
    d = load(FIXTURES / "foxglove_rights.toml")
    server = FoxgloveServer(d, tmp_path)
    assert server.account.user == ZENOH_USER and server.account.rights == ("read", "call")
    assert set(server.tokens) == {"viewer", "operator"} and len(set(server.tokens.values())) == 2
    policies = {p["id"]: p["rules"] for p in acl_config(d, server.accounts())["policies"]}
    assert policies[f"policy-{ZENOH_USER}"] == ["read-declare", "read-query", "read-receive", "call"]
    assert policies["policy-robot"] == ["all"]


def test_the_account_only_reads_when_no_user_may_call(tmp_path):
    d = load(FIXTURES / "foxglove_rights.toml", ["zenoh.acl.operator=[\"read\"]"])
    assert FoxgloveServer(d, tmp_path).account.rights == ("read",)


def test_without_an_acl_there_is_no_account_nor_token(tmp_path):
    d = load(ROOT / "deploy" / "demo.toml", ["foxglove.port=8765"])
    server = FoxgloveServer(d, tmp_path)
    assert server.account is None and server.tokens == {}


def test_the_launcher_gives_the_server_the_rights_it_decided_with_the_overrides(tmp_path):
    d = load(FIXTURES / "foxglove_rights.toml", ["foxglove.services.allow=[]", "zenoh.acl.operator=[\"read\"]",
                                                 "foxglove.host=0.0.0.0", "foxglove.allow_remote=true"])
    server = FoxgloveServer(d, tmp_path)
    command = server.command()
    assert "--allow-remote" in command and command[command.index("--rights") + 1] == str(tmp_path / RIGHTS_FILE)
    assert command[command.index("--tokens") + 1] == str(tmp_path / "foxglove-tokens")
    write_owner_only(tmp_path / RIGHTS_FILE, server.rights().document())
    rights = read_rights(tmp_path / RIGHTS_FILE)
    assert rights.acl == {"viewer": {"read"}, "operator": {"read"}}  # the override, not the file's
    assert not rights.policy.serves("demo", "kill") and not rights.policy.serves("demo", "SetSpeed")
    assert (rights.anonymous, rights.origins) == ({"read"}, ("http://lab.example:8080",))
