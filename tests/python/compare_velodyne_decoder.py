"""Compares `lidar-georef decode` with velodyne_decoder 3.1 on one capture.

usage: compare_velodyne_decoder.py CAPTURE MODEL OURS.las CALIBRATION_JSON
       compare_velodyne_decoder.py --expect-refusal CAPTURE MODEL

MODEL is velodyne_decoder's name (VLP16, HDL32E). OURS.las is our decoding of
the same capture with the built-in calibration and no range limits.
CALIBRATION_JSON is our built-in calibration indexed by ring:
[[elevation_rad, vertical_offset_m], ...].

Prints one JSON report and exits 0; exits 1 with a message when the peer
cannot decode the capture (the Rust test asserts on the report).

What the report separates (checked on the real captures):
- Identity. Both decoders emit the points in the same order (packet, block,
  channel, returns), so point i of one is point i of the other; the report
  says whether ring, intensity, firing time and the raw range (2 mm units)
  agree for every i.
- Convention. velodyne_decoder 3.1 adds each laser's vertical offset along z
  only (x, y = d·cos ω·(cos α, −sin α), z = d·sin ω + offset), while we follow
  DESIGN §3 (the ROS driver's and VeloView's formula: the offset is
  perpendicular to the beam, xy = d·cos ω − offset·sin ω, z = d·sin ω +
  offset·cos ω). That moves every point of a laser by the same vector of
  length offset·2·sin(|ω|/2): 2.9 mm for the VLP-16's ±15° lasers, 9.1 mm for
  the HDL-32E's −30.67° laser, whatever the range. The report measures it,
  then re-expresses the peer's points in DESIGN §3's convention (from the
  peer's own range, azimuth and the laser's offset) for the remaining
  comparison.
- Azimuth. The peer rounds each firing's azimuth to whole 0.01° (checked:
  `peer_azimuth_off_grid_max_cdeg`), takes the block azimuths as read and the
  rate from the first to the last block of the packet; we fit the rotor's
  turn over 5 packets without rounding. What is left after the convention is
  this angle times the horizontal range, plus the LAS file's 1 mm grid
  (at most 0.87 mm) and f32 noise.
"""

import json
import sys

import laspy
import numpy as np
import velodyne_decoder as vd

RANGE_UNIT_M = 0.002  # both models here
# Time between block azimuths: two firing sequences of 55.296 µs (VLP-16),
# one of 46.08 µs (HDL-32E).
BLOCK_PERIOD_US = {"VLP16": 110.592, "HDL32E": 46.08}


def peer_clouds(path, model):
    config = vd.Config(model=getattr(vd.Model, model), min_range=0.0, max_range=1.0e9)
    return list(vd.read_pcap(path, config, as_pcl_structs=True))


def dist(values, scale=1.0):
    if len(values) == 0:
        return {"median": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0}
    return {
        "median": float(np.percentile(values, 50) * scale),
        "p99": float(np.percentile(values, 99) * scale),
        "p999": float(np.percentile(values, 99.9) * scale),
        "max": float(np.max(values) * scale),
    }


def packet_jitter(path, block_period_us):
    """Per data packet: its timestamp (µs past the hour) and the largest
    deviation of its block azimuths from the rotor's smooth turn, degrees:
    the least-squares line, against time, through the block azimuths of the
    packet and its two neighbours on each side (the span our decoder fits)."""
    stamps, blocks = [], []
    for _, data in vd.util.iter_pcap(path):
        if len(data) != vd.PACKET_SIZE:
            continue
        data = bytes(data)
        az = np.array([int.from_bytes(data[b * 100 + 2 : b * 100 + 4], "little") for b in range(12)])
        dual = data[1204] == 0x39  # dual: block pairs share an azimuth
        stamps.append(int.from_bytes(data[1200:1204], "little"))
        blocks.append(az[::2] if dual else az)
    stamps = np.asarray(stamps, dtype=np.float64)
    jitter = np.zeros(len(stamps))
    for j in range(len(stamps)):
        lo, hi = max(0, j - 2), min(len(stamps), j + 3)
        t = np.concatenate(
            [stamps[q] + block_period_us * np.arange(len(blocks[q])) for q in range(lo, hi)]
        )
        az = np.concatenate([blocks[q] for q in range(lo, hi)]).astype(np.float64)
        az = az[0] + np.concatenate([[0.0], np.cumsum((np.diff(az) + 36000) % 36000)])
        steps = np.diff(az)
        if np.any(steps > 5 * np.median(steps) + 100):  # a gap: judge the packet alone
            t = stamps[j] + block_period_us * np.arange(len(blocks[j]))
            az = blocks[j].astype(np.float64)
            az = az[0] + np.concatenate([[0.0], np.cumsum((np.diff(az) + 36000) % 36000)])
        line = np.polyval(np.polyfit(t - stamps[j], az, 1), t - stamps[j])
        own = (t >= stamps[j]) & (t < stamps[j] + block_period_us * len(blocks[j]))
        jitter[j] = np.max(np.abs(az - line)[own]) / 100.0
    return stamps, jitter


def expect_refusal(path, model):
    try:
        clouds = peer_clouds(path, model)
    except Exception as e:  # the peer raises on a product byte it does not expect
        print(json.dumps({"refused": True, "reason": str(e)}))
        return
    print(json.dumps({"refused": False, "points": int(sum(len(p) for _, p in clouds))}))


def compare(path, model, ours_path, calibration):
    clouds = peer_clouds(path, model)
    if not clouds:
        print(f"FAIL: velodyne_decoder decoded no scan from {path}")
        sys.exit(1)
    peer = np.concatenate([p for _, p in clouds])
    # Peer firing time: its scan's device stamp plus the point's offset (f32).
    peer_t = np.concatenate([s.device + p["time"].astype(np.float64) for s, p in clouds])
    las = laspy.read(ours_path)
    n_peer, n_ours = len(peer), len(las.points)
    report = {"capture": path, "model": model, "peer_points": n_peer, "our_points": n_ours}
    if n_peer != n_ours:
        print(json.dumps(report, indent=1))
        return

    px = np.stack([peer["x"], peer["y"], peer["z"]], axis=1).astype(np.float64)
    ox = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    ring = np.asarray(las["ring"]).astype(np.int64)
    o_az = np.asarray(las["azimuth"]).astype(np.float64)
    o_range = np.asarray(las["range"]).astype(np.float64)
    cal = np.asarray(calibration, dtype=np.float64)
    elevation, offset = cal[ring, 0], cal[ring, 1]

    # Identity, point by point.
    same_ring = np.array_equal(ring, peer["ring"].astype(np.int64))
    same_intensity = np.array_equal(
        np.asarray(las.intensity).astype(np.int64) >> 8, np.rint(peer["intensity"]).astype(np.int64)
    )
    # Our GPS (or past-the-hour) time and the peer's UNIX time differ by a
    # whole number of seconds (epoch, leap seconds, hour); the rest is the
    # firing time difference.
    dt = np.asarray(las.gps_time) - peer_t
    dt -= np.round(np.median(dt))
    h_peer = np.hypot(px[:, 0], px[:, 1])
    d_peer = h_peer / np.cos(elevation)  # the peer's xy = d·cos ω
    raw_peer = np.rint(d_peer / RANGE_UNIT_M).astype(np.int64)
    raw_ours = np.rint(o_range / RANGE_UNIT_M).astype(np.int64)

    # Convention: the peer's z offset is the laser's vertical offset.
    peer_z_offset = px[:, 2] - d_peer * np.sin(elevation)
    # Peer azimuth, clockwise from +x, degrees.
    p_az = np.degrees(np.arctan2(-px[:, 1], px[:, 0])) % 360.0
    off_grid = np.abs(p_az * 100.0 - np.rint(p_az * 100.0))
    a = np.radians(p_az)
    xy = d_peer * np.cos(elevation) - offset * np.sin(elevation)
    peer_in_ours = np.stack(
        [xy * np.cos(a), -xy * np.sin(a), d_peer * np.sin(elevation) + offset * np.cos(elevation)],
        axis=1,
    )
    convention_shift = np.linalg.norm(peer_in_ours - px, axis=1)

    raw_error = np.linalg.norm(ox - px, axis=1)
    error = np.linalg.norm(ox - peer_in_ours, axis=1)
    daz = np.abs((o_az - p_az + 180.0) % 360.0 - 180.0)
    horizontal = np.maximum(o_range * np.cos(elevation), 1e-9)
    # What the azimuth difference explains; the rest is the 1 mm LAS grid.
    beyond_azimuth = np.maximum(error - horizontal * np.radians(daz), 0.0)

    # The sensor's own block azimuths jitter (the HDL-32E's by up to 0.04°
    # within a packet: steps of 0.22° then 0.16° on a rotor turning 0.195°
    # per block). The peer takes them as read, we fit the rotor's smooth turn;
    # per packet, the largest deviation of a block azimuth from a straight
    # line through it and its neighbours (`packet_jitter`) measures that.
    stamps, jitter = packet_jitter(path, BLOCK_PERIOD_US[model])
    past_hour_us = np.mod(peer_t, 3600.0) * 1e6
    packet = np.clip(np.searchsorted(stamps, past_hour_us + 0.5, side="right") - 1, 0, len(stamps) - 1)
    # Allowed: the peer's rounding to 0.01° (0.005°), the jitter of the
    # firing's packet, and 0.004° for the rotation rates (first-to-last block
    # of one packet against our fit over 5 packets).
    azimuth_allowance = 0.005 + jitter[packet] + 0.004
    report.update(
        {
            "azimuth_diff_over_allowance": int(np.count_nonzero(daz > azimuth_allowance)),
            "azimuth_excess_max_deg": float(np.max(daz - azimuth_allowance)),
            "worst_jitter_deg": float(np.max(jitter)),
            "same_order_ring": bool(same_ring),
            "same_order_intensity": bool(same_intensity),
            "time_diff_max_us": float(np.max(np.abs(dt)) * 1e6),
            "raw_range_mismatches": int(np.count_nonzero(raw_peer != raw_ours)),
            "peer_z_offset_minus_vertical_offset_max_mm": float(
                np.max(np.abs(peer_z_offset - offset)) * 1e3
            ),
            "peer_azimuth_off_grid_max_cdeg": float(np.max(off_grid)),
            "convention_shift_mm": dist(convention_shift, 1e3),
            "raw_distance_mm": dist(raw_error, 1e3),
            "distance_mm": dist(error, 1e3),
            "azimuth_diff_deg": dist(daz),
            "points_azimuth_diff_over_0_011_deg": int(np.count_nonzero(daz > 0.011)),
            "beyond_azimuth_max_mm": float(np.max(beyond_azimuth) * 1e3),
            "max_range_m": float(np.max(o_range)),
            "worst": [
                {
                    "distance_mm": float(error[i] * 1e3),
                    "range_m": float(o_range[i]),
                    "azimuth_diff_deg": float(daz[i]),
                    "ring": int(ring[i]),
                    "index": int(i),
                }
                for i in np.argsort(error)[-3:][::-1]
            ],
            "worst_azimuth": [
                {"azimuth_diff_deg": float(daz[i]), "range_m": float(o_range[i]), "index": int(i)}
                for i in np.argsort(daz)[-3:][::-1]
            ],
            "max_distance_within_m": {
                str(limit): float(np.max(error[o_range <= limit], initial=0.0) * 1e3)
                for limit in (10, 15, 20, 30, 40, 50, 60, 80, 100, 150)
            },
        }
    )
    print(json.dumps(report, indent=1))


def main():
    args = sys.argv[1:]
    if args and args[0] == "--expect-refusal" and len(args) == 3:
        expect_refusal(args[1], args[2])
    elif len(args) == 4:
        compare(args[0], args[1], args[2], json.loads(args[3]))
    else:
        print(__doc__)
        sys.exit(2)


if __name__ == "__main__":
    main()
