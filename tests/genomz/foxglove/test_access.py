"""The rights policy of the Foxglove server (genomz.foxglove.access), alone."""

import os

import pytest

from genomz.foxglove.access import ALL_RIGHTS, Access, AccessError, ServicePolicy, is_loopback, read_tokens, token_of_request

ACL = {"viewer": frozenset({"read"}), "operator": frozenset({"read", "call"})}


def test_without_an_acl_everyone_reads_and_calls():
    assert Access().rights(None) == (None, ALL_RIGHTS)


def test_under_an_acl_a_token_gives_its_users_rights_none_gives_the_anonymous_ones_a_wrong_one_nothing():
    access = Access(ACL, {"t-view": "viewer", "t-op": "operator"}, frozenset({"read"}))
    assert access.rights("t-op") == ("operator", {"read", "call"})
    assert access.rights("t-view") == ("viewer", {"read"})
    assert access.rights(None) == (None, {"read"})
    assert access.rights("t-vie") is None
    assert Access(ACL, {"t-view": "viewer"}).rights(None) == (None, frozenset())
    assert not Access(ACL, {"t-view": "viewer"}).may_call_at_all()


def test_a_token_comes_from_the_url_or_a_bearer_header():
    assert token_of_request("/?token=abc&x=1", None) == "abc"
    assert token_of_request("/", "Bearer xyz") == "xyz"
    assert token_of_request("/", None) is None


def test_origins():
    access = Access(origins=("http://lab.example",))
    assert all(access.origin_allowed(o) for o in (None, "https://app.foxglove.dev", "file://", "null",
                                                  "http://lab.example/"))
    assert not any(access.origin_allowed(o) for o in ("http://evil.example", "https://app.foxglove.dev.evil.example",
                                                      "http://localhost:8080"))


def test_the_services_served():
    policy = ServicePolicy(allow=("demo/kill",), deny=("GetSpeed",))
    assert policy.serves("demo", "kill") and not policy.serves("other", "kill")
    assert not policy.serves("demo", "connect_port") and not policy.serves("demo", "GetSpeed")
    assert policy.serves("demo", "SetSpeed")


def test_loopback():
    assert all(map(is_loopback, ["127.0.0.1", "127.3.2.1", "::1", "localhost"]))
    assert not any(map(is_loopback, ["0.0.0.0", "::", "192.168.1.4", "robot.local"]))


def test_a_token_file_others_may_read_is_refused(tmp_path):
    path = tmp_path / "tokens"
    path.write_text("viewer abc\n")
    os.chmod(path, 0o644)
    with pytest.raises(AccessError, match="readable by others"):
        read_tokens(path)
    os.chmod(path, 0o600)
    assert read_tokens(path) == {"abc": "viewer"}


def test_a_rights_file_is_read_back_and_a_bad_one_refused(tmp_path):
    from genomz.foxglove.access import Rights, read_rights

    path = tmp_path / "rights.json"
    rights = Rights(ACL, frozenset({"read"}), ("http://lab.example",), ServicePolicy(("kill",), ("GetSpeed",)))
    path.write_text(rights.document())
    os.chmod(path, 0o600)
    assert read_rights(path) == rights
    path.write_text('{"acl": 5}')
    with pytest.raises(AccessError, match="not a rights document"):
        read_rights(path)
