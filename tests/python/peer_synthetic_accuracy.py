"""velodyne_decoder 3.1 against exact truth on a synthetic capture.

usage: peer_synthetic_accuracy.py CAPTURE.pcap TRUTH.f64 MODEL CALIBRATION_JSON

The Rust test (tests/end_to_end/peers.rs) encodes CAPTURE.pcap with our
encoders against a scene of random ranges, one echo per firing, and writes
TRUTH.f64: per firing, in firing order, five little-endian f64 (ring, firing
time µs past the hour, x, y, z in the LiDAR frame of DESIGN §3).
CALIBRATION_JSON is [[elevation_rad, vertical_offset_m], ...] by ring.

Every firing has one echo, so the peer's points follow firing order (checked
by ring and time). Prints a JSON report of the peer's 3-D errors, in mm: as
it outputs them ("raw"), and re-expressed in DESIGN §3's vertical-offset
convention ("same_convention": the peer adds the laser's vertical offset
along z only; see compare_velodyne_decoder.py), which leaves the error of
its azimuths alone.
"""

import json
import sys

import numpy as np
import velodyne_decoder as vd


def stats(errors_m):
    e = np.sort(errors_m) * 1e3
    return {
        "median_mm": float(np.percentile(e, 50)),
        "p99_mm": float(np.percentile(e, 99)),
        "max_mm": float(e[-1]),
    }


def main():
    path, truth_path, model, calibration = sys.argv[1:5]
    truth = np.fromfile(truth_path, dtype="<f8").reshape(-1, 5)
    cal = np.asarray(json.loads(calibration), dtype=np.float64)
    config = vd.Config(model=getattr(vd.Model, model), min_range=0.0, max_range=1.0e9)
    clouds = list(vd.read_pcap(path, config, as_pcl_structs=True))
    peer = np.concatenate([p for _, p in clouds])
    peer_t = np.concatenate([s.device + p["time"].astype(np.float64) for s, p in clouds])
    report = {"peer_points": int(len(peer)), "truth_points": int(len(truth))}
    if len(peer) != len(truth):
        print(json.dumps(report))
        return
    ring = truth[:, 0].astype(np.int64)
    dt_us = (np.mod(peer_t, 3600.0) * 1e6) - truth[:, 1]
    report["same_ring_order"] = bool(np.array_equal(ring, peer["ring"].astype(np.int64)))
    report["time_diff_max_us"] = float(np.max(np.abs(dt_us)))

    px = np.stack([peer["x"], peer["y"], peer["z"]], axis=1).astype(np.float64)
    elevation, offset = cal[ring, 0], cal[ring, 1]
    d = np.hypot(px[:, 0], px[:, 1]) / np.cos(elevation)
    a = np.arctan2(-px[:, 1], px[:, 0])
    xy = d * np.cos(elevation) - offset * np.sin(elevation)
    same = np.stack(
        [xy * np.cos(a), -xy * np.sin(a), d * np.sin(elevation) + offset * np.cos(elevation)],
        axis=1,
    )
    report["raw"] = stats(np.linalg.norm(px - truth[:, 2:5], axis=1))
    report["same_convention"] = stats(np.linalg.norm(same - truth[:, 2:5], axis=1))
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
