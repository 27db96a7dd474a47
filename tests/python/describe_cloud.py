"""Describes a LAS/LAZ cloud as laspy (with lazrs) reads it, for the
end-to-end tests: an implementation independent of ours.

usage: describe_cloud.py CLOUD.(las|laz)

Prints one JSON object: version, point_format, points, global_encoding,
the CRS (WKT from laspy's parse of the CRS records, and pyproj's EPSG code
of it when pyproj can identify one), GPS time range, bounds, extra dimensions.
"""

import json
import sys

import laspy
import numpy as np


def main():
    las = laspy.read(sys.argv[1])
    h = las.header
    wkt = None
    epsg = None
    try:
        crs = h.parse_crs()
        if crs is not None:
            wkt = crs.to_wkt()
            epsg = crs.to_epsg()
    except Exception as e:  # a local ENU CRS is not something PROJ knows
        wkt = f"unparsed: {e}"
    t = np.asarray(las.gps_time, dtype=np.float64)
    print(json.dumps({
        "version": f"{h.version.major}.{h.version.minor}",
        "point_format": h.point_format.id,
        "points": int(h.point_count),
        "global_encoding": int(h.global_encoding.value),
        "epsg": epsg,
        "wkt": wkt,
        "gps_time": [float(t.min()), float(t.max())] if len(t) else None,
        "mins": [float(v) for v in h.mins],
        "maxs": [float(v) for v in h.maxs],
        "extra_dimensions": list(h.point_format.extra_dimension_names),
    }))


if __name__ == "__main__":
    main()
