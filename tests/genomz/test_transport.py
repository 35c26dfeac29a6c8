"""The transport's contract: the key layout, sample framing, bounded excerpts, session settings."""

from __future__ import annotations

import json
import time

import pytest

from genomz.excerpt import EXCERPT_CHARS, excerpt
from genomz.transport import (
    ZenohSettings, alive_key, alive_prefix, clock_key, DEFAULT_NS, default_ns, interface_key,
    pack_sample, port_key, request_key, result_key, trace_key, unpack_sample,
)

ZENOH_ENV = ("GENOMZ_ZENOH_CONNECT", "GENOMZ_ZENOH_USER", "GENOMZ_ZENOH_PASSWORD", "GENOMZ_ZENOH_TLS_ROOT_CA",
             "GENOMZ_ZENOH_CONFIG")


@pytest.fixture
def clean_env(monkeypatch):
    for name in (*ZENOH_ENV, "GENOMZ_NS"):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_the_key_layout():
    assert port_key("ns", "demo", "Mobile") == "ns/demo/port/Mobile"
    assert request_key("ns", "demo", "SetSpeed") == "ns/demo/rq/SetSpeed"
    assert result_key("ns", "demo", 12) == "ns/demo/rq/@result/12"
    assert trace_key("ns", "demo", "SetSpeed") == "ns/demo/trace/SetSpeed"
    assert interface_key("ns", "demo") == "ns/demo/@interface"
    assert alive_key("ns", "demo") == alive_prefix("ns") + "demo" == "ns/@alive/demo"
    assert clock_key("ns") == "ns/@clock"


def test_the_namespace_defaults_to_the_middleware_s_own_unless_set(clean_env):
    assert default_ns() == DEFAULT_NS == "genomz"
    clean_env.setenv("GENOMZ_NS", "lab")
    assert default_ns() == "lab"


def test_a_sample_travels_as_timestamp_seq_value():
    data = pack_sample(1.5, 7, {"position": 0.25})
    assert unpack_sample(data) == (1.5, 7, {"position": 0.25})


@pytest.mark.parametrize("value", ["x" * 10_000, b"\x00" * 10_000, list(range(100_000)),
                                   {str(k): [k] * 50 for k in range(1000)}, "line\nbreak\x1b[2J" * 100])
def test_an_excerpt_is_short_and_printable_whatever_the_value(value):
    text = excerpt(value)
    assert len(text) <= EXCERPT_CHARS and text.isprintable()


def test_an_excerpt_keeps_short_values_whole_and_marks_cut_ones():
    assert excerpt("SetSpeed") == "SetSpeed"
    assert excerpt(b"\x01\xff") == "01ff"
    assert excerpt("y" * 200).endswith("…") and excerpt("y" * 200).startswith("y" * 70)
    assert excerpt("a\tb") == "a?b"


def test_an_excerpt_of_a_huge_value_costs_bounded_work():
    huge = ["z" * 1000] * 200_000
    started = time.monotonic()
    for _ in range(100):
        excerpt(huge)
    assert time.monotonic() - started < 5.0  # a full repr of it, 100 times, would take minutes


def test_default_settings_stay_on_loopback_with_shared_memory_off(clean_env):
    s = ZenohSettings.from_env()
    assert (s.mode, s.listen, s.connect, s.multicast, s.multicast_interface) == \
        ("peer", ["tcp/127.0.0.1:0"], [], True, "lo")
    conf = s.to_config()
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(conf.get_json("scouting/multicast/interface")) == "lo"
    assert json.loads(conf.get_json("transport/shared_memory/enabled")) is False


def test_connect_endpoints_make_a_client_without_scouting(clean_env):
    clean_env.setenv("GENOMZ_ZENOH_CONNECT", " tcp/10.0.0.1:7447, ,tcp/10.0.0.2:7447 ")
    s = ZenohSettings.from_env()
    assert (s.mode, s.listen, s.connect, s.multicast) == \
        ("client", [], ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"], False)
    assert json.loads(s.to_config().get_json("mode")) == "client"


def test_credentials_and_the_tls_ca_go_into_the_configuration(clean_env):
    clean_env.setenv("GENOMZ_ZENOH_USER", 'op"erator')
    clean_env.setenv("GENOMZ_ZENOH_PASSWORD", "s3cret")
    clean_env.setenv("GENOMZ_ZENOH_TLS_ROOT_CA", "/etc/ca.pem")
    conf = ZenohSettings.from_env().to_config()
    assert json.loads(conf.get_json("transport/auth/usrpwd/user")) == 'op"erator'
    assert json.loads(conf.get_json("transport/auth/usrpwd/password")) == "s3cret"
    assert json.loads(conf.get_json("transport/link/tls/root_ca_certificate")) == "/etc/ca.pem"


def test_a_configuration_file_replaces_the_whole_configuration(clean_env, tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:1"] } }')
    clean_env.setenv("GENOMZ_ZENOH_CONFIG", str(path))
    conf = ZenohSettings.from_env().to_config()
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:1"]
