"""Checks an MCAP session written by `sensors::mcap::SessionWriter` with the
official `mcap` Python reader (DESIGN §6).

usage: check_mcap.py FILE.mcap EXPECT_JSON [RIG_TEXT]

EXPECT_JSON maps topic -> [message count, payload bytes, sum of payload bytes].
Prints "ok" and exits 0 when the file matches; exits 1 with the reason otherwise.
"""

import json
import sys

from mcap.reader import make_reader

DESIGN = {
    "/lidar/velodyne/data": ("velodyne-udp", "velodyne.DataPacket"),
    "/lidar/velodyne/position": ("velodyne-udp", "velodyne.PositionPacket"),
    "/lidar/ibeo": ("ibeo", "ibeo.Message"),
    "/imu/mip": ("mip", "mip.Packet"),
    "/gnss/sbp": ("sbp", "sbp.Frame"),
    "/gnss/novatel": ("novatel", "novatel.Message"),
    "/gnss/nmea": ("nmea", "nmea.Sentence"),
}


def fail(reason):
    print(f"FAIL: {reason}")
    sys.exit(1)


def main():
    path, expect = sys.argv[1], json.loads(sys.argv[2])
    rig = sys.argv[3] if len(sys.argv) > 3 else None
    seen = {}
    last_time = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            enc, schema_name = DESIGN.get(channel.topic, (None, None))
            if enc is None:
                fail(f"topic {channel.topic} is not a DESIGN §6 topic")
            if channel.message_encoding != enc:
                fail(f"{channel.topic}: message encoding {channel.message_encoding!r}")
            if schema is None or schema.name != schema_name or schema.encoding != "":
                fail(f"{channel.topic}: schema {schema!r}")
            if message.log_time != message.publish_time:
                fail(f"{channel.topic}: log_time != publish_time")
            if message.log_time < last_time.get(channel.topic, 0):
                fail(f"{channel.topic}: log times go back")
            last_time[channel.topic] = message.log_time
            n, b, s = seen.get(channel.topic, (0, 0, 0))
            seen[channel.topic] = (n + 1, b + len(message.data), s + sum(message.data))
        stats = summary.statistics
        if stats.message_count != sum(v[0] for v in expect.values()):
            fail(f"statistics message count {stats.message_count}")
        if rig is not None:
            attachments = list(reader.iter_attachments())
            if [(a.name, a.media_type, a.data.decode()) for a in attachments] != [
                ("rig.toml", "application/toml", rig)
            ]:
                fail(f"attachments {attachments!r}")
            metadata = list(reader.iter_metadata())
            if [(m.name, m.metadata) for m in metadata] != [("lidar-georef", {"rig": rig})]:
                fail(f"metadata {metadata!r}")
    expected = {k: tuple(v) for k, v in expect.items()}
    if seen != expected:
        fail(f"per-topic counts differ: read {seen}, expected {expected}")
    print(f"ok: {sum(v[0] for v in seen.values())} messages on {len(seen)} topics")


if __name__ == "__main__":
    main()
