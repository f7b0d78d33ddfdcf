"""``ros2 run heli_control player BAG`` (``heli_bag play BAG``): republish a bag onto its topics.

Each recorded topic gets a publisher of its recorded type with the QoS its
publishers offered (reliability and durability as recorded; history keep-last
with at least ``--qos-depth``), and every message is published as the
serialized bytes of the bag at its original log-time offset divided by
``--rate``. ``/clock`` is one of the recorded topics, so nodes with
``use_sim_time`` follow the recorded simulated time.

Open-loop replay: ``--topics odometry command/actuators`` plays only what a
fresh observer needs; ``--wait-for odometry --wait-for command/actuators``
waits (up to ``--wait-timeout``) until each has a matched subscriber, so
nothing is published into the void. ``--pace disturbance/estimate=odometry`` makes that replay
lossless: the player stays at most ``--pace-window`` odometry messages ahead of the estimates
that came back (one per odometry), so a slow or stalled consumer never has its keep-last
history overwritten, and it waits for the last answer before it exits. ROS arguments after
``--ros-args``
(remapping, e.g. ``-r /odometry:=/heli2/odometry``) go to rclpy.

Exit code: 0 when the bag was played to its end, 130 when SIGINT or SIGTERM stopped it before
(within 50 ms, whatever the pause to the next message), 1 for an unreadable bag, 2 for bad
arguments.
"""

from __future__ import annotations

import argparse
import sys
import time

from heli_control.recording import bag_format, bag_qos, bag_reader, bag_schemas
from heli_msgs_py.runtime import exit_status
from heli_msgs_py.wire import topics


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="player", description="Republish a rosbag2 MCAP bag with its original timing.")
    p.add_argument("bag", help="bag directory (or its .mcap file)")
    p.add_argument("--rate", type=float, default=1.0,
                   help="playback rate factor (2 = twice as fast)")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds of the bag (log time)")
    p.add_argument("--loop", action="store_true",
                   help="play again from the start when done (until Ctrl-C)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="only these topics (absolute, or relative: 'odometry' matches "
                        "'/odometry', '/ns/odometry')")
    p.add_argument("--exclude", nargs="+", default=[], metavar="TOPIC", help="not these topics")
    p.add_argument("--no-clock", action="store_true", help="do not republish the recorded /clock")
    p.add_argument("--wait-for", action="append", default=[], metavar="TOPIC[:N]",
                   help="before playing, wait until TOPIC has N (default 1) matched "
                        "subscriptions (repeatable)")
    p.add_argument("--wait-timeout", type=float, default=30.0, metavar="S",
                   help="give up waiting after S seconds")
    p.add_argument("--pace", metavar="REPLY=TRIGGER",
                   help="lockstep replay: each TRIGGER message (played) is answered by one "
                        "REPLY message (a recorded topic, received): stay at most "
                        "--pace-window TRIGGER messages ahead of the replies, and wait for "
                        "the last reply before exiting")
    p.add_argument("--pace-window", type=int, default=topics.LOCKSTEP_WINDOW, metavar="N",
                   help="unanswered TRIGGER messages allowed (default: the stack's lockstep "
                        "window, half the depth of its lockstep QoS)")
    p.add_argument("--qos-depth", type=int, default=1000,
                   help="minimum history depth of the publishers")
    p.add_argument("--quiet", action="store_true")
    return p


def _matches(selector: str, topic: str) -> bool:
    if selector.startswith("/"):
        return topic == selector
    return topic == "/" + selector or topic.endswith("/" + selector)


class ArgumentError(ValueError):
    """Arguments the bag cannot be played with (a topic it does not have, a malformed
    ``--pace``): exit status 2, as for any bad argument."""


def select_topics(available: list[str], topics: list[str] | None, exclude: list[str],
                  no_clock: bool) -> list[str]:
    """The bag's topics to play: ``topics`` (all if None) but not ``exclude`` (nor /clock)."""
    chosen = [t for t in available if topics is None or any(_matches(s, t) for s in topics)]
    if topics:
        unknown = [s for s in topics if not any(_matches(s, t) for t in available)]
        if unknown:
            raise ArgumentError(f"topic(s) {', '.join(unknown)} not in the bag "
                                  f"(it has {', '.join(available)})")
    chosen = [t for t in chosen if not any(_matches(s, t) for s in exclude)]
    if no_clock:
        chosen = [t for t in chosen if not t.endswith("/clock")]
    return chosen


#: The longest sleep between two checks for a stop request (s).
STOP_CHECK_S = 0.05
#: The exit code of a replay stopped by SIGINT or SIGTERM before the bag's end.
STOPPED_EXIT_CODE = exit_status.INTERRUPTED


class Pacer:
    """``--pace REPLY=TRIGGER``: counts the REPLY messages received (a raw subscription of the
    recorded type) and holds the next TRIGGER message while ``window`` of them are unanswered."""

    def __init__(self, node, info: dict, chosen: list[str], spec: str, window: int,
                 timeout_s: float) -> None:
        reply, sep, trigger = spec.partition("=")
        if not sep or not reply or not trigger:
            raise ArgumentError(f"--pace {spec}: expected REPLY=TRIGGER")
        triggers = [t for t in chosen if _matches(trigger, t)]
        replies = [t for t in info if _matches(reply, t)]
        if len(triggers) != 1:
            raise ArgumentError(f"--pace {spec}: {trigger} is not one played topic "
                                  f"({', '.join(chosen)})")
        if len(replies) != 1 or replies[0] in chosen:
            raise ArgumentError(f"--pace {spec}: {reply} must be one recorded topic that is "
                                  f"not played ({', '.join(sorted(info))})")
        if window < 1:
            raise ArgumentError(f"--pace-window {window}: must be >= 1")
        self.node, self.trigger, self.reply = node, triggers[0], replies[0]
        self.window, self.timeout_s = window, timeout_s
        self.sent = self.answered = 0
        from rclpy.qos import HistoryPolicy
        ti = info[self.reply]
        # As recorded (a transient-local reply reaches us even if its writer matched our reader
        # only after its first answers), but keep-all: replies wait here while we publish.
        qos = bag_qos.qos_from_dict(ti.qos[0] if ti.qos else {})
        qos.history = HistoryPolicy.KEEP_ALL
        self.sub = node.create_subscription(bag_schemas.message_class(ti.msgtype), self.reply,
                                            self._on_reply, qos, raw=True)

    def _on_reply(self, _msg: bytes) -> None:
        self.answered += 1

    def wait(self, unanswered: int, stops) -> None:
        """Receive replies until at most ``unanswered`` TRIGGER messages wait for theirs."""
        import rclpy
        last = (self.answered, time.monotonic())
        while self.sent - self.answered > unanswered and not stops:
            rclpy.spin_once(self.node, timeout_sec=STOP_CHECK_S)
            if self.answered != last[0]:
                last = (self.answered, time.monotonic())
            elif time.monotonic() - last[1] > self.timeout_s:
                raise bag_format.BagError(
                    f"--pace: no reply on {self.reply} for {self.timeout_s:g} s; {self.answered} "
                    f"of {self.sent} {self.trigger} messages answered")

    def before_publish(self, topic: str, stops) -> None:
        if topic == self.trigger:
            self.wait(self.window - 1, stops)
            self.sent += 1


def _sleep(seconds: float, stops) -> None:
    """Sleep ``seconds``, or less if a stop is requested."""
    end = time.monotonic() + seconds
    while not stops and (left := end - time.monotonic()) > 0:
        time.sleep(min(left, STOP_CHECK_S))


def play(args, node, stops) -> int:
    """Play the bag of ``args`` on ``node``: 0 at its end, STOPPED_EXIT_CODE when ``stops``
    asked before."""
    info = bag_reader.topics_of(args.bag)
    chosen = select_topics(sorted(info), args.topics, args.exclude, args.no_clock)
    if not chosen:
        raise ArgumentError("no topic to play")
    pubs = _publishers(node, info, chosen, args.qos_depth)
    waits = _wait_targets(args.wait_for, chosen)
    pacer = (Pacer(node, info, chosen, args.pace, args.pace_window, args.wait_timeout)
             if args.pace else None)
    if not _wait_for_matches(args, pubs, waits, pacer, stops):
        return STOPPED_EXIT_CODE
    if not args.quiet:
        print(f"playing {len(chosen)} topic(s) of {args.bag} at rate {args.rate:g}: "
              f"{', '.join(chosen)}", file=sys.stderr)
    played = _publish_messages(args, chosen, pubs, pacer, stops)
    if played is None:
        return STOPPED_EXIT_CODE
    total, wall0 = played
    if pacer is not None:
        pacer.wait(0, stops)
        if stops:
            return STOPPED_EXIT_CODE
    _wait_for_acks(pubs)
    if not args.quiet:
        print(f"published {total} messages in {time.monotonic() - wall0:.2f} s", file=sys.stderr)
    return 0


def _publishers(node, info: dict, chosen: list[str], qos_depth: int) -> dict:
    """A publisher per played topic: its recorded type, its recorded QoS, at least
    ``qos_depth`` deep."""
    pubs = {}
    for t in chosen:
        ti = info[t]
        qos = bag_qos.qos_from_dict(ti.qos[0] if ti.qos else {}, min_depth=qos_depth)
        pubs[t] = node.create_publisher(bag_schemas.message_class(ti.msgtype), t, qos)
    return pubs


def _wait_targets(wait_for: list[str], chosen: list[str]) -> list[tuple[str, int]]:
    """``--wait-for TOPIC[:N]``: (played topic, subscriptions it needs) pairs."""
    waits = []
    for w in wait_for:
        name, _, n = w.partition(":")
        targets = [t for t in chosen if _matches(name, t)]
        if not targets:
            raise ArgumentError(f"--wait-for {name}: not a played topic ({', '.join(chosen)})")
        waits += [(t, int(n or 1)) for t in targets]
    return waits


def _wait_for_matches(args, pubs: dict, waits: list[tuple[str, int]], pacer: Pacer | None,
                      stops) -> bool:
    """Wait (up to ``--wait-timeout``) for the subscribers of ``waits`` and the pacer's reply
    publisher; False when ``stops`` asked first."""
    deadline = time.monotonic() + args.wait_timeout
    awaited = [f"subscribers on {', '.join(sorted({t for t, _ in waits}))}"] if waits else []
    awaited += [f"a publisher on {pacer.reply}"] if pacer else []
    if awaited and not args.quiet:
        print(f"waiting up to {args.wait_timeout:g} s for {' and '.join(awaited)}",
              file=sys.stderr)

    def unmatched() -> list[str]:
        missing = [f"{t} ({pubs[t].get_subscription_count()}/{n} subscriptions)"
                   for t, n in waits if pubs[t].get_subscription_count() < n]
        if pacer is not None and pacer.sub.get_publisher_count() == 0:
            missing.append(f"{pacer.reply} (no publisher)")
        return missing

    while unmatched():
        if time.monotonic() > deadline:
            raise bag_format.BagError(f"not matched within {args.wait_timeout:g} s: "
                                      f"{', '.join(unmatched())}")
        if stops:
            return False
        _sleep(0.01, stops)
    return True


def _publish_messages(args, chosen: list[str], pubs: dict, pacer: Pacer | None,
                      stops) -> tuple[int, float] | None:
    """Publish the bag's messages at their log-time offsets over ``--rate`` (again while
    ``--loop``): (messages published, monotonic start of the last pass), None when ``stops``
    asked before the end."""
    total = 0
    while True:
        t_bag0 = None
        wall0 = time.monotonic()
        n = 0
        for topic, _, msg in bag_reader.iter_messages(args.bag, chosen):
            if t_bag0 is None:
                t_bag0 = msg.log_time + int(args.start_offset * 1e9)
            if msg.log_time < t_bag0:
                continue
            due = wall0 + (msg.log_time - t_bag0) * 1e-9 / args.rate
            _sleep(due - time.monotonic(), stops)
            if pacer is not None:
                pacer.before_publish(topic, stops)
            if stops:
                return None
            pubs[topic].publish(msg.data)
            n += 1
        total += n
        if not args.loop or n == 0:
            return total, wall0


def _wait_for_acks(pubs: dict) -> None:
    """Let reliable subscribers get the tail before the player goes (up to 5 s a publisher)."""
    from rclpy.duration import Duration
    for p in pubs.values():
        try:
            p.wait_for_all_acked(Duration(seconds=5.0))
        except Exception:
            pass


def main(argv: list[str] | None = None) -> int:
    import rclpy
    argv = list(sys.argv[1:] if argv is None else argv)
    mine, ros = argv, []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        j = argv.index("--", i) if "--" in argv[i:] else len(argv)
        mine, ros = argv[:i] + argv[j + 1:], argv[i:j]
    args = build_parser().parse_args(mine)
    if not args.rate > 0:
        print("player: error: --rate must be > 0", file=sys.stderr)
        return exit_status.BAD_ARGUMENTS
    from heli_msgs_py.runtime.node_runtime import StopSignals, init_rclpy, shutdown
    stops = StopSignals()
    init_rclpy(["player", *ros], stops)
    node = rclpy.create_node("player")
    try:
        code = play(args, node, stops)
        if code == STOPPED_EXIT_CODE and not args.quiet:
            print(f"player: stopped on {stops.describe()} before the end of the bag",
                  file=sys.stderr)
        return code
    except ArgumentError as exc:
        print(f"player: error: {exc}", file=sys.stderr)
        return exit_status.BAD_ARGUMENTS
    except bag_format.BagError as exc:
        print(f"player: error: {exc}", file=sys.stderr)
        return exit_status.FAILED
    finally:
        shutdown(node)
        stops.ignore_from_now()


if __name__ == "__main__":
    raise SystemExit(main())
