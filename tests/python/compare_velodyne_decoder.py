"""Compares `lidar-georef decode` with velodyne_decoder 3.1 on one capture.

usage: compare_velodyne_decoder.py CAPTURE.pcap MODEL OURS.las
       compare_velodyne_decoder.py --expect-refusal CAPTURE.pcap MODEL

MODEL is VLP16 or HDL32E (velodyne_decoder's names). OURS.las is our decoding
of the same capture with the built-in calibration and no range limits.

Prints one JSON report (see `report` below) and exits 0; exits 1 with a
message when the peer cannot decode the capture (unless refusal is expected).

Matching: every peer point is paired with our point of the same ring and
intensity that is nearest in space (a k-d tree over x, y, z plus the keys
scaled by 1e4, so no pair can cross keys). The pairing must be one to one,
and the two ranges (|p|, which includes the same per-laser vertical offset
in both decoders) must agree to less than half the 2 mm range unit: the same
raw range. Errors are then split into the angle about the z axis (the rotor
azimuth, which is where the decoders differ) and the rest.
"""

import json
import sys

import laspy
import numpy as np
import velodyne_decoder as vd
from scipy.spatial import cKDTree

KEY_SCALE = 1.0e4  # metres per key step: far beyond any real distance


def peer_points(path, model):
    config = vd.Config(model=getattr(vd.Model, model), min_range=0.0, max_range=1.0e9)
    clouds = [points for _, points in vd.read_pcap(path, config, as_pcl_structs=True)]
    if not clouds:
        return None
    return np.concatenate(clouds)


def percentile(values, q):
    return float(np.percentile(values, q)) if len(values) else float("nan")


def distribution(values):
    return {
        "median": percentile(values, 50),
        "p99": percentile(values, 99),
        "max": float(np.max(values)) if len(values) else float("nan"),
    }


def main():
    args = sys.argv[1:]
    if args and args[0] == "--expect-refusal":
        path, model = args[1], args[2]
        try:
            cloud = peer_points(path, model)
        except Exception as e:  # the peer raises RuntimeError on a product byte it does not expect
            print(json.dumps({"refused": True, "reason": str(e)}))
            return
        print(json.dumps({"refused": False, "points": 0 if cloud is None else len(cloud)}))
        return

    path, model, ours_path = args
    peer = peer_points(path, model)
    if peer is None:
        print(f"FAIL: velodyne_decoder decoded no scan from {path}")
        sys.exit(1)
    las = laspy.read(ours_path)

    px = np.stack([peer["x"], peer["y"], peer["z"]], axis=1).astype(np.float64)
    ox = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    # Our LAS stores coordinates at 1 mm; the exact f32 sensor-frame values
    # are not kept, so rebuild them from range and azimuth is not needed: the
    # 0.5 mm scale error is part of what is reported (and removed below for
    # the angular comparison, which uses our stored f32 azimuth).
    o_ring = np.asarray(las["ring"]).astype(np.int64)
    o_int = (np.asarray(las.intensity) >> 8).astype(np.int64)
    o_az = np.asarray(las["azimuth"]).astype(np.float64)
    o_range = np.asarray(las["range"]).astype(np.float64)
    p_ring = peer["ring"].astype(np.int64)
    p_int = np.rint(peer["intensity"]).astype(np.int64)

    def keyed(xyz, ring, intensity):
        return np.column_stack([xyz, ring * KEY_SCALE, intensity * KEY_SCALE])

    tree = cKDTree(keyed(ox, o_ring, o_int))
    dist, idx = tree.query(keyed(px, p_ring, p_int))
    one_to_one = len(np.unique(idx)) == len(idx)
    same_key = bool(np.all((o_ring[idx] == p_ring) & (o_int[idx] == p_int)))

    d = np.linalg.norm(px - ox[idx], axis=1)
    p_norm = np.linalg.norm(px, axis=1)
    # Range as the peer has it: |p| includes the vertical offset both apply
    # the same way; |p|² = range² + offset², so compare |p| with our |p|
    # rebuilt from our exact range and the offset implied by our own point.
    o_norm = np.linalg.norm(ox[idx], axis=1)
    range_diff = np.abs(p_norm - o_norm)

    # Azimuth (clockwise from +x) of the peer's beam, from its point. For
    # VLP-16 and HDL-32E the beam origin offset is vertical only, so the
    # horizontal direction of the point is the rotor azimuth.
    p_az = np.degrees(np.arctan2(-px[:, 1], px[:, 0])) % 360.0
    p_az_cdeg = p_az * 100.0
    # The peer rounds each firing's azimuth to whole centidegrees.
    peer_off_grid = np.abs(p_az_cdeg - np.rint(p_az_cdeg))
    daz = (o_az[idx] - p_az + 180.0) % 360.0 - 180.0
    horizontal = np.hypot(px[:, 0], px[:, 1])
    # The error the azimuth difference alone explains, and what is left.
    az_part = horizontal * np.radians(np.abs(daz))
    residual = np.sqrt(np.maximum(d**2 - az_part**2, 0.0))

    ranges = o_range[idx]
    report = {
        "capture": path,
        "model": model,
        "peer_points": int(len(px)),
        "our_points": int(len(ox)),
        "one_to_one": bool(one_to_one),
        "same_ring_and_intensity": same_key,
        "range_diff_max_mm": float(np.max(range_diff) * 1e3),
        "distance_mm": {k: v * 1e3 for k, v in distribution(d).items()},
        "azimuth_diff_deg": distribution(np.abs(daz)),
        "peer_azimuth_off_grid_max_cdeg": float(np.max(peer_off_grid)),
        "residual_after_azimuth_mm": {k: v * 1e3 for k, v in distribution(residual).items()},
        "max_range_m": float(np.max(ranges)),
        "worst": [
            {
                "distance_mm": float(d[i] * 1e3),
                "range_m": float(ranges[i]),
                "azimuth_diff_deg": float(daz[i]),
                "ring": int(p_ring[i]),
            }
            for i in np.argsort(d)[-5:][::-1]
        ],
        "within_range_m": {},
    }
    for limit in (20.0, 40.0, 50.0, 60.0, 80.0):
        near = ranges <= limit
        report["within_range_m"][str(int(limit))] = {
            "points": int(np.count_nonzero(near)),
            "max_mm": float(np.max(d[near]) * 1e3) if np.any(near) else 0.0,
        }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
