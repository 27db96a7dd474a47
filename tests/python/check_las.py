"""Checks a LAS/LAZ cloud written by `georef::las_output::CloudWriter` with
laspy (and lazrs for LAZ), an implementation independent of ours.

usage: check_las.py CLOUD.(las|laz) EXPECT.json

EXPECT.json holds {"points": N, "wkt": "...", "gps_time": [...],
"ring": [...], "azimuth": [...], "range": [...], "x": [...], "y": [...],
"z": [...], "by_return": [15 counts], "scale": [...], "offset": [...]}:
the values of every point, in file order, as the test wrote them
(gps_time already adjusted: GPS seconds - 1e9).
Prints "ok: N points" and exits 0 when the file matches; exits 1 with the
reason otherwise.
"""

import json
import sys

import laspy
import numpy as np


def fail(reason):
    print(f"FAIL: {reason}")
    sys.exit(1)


def main():
    path = sys.argv[1]
    with open(sys.argv[2]) as f:
        expect = json.load(f)
    las = laspy.read(path)
    header = las.header
    n = expect["points"]

    if header.version.major != 1 or header.version.minor != 4:
        fail(f"version {header.version}, expected 1.4")
    if header.point_format.id != 6:
        fail(f"point format {header.point_format.id}, expected 6")
    if header.point_count != n or len(las.points) != n:
        fail(f"{header.point_count} points in the header, {len(las.points)} read, expected {n}")

    # Global encoding: bit 0 = adjusted standard GPS time, bit 4 = WKT CRS.
    encoding = header.global_encoding
    if encoding.gps_time_type != laspy.header.GpsTimeType.STANDARD:
        fail(f"GPS time type {encoding.gps_time_type}, expected standard (adjusted)")
    if not encoding.wkt:
        fail("the WKT global-encoding bit is not set")
    raw_encoding = encoding.value
    if raw_encoding & 1 != 1 or raw_encoding & 16 != 16:
        fail(f"global encoding {raw_encoding:#06x}: bits 0 and 4 must be set")

    # The CRS: a LASF_Projection record 2112 holding the WKT.
    wkt_records = [
        v
        for v in list(header.vlrs) + list(las.evlrs or [])
        if v.user_id == "LASF_Projection" and v.record_id == 2112
    ]
    if len(wkt_records) != 1:
        fail(f"{len(wkt_records)} WKT CRS records, expected 1")
    record = wkt_records[0]
    text = getattr(record, "string", None)
    if text is None:
        text = bytes(record.record_data).decode("utf-8")
    if text.rstrip("\0") != expect["wkt"]:
        fail(f"WKT {text[:80]!r}... differs from the one written")

    # Extra dimensions by name and type.
    wanted = {"ring": np.uint16, "azimuth": np.float32, "range": np.float32}
    extra = {d.name: d for d in header.point_format.extra_dimensions}
    for name, dtype in wanted.items():
        if name not in extra:
            fail(f"extra dimension {name!r} missing (have {sorted(extra)})")
        if np.dtype(extra[name].dtype) != np.dtype(dtype):
            fail(f"extra dimension {name!r} is {extra[name].dtype}, expected {np.dtype(dtype)}")
        got = np.asarray(las[name])
        want = np.asarray(expect[name], dtype=dtype)
        if got.dtype != want.dtype or not np.array_equal(got, want):
            bad = int(np.argmax(got != want))
            fail(f"{name}[{bad}] = {got[bad]}, expected {want[bad]}")

    gps = np.asarray(las.gps_time)
    want_gps = np.asarray(expect["gps_time"], dtype=np.float64)
    if not np.array_equal(gps, want_gps):
        bad = int(np.argmax(gps != want_gps))
        fail(f"gps_time[{bad}] = {gps[bad]!r}, expected {want_gps[bad]!r}")

    scale = np.asarray(expect["scale"])
    for axis, name in enumerate("xyz"):
        got = np.asarray(getattr(las, name), dtype=np.float64)
        want = np.asarray(expect[name], dtype=np.float64)
        worst = float(np.max(np.abs(got - want))) if n else 0.0
        if worst > scale[axis] / 2 + 1e-9:
            fail(f"{name} off by up to {worst} m, more than half the scale {scale[axis]}")
        if n and abs(header.mins[axis] - got.min()) > 1e-9:
            fail(f"header min {name} {header.mins[axis]} but the points reach {got.min()}")
        if n and abs(header.maxs[axis] - got.max()) > 1e-9:
            fail(f"header max {name} {header.maxs[axis]} but the points reach {got.max()}")

    counts = [int(c) for c in header.number_of_points_by_return]
    if counts != expect["by_return"]:
        fail(f"points by return {counts}, expected {expect['by_return']}")

    print(f"ok: {n} points")


if __name__ == "__main__":
    main()
