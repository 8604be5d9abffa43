#!/usr/bin/env python3
"""bench/timer/wake_report.py PERIOD_NS FILE... : reads the per-wake-up records of
bench/timer/wake_log.so ("tid comm deadline_ns wake_ns" lines, one file per process) and prints,
for imcd's loop thread (imcd-loop) and the floor (bare_loop):
  - lateness percentiles (wake - deadline with the ticker's skip rule), exact;
  - each periodic thread's deadline phase within the period (deadline mod period);
  - for the wake-ups of one at or above its p99: how many the other saw too (the other had a
    deadline inside [deadline, wake] of this one and woke at least half as late) - a stall of
    the whole machine - and how many were this thread's alone; for those alone, where the
    emulator's (bench-plant / imcd-plant) last wake-up fell, relative to this deadline."""
import bisect
import math
import sys
from collections import defaultdict


def pct(xs, q):
    s = sorted(xs)
    return s[min(len(s), max(1, math.ceil(q * len(s)))) - 1] if s else float("nan")


def main():
    period = int(sys.argv[1])
    threads = defaultdict(list)  # (pid-file, tid, comm) -> [(deadline, wake)]
    for path in sys.argv[2:]:
        with open(path) as f:
            for line in f:
                tid, comm, d, w = line.split()
                threads[(comm, int(tid))].append((int(d), int(w)))
    by_comm = defaultdict(list)
    for (comm, tid), recs in threads.items():
        by_comm[comm].append(recs)

    def ticks_of(comm):
        # The thread with most records of that name.
        recs = max(by_comm.get(comm, [[]]), key=len)
        out = []
        for d, w in recs:
            late = w - d if w > d else 0
            skipped = late // period
            out.append((d + skipped * period, w, late - skipped * period))
        return out

    loops = {c: ticks_of(c) for c in ("imcd-loop", "bare_loop")}
    plant_name = "bench-plant" if "bench-plant" in by_comm else "imcd-plant"
    plant = sorted(w for d, w in max(by_comm.get(plant_name, [[]]), key=len))
    plant_dl = sorted(d for d, w in max(by_comm.get(plant_name, [[]]), key=len))
    # Common window: from the later start to the earlier end of the two loops.
    t0 = max(t[0][0] for t in loops.values() if t)
    t1 = min(t[-1][0] for t in loops.values() if t)
    for c in loops:
        loops[c] = [x for x in loops[c] if t0 <= x[0] <= t1]
    print(f"common window {(t1 - t0) / 1e9:.1f} s, period {period / 1e6:g} ms")
    for c, t in loops.items():
        lat = [x[2] for x in t]
        ph = pct([x[0] % period for x in t], 0.5)
        print(f"  {c:10s} n {len(t):6d}  p50 {pct(lat, .5) / 1e3:7.1f}  p90 {pct(lat, .9) / 1e3:7.1f}  p99 {pct(lat, .99) / 1e3:7.1f}"
              f"  p99.9 {pct(lat, .999) / 1e3:8.1f}  max {max(lat) / 1e3:8.1f} us   deadline phase {ph / 1e3:7.1f} us")
    if plant_dl:
        phs = [d % period for d in plant_dl]
        print(f"  {plant_name:10s} wake-ups {len(plant)}  deadline phases (mod period) p10 {pct(phs, .1) / 1e3:.1f} p50 {pct(phs, .5) / 1e3:.1f} p90 {pct(phs, .9) / 1e3:.1f} us")
    names = list(loops)
    for a, b in [(names[0], names[1]), (names[1], names[0])]:
        A, B = loops[a], loops[b]
        p99 = pct([x[2] for x in A], 0.99)
        bd = [x[0] for x in B]
        shared = alone = unknown = 0
        plant_gap = []
        for d, w, late in A:
            if late < p99:
                continue
            i = bisect.bisect_left(bd, d)
            hit = None
            while i < len(B) and B[i][0] <= w:
                hit = B[i] if hit is None or B[i][2] > hit[2] else hit
                i += 1
            if hit is None:
                unknown += 1
            elif hit[1] >= w - late // 2:
                shared += 1
            else:
                alone += 1
                j = bisect.bisect_right(plant, w) - 1
                if j >= 0:
                    plant_gap.append((plant[j] - d) / 1e3)
        print(f"  {a} at or above its p99 {p99 / 1e3:.1f} us: {shared} shared with {b} (it woke late too), "
              f"{alone} {a}'s alone ({b} woke on time inside the window), {unknown} with no {b} deadline inside")
        if plant_gap:
            plant_gap.sort()
            print(f"    for those alone, the emulator's last wake-up before {a}'s wake, relative to {a}'s deadline (us): "
                  + " ".join(f"{g:.0f}" for g in plant_gap))


if __name__ == "__main__":
    main()
