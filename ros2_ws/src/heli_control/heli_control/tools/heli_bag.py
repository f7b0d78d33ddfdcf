"""``heli_bag``: inspect, repair, play and analyse rosbag2 MCAP bags."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from heli_control.recording.bag_format import BagError, mcap_path_of
from heli_control.recording.bag_qos import parse_qos_yaml
from heli_control.recording.bag_reader import read_summary
from heli_control.recording.bag_repair import repair


def _cmd_info(args) -> int:
    mcap = mcap_path_of(args.bag)
    summary = read_summary(mcap)
    st = summary.statistics
    print(f"bag:       {Path(args.bag).absolute()}")
    print(f"file:      {mcap.name} ({mcap.stat().st_size / 1e6:.2f} MB)")
    dur = (st.message_end_time - st.message_start_time) * 1e-9 if st.message_count else 0.0
    print(f"messages:  {st.message_count} in {st.chunk_count} chunks over {dur:.3f} s")
    comp = sorted({c.compression or 'none' for c in summary.chunk_indexes})
    print(f"chunks:    compression {', '.join(comp) or 'n/a'}; "
          f"uncompressed {sum(c.uncompressed_size for c in summary.chunk_indexes) / 1e6:.2f} MB, "
          f"compressed {sum(c.compressed_size for c in summary.chunk_indexes) / 1e6:.2f} MB")
    for cid, ch in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
        schema = summary.schemas.get(ch.schema_id)
        q = parse_qos_yaml(ch.metadata.get("offered_qos_profiles", ""))
        qs = "; ".join(f"{p['reliability']}/{p['durability']}" for p in q) or "no QoS"
        print(f"  {ch.topic:34s} {schema.name if schema else '?':42s} "
              f"{st.channel_message_counts.get(cid, 0):8d}  {qs}")
    return 0


def _cmd_repair(args) -> int:
    rep = repair(args.bag, backup=not args.no_backup)
    print(rep.text())
    for t, n in sorted(rep.per_topic.items()):
        print(f"  {t:34s} {n:8d}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="heli_bag",
                                description="Inspect, repair, play and analyse rosbag2 MCAP bags.")
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("info", help="topics, types, counts, QoS and chunking of a bag")
    s.add_argument("bag")
    s.set_defaults(func=_cmd_info)
    s = sub.add_parser(
        "repair", aliases=["reindex"],
        help="rebuild an interrupted (e.g. SIGKILLed) recording into a complete bag")
    s.add_argument("bag", help="bag directory (or its .mcap file)")
    s.add_argument("--no-backup", action="store_true",
                   help="do not keep the damaged file as *.mcap.broken")
    s.set_defaults(func=_cmd_repair)
    sub.add_parser("play", help="republish a bag (see 'heli_bag play --help')", add_help=False)
    sub.add_parser("analyze", help="metrics, figures and report (see 'heli_bag analyze --help')",
                   add_help=False)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "play":
        from heli_control.nodes.player import main as play_main
        return play_main(argv[1:])
    if argv and argv[0] == "analyze":
        from heli_control.tools.heli_analyze import main as analyze_main
        return analyze_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BagError as exc:
        print(f"heli_bag: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
