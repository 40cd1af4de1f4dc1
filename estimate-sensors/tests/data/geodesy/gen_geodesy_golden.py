#!/usr/bin/env python3
"""Golden values for estimate-sensors' WGS-84 geodesy (tests/gnss_geodesy.rs).

Reference library: pymap3d (pip install pymap3d; version recorded in the JSON), ellipsoid
WGS-84 (a = 6378137 m, f = 1/298.257223563). Seeded (numpy-free, `random.Random(20261214)`),
so re-running reproduces the committed `golden.json` exactly for the same pymap3d version.

Note: for ecef2geodetic the reference is the geodetic input of pymap3d's closed-form
geodetic2ecef (exact), not pymap3d's iterative ecef2geodetic, which is off by up to 1e-4 deg
at 20 000-35 000 km altitude (see the pymap3d_* fields).

Cases: geodetic2ecef, ecef2geodetic, geodetic2enu, enu2geodetic, ~200 in total, including the
poles, the antimeridian (lon = ±180, origins and targets straddling it), high altitudes (LEO,
GEO) and negative altitudes; plus haversine distances on the sphere of mean radius
R = 6371008.8 m (IUGG mean radius R1) computed with pymap3d.haversine.anglesep (angular
separation in degrees) times R, and closed-form known distances (quarter meridian, antipodes).
"""
import json
import math
import random

import pymap3d
from pymap3d import haversine as pmh

R_MEAN = 6371008.8
rng = random.Random(20261214)
ell = pymap3d.Ellipsoid.from_name("wgs84")


def rand_geo(alt_lo=-500.0, alt_hi=10000.0):
    lat = math.degrees(math.asin(rng.uniform(-1.0, 1.0)))
    lon = rng.uniform(-180.0, 180.0)
    return lat, lon, rng.uniform(alt_lo, alt_hi)


special = [
    (90.0, 0.0, 0.0), (-90.0, 0.0, 0.0), (90.0, 123.0, 1000.0), (-90.0, -45.0, -100.0),
    (89.9999999, 10.0, 50.0), (-89.9999, 170.0, 5.0), (0.0, 0.0, 0.0), (0.0, 180.0, 0.0),
    (0.0, -180.0, 10.0), (0.0, 90.0, 0.0), (0.0, -90.0, 0.0), (45.0, 179.9999, 100.0),
    (-45.0, -179.9999, 100.0), (10.0, 180.0, 400000.0), (0.0, 75.0, 35786000.0),
    (60.0, -30.0, 20200000.0), (42.375812, -71.14739466666667, 7.3), (-33.89, 151.19, 30.0),
    (32.8257, 34.9560, 10.0), (52.509, 13.376, 35.0), (-0.000001, 0.000001, -2000.0),
]

g2e = []
for lat, lon, alt in special + [rand_geo() for _ in range(40)] + [rand_geo(1e5, 4e7) for _ in range(9)]:
    x, y, z = pymap3d.geodetic2ecef(lat, lon, alt, ell=ell)
    g2e.append({"lat": lat, "lon": lon, "alt": alt, "x": x, "y": y, "z": z})

e2g = []
for lat, lon, alt in special + [rand_geo() for _ in range(30)] + [rand_geo(1e5, 4e7) for _ in range(9)]:
    x, y, z = pymap3d.geodetic2ecef(lat, lon, alt, ell=ell)
    la, lo, al = pymap3d.ecef2geodetic(x, y, z, ell=ell)
    # Reference = the geodetic point that pymap3d's closed-form geodetic2ecef maps to (x, y, z).
    # pymap3d's own ecef2geodetic (You 2000) loses accuracy far from the ellipsoid: up to 1e-4 deg
    # at GNSS/GEO altitudes, recorded here as pymap3d_* for information only.
    e2g.append({"x": x, "y": y, "z": z, "lat": lat, "lon": lon, "alt": alt,
                "pymap3d_lat": float(la), "pymap3d_lon": float(lo), "pymap3d_alt": float(al)})

def origin_target_pairs(n):
    out = []
    origins = [(90.0, 0.0, 0.0), (-90.0, 30.0, 10.0), (0.0, 180.0, 0.0), (0.0, 179.99, 5.0),
               (-33.89, 151.19, 30.0), (42.375812, -71.14739466666667, 7.3)]
    for o in origins:
        # near the origin (a local navigation frame), straddling the antimeridian when it is close
        dlat, dlon = rng.uniform(-0.01, 0.01), rng.uniform(-0.02, 0.02)
        tlon = o[1] + dlon
        tlon = ((tlon + 180.0) % 360.0) - 180.0
        tlat = max(-90.0, min(90.0, o[0] + dlat))
        out.append((o, (tlat, tlon, o[2] + rng.uniform(-50, 50))))
    while len(out) < n:
        o = rand_geo()
        if rng.random() < 0.6:
            t = (max(-90.0, min(90.0, o[0] + rng.uniform(-0.05, 0.05))),
                 ((o[1] + rng.uniform(-0.05, 0.05) + 180.0) % 360.0) - 180.0,
                 o[2] + rng.uniform(-100, 100))
        else:
            t = rand_geo(-100.0, 1e6)
        out.append((o, t))
    return out

g2enu = []
for o, t in origin_target_pairs(40):
    e, n, u = pymap3d.geodetic2enu(t[0], t[1], t[2], o[0], o[1], o[2], ell=ell)
    g2enu.append({"lat0": o[0], "lon0": o[1], "alt0": o[2], "lat": t[0], "lon": t[1], "alt": t[2],
                  "e": e, "n": n, "u": u})

enu2g = []
for i in range(30):
    o = special[i % len(special)] if i < 10 else rand_geo()
    if o[2] > 1e5:
        o = (o[0], o[1], 0.0)
    e, n, u = rng.uniform(-5000, 5000), rng.uniform(-5000, 5000), rng.uniform(-100, 2000)
    la, lo, al = pymap3d.enu2geodetic(e, n, u, o[0], o[1], o[2], ell=ell)
    enu2g.append({"lat0": o[0], "lon0": o[1], "alt0": o[2], "e": e, "n": n, "u": u,
                  "lat": float(la), "lon": float(lo), "alt": float(al)})

hav = []
for _ in range(20):
    a, b = rand_geo(), rand_geo()
    sep = pmh.anglesep(a[1], a[0], b[1], b[0])  # (lon0, lat0, lon1, lat1), degrees
    hav.append({"lat1": a[0], "lon1": a[1], "lat2": b[0], "lon2": b[1],
                "d": math.radians(sep) * R_MEAN, "source": "pymap3d.haversine.anglesep"})
known = [
    (0.0, 0.0, 90.0, 0.0, math.pi / 2 * R_MEAN, "quarter meridian"),
    (0.0, 0.0, 0.0, 180.0, math.pi * R_MEAN, "antipodes on the equator"),
    (90.0, 0.0, -90.0, 0.0, math.pi * R_MEAN, "pole to pole"),
    (0.0, 179.5, 0.0, -179.5, math.radians(1.0) * R_MEAN, "1 deg across the antimeridian"),
    (10.0, 20.0, 10.0, 20.0, 0.0, "same point"),
    (0.0, 0.0, 0.0, 1.0, math.radians(1.0) * R_MEAN, "1 deg of equator"),
]
for la1, lo1, la2, lo2, d, what in known:
    hav.append({"lat1": la1, "lon1": lo1, "lat2": la2, "lon2": lo2, "d": d, "source": what})

out = {
    "generator": "gen_geodesy_golden.py",
    "pymap3d_version": pymap3d.__version__,
    "ellipsoid": {"a": ell.semimajor_axis, "b": ell.semiminor_axis, "f": 1 / 298.257223563},
    "haversine_radius_m": R_MEAN,
    "geodetic2ecef": g2e, "ecef2geodetic": e2g, "geodetic2enu": g2enu, "enu2geodetic": enu2g,
    "haversine": hav,
}
n = sum(len(v) for v in out.values() if isinstance(v, list))
with open(__file__.replace("gen_geodesy_golden.py", "golden.json"), "w") as fh:
    json.dump(out, fh, indent=1)
print("wrote", n, "cases")
