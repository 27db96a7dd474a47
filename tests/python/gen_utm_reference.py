#!/usr/bin/env python3
"""UTM reference values from PROJ (through pyproj), for georef's geodesy tests.

Default mode writes tests/fixtures/utm_pyproj_reference.csv: a deterministic
table (fixed seed) covering every zone in both hemispheres, the equator, points
a hair inside each zone edge, the 84N / 80S limits of UTM, points beyond them
in an explicit zone, and the 32V (Norway) and 31X-37X (Svalbard) exceptions.

    .venv/bin/python tests/python/gen_utm_reference.py

Columns: lat_deg, lon_deg, zone, hemisphere (N|S), easting_m, northing_m,
convergence_deg, scale, auto_zone. convergence_deg is PROJ's meridian
convergence (bearing of grid north clockwise from true north, positive east of
the central meridian in the north), scale its point scale factor.
auto_zone = 1 means `zone` is the zone that contains the point by the UTM rule
with the Norway/Svalbard exceptions (the Rust test checks its zone choice
there); 0 means the zone was chosen explicitly (neighbour zone, beyond 84N/80S,
equator in the southern zone).

`--stdin` mode (used by the live cross-check test when LIDAR_GEOREF_PYTHON is
set): reads lines `lat lon zone N|S`, writes `easting northing convergence
scale` per line.
"""

import argparse
import math
import random
import sys
from pathlib import Path

import pyproj

_PROJ = {}


def proj_for(zone, hemisphere):
    key = (zone, hemisphere)
    if key not in _PROJ:
        _PROJ[key] = pyproj.Proj(
            proj="utm", zone=zone, south=(hemisphere == "S"), ellps="WGS84"
        )
    return _PROJ[key]


def project(lat, lon, zone, hemisphere):
    p = proj_for(zone, hemisphere)
    e, n = p(lon, lat)
    f = p.get_factors(lon, lat)
    # Conformal: meridional and parallel scales agree to ~1e-10 (numerical
    # differentiation); their mean is the point scale factor.
    k = 0.5 * (f.meridional_scale + f.parallel_scale)
    return e, n, f.meridian_convergence, k


def zone_containing(lat, lon):
    """UTM zone with the Norway and Svalbard exceptions (independent code)."""
    lon = (lon + 180.0) % 360.0 - 180.0
    z = int(math.floor((lon + 180.0) / 6.0)) + 1
    z = min(max(z, 1), 60)
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        z = 32
    if 72.0 <= lat <= 84.0 and 0.0 <= lon < 42.0:
        if lon < 9.0:
            z = 31
        elif lon < 21.0:
            z = 33
        elif lon < 33.0:
            z = 35
        else:
            z = 37
    return z, ("N" if lat >= 0.0 else "S")


def central_meridian(zone):
    return 6.0 * zone - 183.0


def reference_points():
    rng = random.Random(20240611)
    pts = []  # (lat, lon, zone, hemisphere, auto)

    def auto(lat, lon):
        z, h = zone_containing(lat, lon)
        pts.append((lat, lon, z, h, 1))

    def explicit(lat, lon, z, h):
        pts.append((lat, lon, z, h, 0))

    for z in range(1, 61):
        cm = central_meridian(z)
        west, east = cm - 3.0, cm + 3.0
        # Equator, in both hemispheres' false northings.
        lon = cm + rng.uniform(-3.0, 3.0)
        auto(0.0, lon)
        explicit(0.0, lon, z, "S")
        for h, (lo, hi) in (("N", (0.0, 84.0)), ("S", (-80.0, 0.0))):
            for _ in range(2):
                auto(rng.uniform(lo, hi), cm + rng.uniform(-3.0, 3.0))
            # A hair inside each zone edge (1e-9 deg is ~0.1 mm).
            auto(rng.uniform(lo, hi), west + 1e-9)
            auto(rng.uniform(lo, hi), east - 1e-9)
            # The central meridian itself.
            auto(rng.uniform(lo, hi), cm)
        # Limits of UTM and beyond.
        auto(84.0, cm + rng.uniform(-3.0, 3.0))
        auto(-80.0, cm + rng.uniform(-3.0, 3.0))
        if z % 5 == 0:
            explicit(-84.0, cm + rng.uniform(-3.0, 3.0), z, "S")
            explicit(86.5, cm + rng.uniform(-3.0, 3.0), z, "N")
            # Projected into the neighbouring zone (3-6 deg off its meridian).
            lat = rng.uniform(-60.0, 60.0)
            lon = cm + rng.uniform(2.0, 3.0)
            explicit(lat, lon, z % 60 + 1, "N" if lat >= 0 else "S")

    # Norway, zone 32V widened west to 3E.
    for lat, lon in [
        (56.0, 3.0), (60.0, 3.5), (63.999999, 3.0), (60.0, 11.999999),
        (60.0, 2.999999), (55.999999, 5.0), (64.0, 5.0), (60.0, 12.0),
        (58.97, 5.73), (60.39, 5.32),
    ]:
        auto(lat, lon)
    # Svalbard, zones 31X, 33X, 35X, 37X (32X, 34X, 36X do not exist).
    for lat, lon in [
        (72.0, 0.0), (78.0, 8.999999), (78.0, 9.0), (78.0, 20.999999),
        (78.0, 21.0), (78.0, 32.999999), (78.0, 33.0), (78.0, 41.999999),
        (78.0, 42.0), (84.0, 5.0), (71.999999, 10.0), (78.22, 15.65),
        (79.0, 27.0), (80.0, 40.0),
    ]:
        auto(lat, lon)
    return pts


def write_table(path):
    rows = []
    for lat, lon, z, h, a in reference_points():
        e, n, conv, k = project(lat, lon, z, h)
        rows.append(
            f"{lat!r},{lon!r},{z},{h},{e!r},{n!r},{conv!r},{k!r},{a}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        f.write(
            f"# generated by tests/python/gen_utm_reference.py with pyproj "
            f"{pyproj.__version__}, PROJ {pyproj.proj_version_str}\n"
        )
        f.write(
            "lat_deg,lon_deg,zone,hemisphere,easting_m,northing_m,"
            "convergence_deg,scale,auto_zone\n"
        )
        f.write("\n".join(rows) + "\n")
    print(f"wrote {len(rows)} rows to {path}", file=sys.stderr)


def stdin_mode():
    out = []
    for line in sys.stdin:
        parts = line.split()
        if not parts:
            continue
        lat, lon, z, h = float(parts[0]), float(parts[1]), int(parts[2]), parts[3]
        e, n, conv, k = project(lat, lon, z, h)
        out.append(f"{e!r} {n!r} {conv!r} {k!r}")
    sys.stdout.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stdin", action="store_true", help="project points read from stdin")
    ap.add_argument(
        "-o",
        "--output",
        type=Path,
        default=Path(__file__).resolve().parents[1] / "fixtures" / "utm_pyproj_reference.csv",
    )
    args = ap.parse_args()
    if args.stdin:
        stdin_mode()
    else:
        write_table(args.output)


if __name__ == "__main__":
    main()
