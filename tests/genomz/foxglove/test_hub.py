"""The hub's bounds (genomz.foxglove.hub): a client that does not read costs a bounded queue."""

import json

from foxglove.messages import Log

from genomz.foxglove.hub import BACKLOG, MAX_CONTROL, Hub, Peer


def test_a_client_that_does_not_read_keeps_at_most_the_backlog_its_oldest_data_dropped():
    watched = []
    hub = Hub(lambda channel, client, up: watched.append((channel, client, up)))
    channel = hub.json_channel("/demo/Mobile", {"title": "demo/Mobile", "type": "object"})
    peer = Peer(1, lambda: None)
    hub.join(peer, '{"op": "serverInfo"}', reads=True)
    hub.subscribe(peer, [(7, channel.id())])
    assert channel.has_sinks() and watched == [(channel.id(), 1, True)]
    for i in range(3 * BACKLOG):
        channel.log({"i": i}, log_time=i)
    frames = hub.take(peer)
    assert len(frames) == BACKLOG and peer.dropped == 3 * BACKLOG - BACKLOG + 2  # serverInfo, advertise kept
    assert json.loads(frames[0])["op"] == "serverInfo" and json.loads(frames[1])["op"] == "advertise"
    assert json.loads(frames[-1][13:]) == {"i": 3 * BACKLOG - 1}
    hub.leave(peer)
    assert not channel.has_sinks() and watched[-1] == (channel.id(), 1, False)


def test_a_client_whose_control_frames_pile_up_is_dropped():
    hub = Hub(lambda *_: None)
    woken = []
    peer = Peer(1, lambda: woken.append(1))
    hub.join(peer, "{}", reads=True)
    for i in range(MAX_CONTROL + 1):
        hub.typed_channel(f"/log{i}", Log)
    assert peer.gone and woken


def test_a_client_without_read_gets_no_channel():
    hub = Hub(lambda *_: None)
    hub.json_channel("/a", {"title": "a"})
    peer = Peer(1, lambda: None)
    hub.join(peer, '{"op": "serverInfo"}', reads=False)
    hub.json_channel("/b", {"title": "b"})
    hub.broadcast_time(5)
    assert hub.take(peer) == ['{"op": "serverInfo"}']
