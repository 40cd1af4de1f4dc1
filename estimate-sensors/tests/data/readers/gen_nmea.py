#!/usr/bin/env python3
"""Synthetic NMEA 0183 logs for tests/readers_nmea.rs (no real NMEA log is bundled with the
project's data). Positions near the robot_localization Husky run (42.3758 N, 71.1474 W); one
GGA + one RMC per second across the 2025-12-31 → 2026-01-01 midnight, plus a GSV sentence that
the reader must ignore. `nmea_bad.nmea` has known defects on known lines (see the comments the
test checks: each is listed below)."""
from functools import reduce

def cs(body):
    return "%02X" % reduce(lambda a, c: a ^ ord(c), body, 0)

def s(body):
    return "$%s*%s" % (body, cs(body))

def lat(d):
    h = "N" if d >= 0 else "S"; d = abs(d); deg = int(d)
    return "%02d%09.6f,%s" % (deg, (d - deg) * 60, h)

def lon(d):
    h = "E" if d >= 0 else "W"; d = abs(d); deg = int(d)
    return "%03d%09.6f,%s" % (deg, (d - deg) * 60, h)

good = []
times = [("235958.00", "311225"), ("235959.00", "311225"), ("000000.00", "010126"),
         ("000001.00", "010126"), ("000002.00", "010126")]
for k, (t, d) in enumerate(times):
    la, lo = 42.375812 + 1e-5 * k, -71.147394 - 2e-5 * k
    good.append(s("GPGGA,%s,%s,%s,2,09,0.9,7.3,M,-33.1,M,,0000" % (t, lat(la), lon(lo))))
    good.append(s("GPRMC,%s,A,%s,%s,0.5,54.7,%s,,,D" % (t, lat(la), lon(lo), d)))
    if k == 1:
        good.append(s("GPGSV,1,1,04,01,40,083,46,02,17,308,41,12,07,344,39,14,22,228,45"))
open("nmea_good.nmea", "w").write("\n".join(good) + "\n")

ok1 = s("GPGGA,120000.00,%s,%s,1,08,1.1,10.0,M,0.0,M,," % (lat(10.5), lon(20.25)))
ok2 = s("GPRMC,120000.00,A,%s,%s,0.0,0.0,150626,,,A" % (lat(10.5), lon(20.25)))
bad_sum = ok1[:-2] + ("00" if ok1[-2:] != "00" else "01")           # line 2: checksum
bad_lat = s("GPGGA,120001.00,4899.000,N,%s,1,08,1.1,10.0,M,0.0,M,," % lon(20.25))  # line 3: latitude minutes
bad_time = s("GPRMC,250000.00,A,%s,%s,0.0,0.0,150626,,,A" % (lat(10.5), lon(20.25)))  # line 4: time
no_sum = "$GPGGA,120002.00,%s,%s,1,08,1.1,10.0,M,0.0,M,," % (lat(10.5), lon(20.25))  # line 5: missing checksum
bad_hemi = s("GPGGA,120003.00,%s,X,%s,1,08,1.1,10.0,M,0.0,M,," % (lat(10.5)[:-2], lon(20.25)))  # line 6: hemisphere
bad_date = s("GPRMC,120004.00,A,%s,%s,0.0,0.0,310226,,,A" % (lat(10.5), lon(20.25)))  # line 7: date (31 Feb)
ok3 = s("GPGGA,120005.00,%s,%s,1,08,1.1,10.0,M,0.0,M,," % (lat(10.5), lon(20.25)))  # line 8
open("nmea_bad.nmea", "w").write("\n".join([ok1, bad_sum, bad_lat, bad_time, no_sum, bad_hemi, bad_date, ok2, ok3]) + "\n")
print(open("nmea_good.nmea").read()); print(open("nmea_bad.nmea").read())
