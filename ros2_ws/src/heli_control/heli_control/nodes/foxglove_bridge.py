"""``ros2 run heli_control foxglove_bridge``: the run's topics, live, to Foxglove over WebSocket.

A Foxglove WebSocket server (the ``foxglove-sdk`` package) on ``ws://<address>:<port>``; in
Foxglove: Open connection -> Foxglove WebSocket. It speaks the Foxglove WebSocket protocol under
the subprotocol name ``foxglove.sdk.v1``, the same protocol as ``foxglove.websocket.v1``; a
viewer that asks for the older name only (older Foxglove or Lichtblick versions) is refused.
``scripts/run_sil.sh --foxglove`` starts it with the run.

Channels: the run's topics in the node's namespace from the start, so a viewer that connects
before the run sees it from its first step; with ``topics: all`` also every other topic of the
graph that has a publisher, as it is discovered (every ``discovery_period_s``). Their schemas
are the bags' (:mod:`heli_control.recording.foxglove_channels`), so
docs/foxglove/heli_sil_layout.json works live as it does on a bag.

A topic is subscribed *raw* only while a client subscribes to its channel and it has a
publisher, with the QoS its publishers offer (transient-local where they all are: a viewer
that connects late still gets the latched status messages and a lockstep publisher's last 100
samples). The CDR bytes are forwarded unchanged, with log time = the time the bridge received
them (system clock, ns). The run never waits for the bridge; with no client it only looks at
the graph.

Parameters (read-only): ``port`` (8765; 0: any free port), ``address`` (127.0.0.1: this machine
only; any other address puts every topic on the network, only on request), ``topics`` (all |
stack), ``discovery_period_s`` (0.25). A port in use stops the node at start with one line
(exit code 2); SIGINT or SIGTERM stop it cleanly (exit code 0).
"""

from __future__ import annotations

from collections import deque
import ipaddress
import time

import foxglove
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from heli_control.recording import bag_format, foxglove_channels
from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.runtime.node_runtime import StopSignals, shutdown, start_node, wall_timer
from heli_msgs_py.runtime.taking import take_waiting

#: Name -> (default, description).
PARAMETERS = {
    "port": (8765, "TCP port of the WebSocket server (0: any free port)"),
    "address": ("127.0.0.1", "address the server listens on (127.0.0.1: this machine only)"),
    "topics": ("all", "stack: the run's topics; all: those and every other topic of the graph "
                      "with a publisher"),
    "discovery_period_s": (0.25, "look for new topics and publishers this often (s)"),
}
SERVER_NAME = "heli_sil"
#: How often the clients' subscriptions are served (s): a viewer's data starts this much later.
REQUEST_PERIOD_S = 0.05
#: Pause between batches of messages (s): a few ms of messages per batch, far below the
#: subscriptions' depth.
BATCH_PAUSE_S = 0.002


def declare_bridge_parameters(node) -> dict:
    """Declare :data:`PARAMETERS` on ``node``; their values, checked (ParameterError)."""
    for name, (default, description) in PARAMETERS.items():
        node.declare_parameter(name, default,
                               ParameterDescriptor(read_only=True, description=description))
    value = {name: node.get_parameter(name).value for name in PARAMETERS}
    if not 0 <= value["port"] <= 65535:
        raise ParameterError(f"parameter 'port': {value['port']} is not a TCP port (0-65535)")
    if value["topics"] not in foxglove_channels.TOPIC_SELECTIONS:
        raise ParameterError(f"parameter 'topics': {value['topics']!r} is not one of "
                             f"{', '.join(foxglove_channels.TOPIC_SELECTIONS)}")
    if not value["discovery_period_s"] > 0:
        raise ParameterError("parameter 'discovery_period_s': must be > 0")
    try:
        ipaddress.ip_address(value["address"])
    except ValueError:
        raise ParameterError(f"parameter 'address': {value['address']!r} is not an IP "
                             "address") from None
    return value


def websocket_url(address: str, port: int) -> str:
    """``ws://address:port`` (an IPv6 address in brackets)."""
    host = f"[{address}]" if ipaddress.ip_address(address).version == 6 else address
    return f"ws://{host}:{port}"


class _ClientSubscriptions:
    """The server's listener. It runs on the server's threads, so it only queues what the
    clients ask for; the node's executor serves the queue (every :data:`REQUEST_PERIOD_S`)."""

    def __init__(self, requests: deque) -> None:
        self.requests = requests

    def on_subscribe(self, client, channel) -> None:
        self.requests.append((channel.topic, +1))

    def on_unsubscribe(self, client, channel) -> None:
        self.requests.append((channel.topic, -1))


class FoxgloveBridgeNode(Node):
    """Advertises the run's topics as Foxglove channels and forwards the raw messages of those
    a client subscribes to (see the module)."""

    def __init__(self):
        # Messages are stamped with their receive time, never ROS time: with the run's
        # use_sim_time the node would subscribe /clock (every lockstep step) for nothing.
        super().__init__("foxglove_bridge",
                         parameter_overrides=[Parameter("use_sim_time", value=False)])
        self.options = declare_bridge_parameters(self)
        self.fox = foxglove.Context()
        self.channels: dict[str, foxglove.Channel] = {}
        self.specs: dict[str, foxglove_channels.ChannelSpec] = {}
        self.subs: dict = {}
        #: Clients subscribed, per topic.
        self.viewers: dict[str, int] = {}
        self.refused: set[tuple[str, str]] = set()
        self.forwarded = 0
        self._requests: deque = deque()
        address, port = self.options["address"], int(self.options["port"])
        try:
            self.server = foxglove.start_server(
                name=SERVER_NAME, host=address, port=port, context=self.fox,
                server_listener=_ClientSubscriptions(self._requests))
        except RuntimeError as exc:
            reason = str(exc).removeprefix("FoxgloveError: ")
            raise ParameterError(f"cannot listen on {websocket_url(address, port)}: {reason} "
                                 "(another server on that port? parameter 'port')") from None
        self.url = websocket_url(address, self.server.port)
        if not ipaddress.ip_address(address).is_loopback:
            self.get_logger().warn(f"listening on {address}: every topic is reachable from "
                                   "other machines")
        for topic, msgtype in foxglove_channels.stack_topics(self.resolve_topic_name).items():
            self._advertise(topic, msgtype)
        self._discover()
        wall_timer(self, float(self.options["discovery_period_s"]), self._discover)
        wall_timer(self, REQUEST_PERIOD_S, self._serve_requests)
        self.get_logger().info(f"foxglove_bridge up: Foxglove: {self.url} "
                               f"({len(self.channels)} channels, topics: "
                               f"{self.options['topics']})")

    # -- channels ----------------------------------------------------------
    def _advertise(self, topic: str, msgtype: str) -> None:
        if topic in self.channels or (topic, msgtype) in self.refused:
            return
        try:
            spec = foxglove_channels.channel_spec(topic, msgtype)
        except bag_format.BagError as exc:
            self.refused.add((topic, msgtype))
            self.get_logger().warn(f"not forwarding {topic}: {exc}")
            return
        schema = foxglove.Schema(name=msgtype, encoding=foxglove_channels.SCHEMA_ENCODING,
                                 data=spec.definition.encode())
        self.specs[topic] = spec
        self.channels[topic] = foxglove.Channel(
            topic, schema=schema, message_encoding=foxglove_channels.MESSAGE_ENCODING,
            context=self.fox)

    def _discover(self) -> None:
        """``topics: all``: advertise the graph's new topics that have a publisher. Then
        subscribe the watched topics whose first publisher has appeared."""
        if self.options["topics"] == "all":
            for topic, types in self.get_topic_names_and_types():
                if types and topic not in self.channels and self.count_publishers(topic):
                    self._advertise(topic, types[0])
        self._update_subscriptions()

    # -- subscriptions -----------------------------------------------------
    def _serve_requests(self) -> None:
        """Count the clients of each channel from their subscribe/unsubscribe requests."""
        if not self._requests:
            return
        while self._requests:
            topic, delta = self._requests.popleft()
            if topic in self.specs:
                self.viewers[topic] = max(0, self.viewers.get(topic, 0) + delta)
        self._update_subscriptions()

    def _update_subscriptions(self) -> None:
        """A topic is subscribed while it has a client and a publisher (whose QoS it takes),
        unsubscribed after its last client left."""
        for topic, n in self.viewers.items():
            if n and topic not in self.subs and self.count_publishers(topic):
                self._subscribe(topic)
            elif not n and topic in self.subs:
                self.destroy_subscription(self.subs.pop(topic))
                self.get_logger().info(f"stopped forwarding {topic}: no client")

    def _subscribe(self, topic: str) -> None:
        spec, channel = self.specs[topic], self.channels[topic]
        offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
        qos = foxglove_channels.subscription_qos(offered)
        self.subs[topic] = self.create_subscription(
            spec.msg_class, topic, lambda data, info: self._forward(channel, data, info), qos,
            raw=True)
        self.get_logger().info(f"forwarding {topic} ({qos.reliability.name.lower()}, "
                               f"{qos.durability.name.lower()})")

    def _forward(self, channel: foxglove.Channel, data: bytes, info: dict) -> None:
        channel.log(data, log_time=info.get("received_timestamp") or time.time_ns())
        self.forwarded += 1

    def forward_waiting(self, limit: int = 10000) -> int:
        """Forward the messages waiting in the subscriptions (at most ``limit``), taken straight
        from their queues; how many."""
        n = 0
        for topic, sub in list(self.subs.items()):
            if n >= limit:
                break
            channel = self.channels[topic]
            for data, info in take_waiting(sub):
                self._forward(channel, data, info)
                n += 1
                if n >= limit:
                    break
        return n

    def destroy_node(self):
        """Stop the server (its clients are disconnected), then the node."""
        server, self.server = getattr(self, "server", None), None
        if server is not None:
            server.stop()
            self.get_logger().info(f"foxglove_bridge stopped: {self.forwarded} messages "
                                   "forwarded")
        return super().destroy_node()


def main(args=None) -> int:
    """Run the bridge until SIGINT or SIGTERM; exit code 2 if it cannot start."""
    # A SingleThreadedExecutor: the EventsExecutor of node_runtime.run_node (rclpy 7.1) fails on
    # a raw subscription (SystemError) and does not serve one created while it spins.
    stops = StopSignals()
    node, refused = start_node(FoxgloveBridgeNode, args, stops)
    if node is None:
        stops.ignore_from_now()
        return refused
    try:
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # Messages in batches, the executor only while idle (timers, the first message of a
        # burst): through the executor each message costs about three times the CPU, and a
        # niced bridge watching a lockstep run fell behind and lost messages
        # (docs/performance.md, "The measurements behind the code").
        while rclpy.ok() and not stops:
            if node.forward_waiting():
                executor.spin_once(timeout_sec=0.0)
                time.sleep(BATCH_PAUSE_S)
            else:
                executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        shutdown(node)
        stops.ignore_from_now()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
