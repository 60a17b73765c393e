"""Serve a run live over the Foxglove WebSocket protocol (extra ``nftsm[stream]``).

The stream *is* the MCAP export played back in time: the run is written with
:func:`nftsm.outputs.mcap.export_mcap` to a temporary file, read back, and every message is sent,
byte for byte, on a channel with the same topic, the same ROS 2 type and the same ``ros2msg``
schema text, CDR-encoded, through the ``foxglove-sdk`` WebSocket server. A Foxglove layout
(``docs/foxglove-layout.json``) therefore works for a live stream and for a file alike.

Pacing: the message stamped ``t`` (simulation time, nanoseconds from an epoch of 0, as in the
export) is sent ``t / rate`` seconds of wall time after the start, so ``rate = 1`` is real time
and ``rate = 10`` ten times faster. The WebSocket frame timestamp and ``header.stamp`` are the
simulation time, and the server advertises the ``time`` capability and broadcasts that clock,
so Foxglove's timeline follows the run.

The server binds ``127.0.0.1`` unless told otherwise. ``foxglove`` and ``mcap`` are imported
only inside :func:`stream_result`, so importing this module needs neither.
"""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from nftsm.result import Result

MISSING_EXTRA_MESSAGE = "Foxglove streaming needs the optional extras: pip install 'nftsm[stream]'"

DEFAULT_PORT = 8765
DEFAULT_EVERY = 10
"""Samples kept by default, ``t[::10]``: 100 Hz of a 1 kHz run, plenty for a live view."""

SERVER_NAME = "nftsm"


@dataclass(frozen=True)
class StreamSummary:
    """What :func:`stream_result` sent.

    Attributes
    ----------
    url : str
        ``ws://host:port`` the server listened on.
    messages : Mapping[str, int]
        Messages logged per topic (over all passes when looping).
    passes : int
        Complete passes through the run.
    seconds : float
        Wall time from the first message to the end.
    simulated_seconds : float
        Last timestamp of the run (s).
    stopped : bool
        Whether the stream ended early (``stop`` set, or ``max_seconds`` reached).
    """

    url: str
    messages: Mapping[str, int]
    passes: int
    seconds: float
    simulated_seconds: float
    stopped: bool

    @property
    def total_messages(self) -> int:
        """Messages logged over all topics."""
        return sum(self.messages.values())


@dataclass(frozen=True)
class _Recorded:
    """The export read back: channels (topic, schema name, schema text) and time-ordered messages."""

    channels: tuple[tuple[str, str, bytes], ...]
    messages: tuple[tuple[int, int, bytes], ...]  # (log_time ns, channel index, CDR bytes)


def recorded_messages(result: Result, every: int = DEFAULT_EVERY) -> _Recorded:
    """Export ``result`` as MCAP (temporary file) and read every message back, in log-time order."""
    from mcap.reader import make_reader

    from nftsm.outputs.mcap import export_mcap

    with tempfile.TemporaryDirectory(prefix="nftsm-stream-") as folder:
        path = Path(folder) / "run.mcap"
        export_mcap(result, path, every=every)
        with open(path, "rb") as handle:
            reader = make_reader(handle)
            summary = reader.get_summary()
            order = sorted(summary.channels)  # channel ids in the order they were registered
            index = {channel_id: i for i, channel_id in enumerate(order)}
            channels = tuple(
                (summary.channels[c].topic, summary.schemas[summary.channels[c].schema_id].name,
                 bytes(summary.schemas[summary.channels[c].schema_id].data))
                for c in order
            )
            messages = tuple(
                (message.log_time, index[channel.id], bytes(message.data))
                for _, channel, message in reader.iter_messages(log_time_order=True)
            )
    return _Recorded(channels, messages)


class _Subscriptions:
    """A ``foxglove.websocket.ServerListener`` that counts subscribed channels."""

    def __init__(self) -> None:
        self.subscribed: set[int] = set()
        self.changed = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        self.subscribed.add(channel.id)
        self.changed.set()

    def on_unsubscribe(self, client, channel) -> None:
        self.subscribed.discard(channel.id)
        self.changed.set()


def stream_result(
    result: Result,
    *,
    rate: float = 1.0,
    port: int = DEFAULT_PORT,
    host: str = "127.0.0.1",
    every: int = DEFAULT_EVERY,
    wait_for_client: float | None = 0.0,
    settle: float = 0.2,
    loop: bool = False,
    max_seconds: float | None = None,
    stop: threading.Event | None = None,
    on_ready: Callable[[str], None] | None = None,
    linger: float = 0.5,
) -> StreamSummary:
    """Serve ``result`` over the Foxglove WebSocket protocol, paced at ``rate`` times real time.

    Parameters
    ----------
    result : nftsm.result.Result
        The run.
    rate : float, default 1.0
        Simulated seconds per wall-clock second, > 0.
    port : int, default 8765
        TCP port; 0 picks a free one (``on_ready`` receives the URL).
    host : str, default "127.0.0.1"
        Address to bind.
    every : int, default 10
        Keep samples ``0, every, 2 every, ...`` (as ``nftsm export --every``).
    wait_for_client : float or None, default 0
        Before the first message, wait up to this many seconds for a client to subscribe
        (``None``: wait as long as it takes; 0: do not wait). Once a client has subscribed,
        ``settle`` more seconds let it subscribe to the other channels.
    settle : float, default 0.2
        See ``wait_for_client``.
    loop : bool, default False
        Start again from t = 0 after the end, until stopped.
    max_seconds : float, optional
        Stop after this much wall time.
    stop : threading.Event, optional
        Set it to stop the stream (from another thread).
    on_ready : callable, optional
        Called with ``ws://host:port`` once the server listens.
    linger : float, default 0.5
        Seconds the server stays up after the last message, so that clients receive what is
        still queued for them.

    Returns
    -------
    StreamSummary

    Raises
    ------
    ImportError
        ``foxglove-sdk`` or ``mcap`` missing: ``pip install 'nftsm[stream]'``.
    ValueError
        ``rate`` not > 0, or ``every`` not a positive integer.
    """
    if not (isinstance(rate, int | float) and rate > 0 and rate < float("inf")):
        raise ValueError(f"rate must be a finite number > 0; got {rate!r}")
    try:
        import foxglove
        from foxglove.websocket import Capability
    except ImportError as error:
        raise ImportError(MISSING_EXTRA_MESSAGE) from error
    try:
        recorded = recorded_messages(result, every)
    except ImportError as error:
        raise ImportError(MISSING_EXTRA_MESSAGE) from error

    stop = stop or threading.Event()
    listener = _Subscriptions()
    context = foxglove.Context()
    server = foxglove.start_server(
        name=SERVER_NAME, host=host, port=port, capabilities=[Capability.Time], server_listener=listener,
        supported_encodings=["cdr"], context=context,
    )
    url = f"ws://{host}:{server.port}"
    counts = {topic: 0 for topic, _, _ in recorded.channels}
    passes = 0
    stopped = False
    started = time.perf_counter()
    try:
        channels = [
            foxglove.Channel(topic, schema=foxglove.Schema(name=name, encoding="ros2msg", data=data), message_encoding="cdr",
                             context=context, metadata={"source": "nftsm"})
            for topic, name, data in recorded.channels
        ]
        if on_ready is not None:
            on_ready(url)
        if wait_for_client is None or wait_for_client > 0:
            deadline = None if wait_for_client is None else time.monotonic() + wait_for_client
            while not listener.subscribed and not stop.is_set():
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    break
                listener.changed.wait(0.05 if remaining is None else min(0.05, remaining))
                listener.changed.clear()
            if listener.subscribed:
                stop.wait(settle)
        started = time.perf_counter()
        while not stopped:
            pass_start = time.perf_counter()
            last_time = -1
            for ns, channel, data in recorded.messages:
                if ns != last_time:
                    due = pass_start + ns * 1e-9 / rate
                    now = time.perf_counter()
                    if max_seconds is not None and due - started > max_seconds:
                        stopped = True
                        break
                    if due > now and stop.wait(due - now):
                        stopped = True
                        break
                    if stop.is_set():
                        stopped = True
                        break
                    server.broadcast_time(ns)
                    last_time = ns
                channels[channel].log(data, log_time=ns)
                counts[recorded.channels[channel][0]] += 1
            else:
                passes += 1
                if not loop:
                    break
        finished = time.perf_counter()
        if not stopped and linger > 0:
            time.sleep(linger)
    finally:
        server.stop()
    last = recorded.messages[-1][0] * 1e-9 if recorded.messages else 0.0
    return StreamSummary(url=url, messages=MappingProxyType(counts), passes=passes, seconds=finished - started,
                         simulated_seconds=last, stopped=stopped)


def foxglove_layout() -> dict:
    """The Foxglove layout shipped as ``docs/foxglove-layout.json``, built with ``foxglove.layouts``.

    Plots use the message time, which is the simulation time both live (the WebSocket frame
    timestamp) and in a file (``log_time``). A 3D view of ``map`` (robot odometry as arrows, the reference path as a line, the ``/tf``
    frame ``base_link``) beside three plots on the export's topics: pose errors, speed errors
    and the wheel torques. It names only the topics of :data:`nftsm.outputs.mcap.TOPIC_TYPES`,
    so it works for ``nftsm stream`` and for a file of ``nftsm export --format mcap`` alike.
    """
    import json

    import foxglove.layouts as fl

    from nftsm.outputs import mcap as em

    def plot(title: str, series: list[tuple[str, str]]) -> fl.PlotPanel:
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(paths=[fl.PlotSeries(value=value, label=label, timestamp_method="receiveTime")
                                        for value, label in series]),
        )

    errors = em.TOPIC_TRACKING_ERRORS
    three_d = fl.ThreeDeePanel(
        title="Robot and reference (map)",
        config=fl.ThreeDeeConfig(
            follow_tf=em.FRAME_MAP,
            topics={
                em.TOPIC_ROBOT_ODOM: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#1f77b4ff"),
                em.TOPIC_REFERENCE_ODOM: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#ff7f0eff"),
                em.TOPIC_REFERENCE_PATH: fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.03),
            },
        ),
    )
    layout = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=1, content=three_d),
                fl.SplitItem(
                    proportion=1,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(content=plot("Pose errors (x_e, y_e, theta_e)",
                                                      [(f"{errors}.data[{i}]", name) for i, name in enumerate(em.ERROR_SIGNALS[:3])])),
                            fl.SplitItem(content=plot("Speed errors (e1, e2)",
                                                      [(f"{errors}.data[{i}]", name) for i, name in enumerate(em.ERROR_SIGNALS) if i >= 3])),
                            fl.SplitItem(content=plot("Wheel torques (N m)",
                                                      [(f"{em.TOPIC_WHEEL_TORQUES}.effort[0]", "tau1"),
                                                       (f"{em.TOPIC_WHEEL_TORQUES}.effort[1]", "tau2")])),
                        ],
                    ),
                ),
            ],
        ),
    )
    return json.loads(layout.to_json())
