"""Foxglove live stream (extra ``nftsm[stream]``): a local WebSocket client speaks the Foxglove
WebSocket protocol to the server, subscribes to every channel, decodes every CDR message with the
advertised ROS 2 schema and checks topics, schemas, timestamps, values and pacing against the run."""

from __future__ import annotations

import json
import queue
import struct
import threading
import time

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap_ros2")
ws_client = pytest.importorskip("websockets.sync.client")

from click.testing import CliRunner  # noqa: E402
from mcap.records import Schema  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from nftsm.cli.main import main  # noqa: E402
from nftsm.outputs import mcap as em  # noqa: E402
from nftsm.outputs.stream import stream_result  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"  # the protocol of the Foxglove SDK server (the former foxglove.websocket.v1)
EVERY = 20
RATE = 5.0
DURATION = 2.0  # simulated seconds: 0.4 s of wall time at RATE


@pytest.fixture(scope="module")
def result(run):
    return run("paper-sine", {"simulation.duration": DURATION})


def _serve(result, **options):
    """Start stream_result in a thread; return (url, thread, box with the summary, stop event)."""
    ready: queue.Queue = queue.Queue()
    box: dict = {}
    stop = threading.Event()

    def target():
        box["summary"] = stream_result(result, port=0, on_ready=ready.put, stop=stop, **options)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return ready.get(timeout=30), thread, box, stop


def _listen(url: str, deadline_s: float = 30.0):
    """Connect, subscribe to every advertised channel, collect frames until the server closes."""
    channels, frames, times = {}, [], []
    with ws_client.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10, max_size=None) as socket:
        assert socket.subprotocol == SUBPROTOCOL
        info = json.loads(socket.recv(timeout=10))
        assert info["op"] == "serverInfo" and info["name"] == "nftsm" and "time" in info["capabilities"]
        while len(channels) < len(em.TOPIC_TYPES):
            message = json.loads(socket.recv(timeout=10))
            if message["op"] == "advertise":
                channels.update({c["id"]: c for c in message["channels"]})
        subscriptions = {i: channel_id for i, channel_id in enumerate(sorted(channels))}
        socket.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": c} for i, c in subscriptions.items()]}))
        end = time.monotonic() + deadline_s
        while time.monotonic() < end:
            try:
                frame = socket.recv(timeout=max(0.01, end - time.monotonic()))
            except TimeoutError:
                break
            except Exception:  # the server closed the connection at the end of the run
                break
            if isinstance(frame, bytes):
                if frame[0] == 0x01:
                    subscription, stamp = struct.unpack_from("<IQ", frame, 1)
                    frames.append((subscriptions[subscription], stamp, frame[13:], time.monotonic()))
                elif frame[0] == 0x02:
                    times.append(struct.unpack_from("<Q", frame, 1)[0])
    return channels, frames, times


@pytest.fixture(scope="module")
def streamed(result):
    url, thread, box, _ = _serve(result, rate=RATE, every=EVERY, wait_for_client=20.0, settle=0.3)
    channels, frames, times = _listen(url)
    thread.join(timeout=30)
    return url, channels, frames, times, box["summary"]


def test_advertises_the_export_topics_with_their_ros2_schemas(streamed):
    url, channels, *_ = streamed
    assert url.startswith("ws://127.0.0.1:")
    by_topic = {c["topic"]: c for c in channels.values()}
    assert set(by_topic) == set(em.TOPIC_TYPES)
    for topic, type_name in em.TOPIC_TYPES.items():
        channel = by_topic[topic]
        assert channel["encoding"] == "cdr"
        assert channel["schemaName"] == type_name
        assert channel["schemaEncoding"] == "ros2msg"
        assert channel["schema"] == em.SCHEMAS[type_name]


def test_every_message_decodes_to_the_run_with_simulation_timestamps(streamed, result):
    _, channels, frames, _, summary = streamed
    factory = DecoderFactory()
    decoders = {
        cid: factory.decoder_for("cdr", Schema(id=cid, name=c["schemaName"], encoding="ros2msg", data=c["schema"].encode()))
        for cid, c in channels.items()
    }
    by_topic: dict[str, list] = {topic: [] for topic in em.TOPIC_TYPES}
    for cid, stamp, payload, _ in frames:
        by_topic[channels[cid]["topic"]].append((stamp, decoders[cid](payload)))
    idx = np.arange(0, result.t.size, EVERY)
    expected_ns = np.rint(result.t[idx] * 1e9).astype(np.int64)
    assert summary.passes == 1 and not summary.stopped
    assert dict(summary.messages) == {topic: len(by_topic[topic]) for topic in em.TOPIC_TYPES}
    assert len(by_topic[em.TOPIC_REFERENCE_PATH]) == 1
    for topic in set(em.TOPIC_TYPES) - {em.TOPIC_REFERENCE_PATH}:
        stamps = np.array([s for s, _ in by_topic[topic]])
        np.testing.assert_array_equal(stamps, expected_ns, err_msg=topic)
    odom = by_topic[em.TOPIC_ROBOT_ODOM]
    for stamp, message in odom:
        assert message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec == stamp
    np.testing.assert_allclose([m.pose.pose.position.x for _, m in odom], result["x"][idx], rtol=0, atol=1e-12)
    np.testing.assert_allclose([m.pose.pose.position.y for _, m in odom], result["y"][idx], rtol=0, atol=1e-12)
    np.testing.assert_allclose([m.twist.twist.linear.x for _, m in odom], result["v"][idx], rtol=0, atol=1e-12)
    torques = np.array([m.effort for _, m in by_topic[em.TOPIC_WHEEL_TORQUES]])
    np.testing.assert_allclose(torques, np.column_stack([result["tau1"][idx], result["tau2"][idx]]), rtol=0, atol=1e-12)
    errors = np.array([m.data for _, m in by_topic[em.TOPIC_TRACKING_ERRORS]])
    np.testing.assert_allclose(errors, np.column_stack([result[s][idx] for s in em.ERROR_SIGNALS]), rtol=0, atol=1e-12)
    path = by_topic[em.TOPIC_REFERENCE_PATH][0][1]
    ends = [path.poses[0].pose.position.x, path.poses[-1].pose.position.x]
    assert len(path.poses) == min(result.t.size, em.MAX_PATH_POSES)
    np.testing.assert_allclose(ends, result["x_r"][[0, -1]], rtol=0, atol=1e-12)


def test_paced_at_rate_times_real_time_with_the_clock_broadcast(streamed, result):
    _, _, frames, times, _ = streamed
    arrivals = np.array([a for *_, a in frames])
    span = arrivals[-1] - arrivals[0]
    expected = (result.t[::EVERY][-1]) / RATE
    assert 0.85 * expected <= span <= expected + 1.5, (span, expected)
    assert times and times == sorted(times) and times[-1] == round(result.t[::EVERY][-1] * 1e9)


def test_stop_event_ends_a_looping_stream_and_bad_rate_is_refused(result):
    url, thread, box, stop = _serve(result, rate=1.0, every=EVERY, wait_for_client=0.0, loop=True)
    time.sleep(0.3)
    stop.set()
    thread.join(timeout=10)
    assert not thread.is_alive() and box["summary"].stopped and box["summary"].passes == 0
    with pytest.raises(ValueError, match="rate must be"):
        stream_result(result, rate=0.0)


def test_cli_stream_runs_a_scenario_file(tmp_path, result):
    scenario = tmp_path / "short.toml"
    scenario.write_text(result.scenario.to_toml())
    out = CliRunner().invoke(main, ["stream", str(scenario), "--rate", "40", "--port", "0", "--no-wait", "--every", "50"])
    assert out.exit_code == 0, out.output
    assert "serving ws://127.0.0.1:" in out.output
    samples = len(range(0, result.t.size, 50))
    assert f"sent {6 * samples + 1} messages" in out.output
    bad = CliRunner().invoke(main, ["stream", str(scenario), "--rate", "-1"])
    assert bad.exit_code != 0 and "--rate must be" in bad.output


def test_shipped_foxglove_layout_is_the_built_one_and_names_only_export_topics():
    import re
    from pathlib import Path

    from nftsm.outputs.stream import foxglove_layout

    shipped = json.loads((Path(__file__).parents[1] / "docs" / "foxglove-layout.json").read_text())
    assert shipped == foxglove_layout()
    text = json.dumps(shipped)
    named = set(re.findall(r'"(/[a-z_/]+)(?:[."\[])', text))
    assert named and named <= set(em.TOPIC_TYPES), named - set(em.TOPIC_TYPES)
    assert {em.TOPIC_ROBOT_ODOM, em.TOPIC_REFERENCE_PATH, em.TOPIC_WHEEL_TORQUES, em.TOPIC_TRACKING_ERRORS} <= named
