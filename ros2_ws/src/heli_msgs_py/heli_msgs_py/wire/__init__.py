"""heli_msgs_py.wire: what goes on the wire (topic names and QoS, REP 103 frame conversions,
CDR serialisation, message codecs); no state, no node."""
