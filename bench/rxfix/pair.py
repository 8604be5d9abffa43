#!/usr/bin/env python3
"""Pairs each VEHICLE_DYNAMICS frame of a `candump -L` log with the first ACTUATOR_CMD after
it (before the next VEHICLE_DYNAMICS) and prints the delay's percentiles (us).

    pair.py DUMP.log [--skip-s 2]   (the first seconds, start-up and engage, are left out)
"""
import re, sys

DYN, ACT = 528, 256  # dbc/imcd.dbc: VEHICLE_DYNAMICS, ACTUATOR_CMD


def main():
    path = sys.argv[1]
    skip = float(sys.argv[sys.argv.index("--skip-s") + 1]) if "--skip-s" in sys.argv else 2.0
    line_re = re.compile(r"\((\d+)\.(\d+)\) \S+ ([0-9A-Fa-f]+)#")
    events = []
    for line in open(path):
        m = line_re.match(line)
        if m:
            t_us = int(m.group(1)) * 1_000_000 + int(m.group(2).ljust(6, "0")[:6])
            events.append((t_us, int(m.group(3), 16)))
    if not events:
        sys.exit("pair.py: no frames in " + path)
    t0 = events[0][0] + int(skip * 1e6)
    lat, pending, unanswered = [], None, 0
    for t, i in events:
        if i == DYN:
            if pending is not None:
                unanswered += 1
            pending = t if t >= t0 else None
        elif i == ACT and pending is not None:
            lat.append(t - pending)
            pending = None
    if not lat:
        sys.exit("pair.py: no VEHICLE_DYNAMICS -> ACTUATOR_CMD pairs")
    lat.sort()
    q = lambda p: lat[min(len(lat) - 1, int(p * len(lat)))]
    print(f"pairs {len(lat)} unanswered {unanswered}  latency us: p50 {q(0.5)} p90 {q(0.9)} "
          f"p99 {q(0.99)} p99.9 {q(0.999)} max {lat[-1]} mean {sum(lat)/len(lat):.1f}")


if __name__ == "__main__":
    main()
