#!/usr/bin/env python3
"""bench/timer/wake_report.py PERIOD_NS FILE...: reads the per-wake-up records of
bench/timer/wake_log.so ("tid comm deadline_ns wake_ns" lines, one file per process: FILE.PID)
and prints, for imcd's loop thread (imcd-loop), every floor (bare_loop, one per process) and the
emulator's loop (imcd-plant in the VM, bench-plant on the host), over the stretch all of them ran:
  - the deadline phase (deadline modulo the period, median) and the lateness (wake - deadline,
    the ticker's skip rule: whole periods late are skipped ticks) p50 / p99 / share above 0.5, 1
    and 2 ms, exact;
  - skipped ticks split into "wake" (woke whole periods late) and "step" (the next deadline asked
    for is further than one period: the step, or for the floor the stretch between its two clock
    reads, ran past the next deadline);
  - for imcd and the floor just before its phase: of the ticks both woke more than 300 us late,
    how many the floor woke first (it then never waited for imcd's compute).
Usage as in BENCHMARKS.md, "Timer lateness: profile"."""
import bisect
import math
import sys
from collections import defaultdict


def pct(xs, q):
    s = sorted(xs)
    return s[min(len(s), max(1, math.ceil(q * len(s)))) - 1] if s else float("nan")


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: wake_report.py PERIOD_NS FILE...")
    period = int(sys.argv[1])
    loops = {}
    for path in sys.argv[2:]:
        per = defaultdict(list)
        with open(path) as f:
            for line in f:
                tid, comm, d, w = line.split()
                per[(comm, int(tid))].append((int(d), int(w)))
        for (comm, tid), r in per.items():
            if comm in ("imcd-loop", "bare_loop", "imcd-plant", "bench-plant") and len(r) > 100:
                loops[f"{comm}:{tid}"] = r
    if not loops:
        sys.exit("wake_report.py: no periodic thread in the records")
    t0 = max(r[0][0] for r in loops.values())
    t1 = min(r[-1][0] for r in loops.values())
    print(f"common stretch {(t1 - t0) / 1e9:.1f} s, period {period / 1e6:g} ms")

    def lateness(d, w):
        late = max(0, w - d)
        return late - late // period * period

    phase = {}
    for k, r in sorted(loops.items()):
        inw = [(d, w) for d, w in r if t0 <= d <= t1]
        lat = [lateness(d, w) for d, w in inw]
        phase[k] = pct([d % period for d, w in inw], 0.5)
        wake_skips = step_skips = 0
        for (d, w), (d2, _) in zip(inw, inw[1:]):
            wk = max(0, w - d) // period
            wake_skips += wk
            step_skips += (d2 - d) // period - 1 - wk
        share = " ".join(f">{t:g}ms {sum(x > t * 1e6 for x in lat) / len(lat) * 100:5.2f}%" for t in (0.5, 1, 2))
        print(f"  {k:18s} n {len(inw):6d}  phase {phase[k] / 1e3:7.1f}  p50 {pct(lat, .5) / 1e3:7.1f}  "
              f"p99 {pct(lat, .99) / 1e3:7.1f} us  {share}  skipped: wake {wake_skips}, step {step_skips}")
    imcd = [k for k in loops if k.startswith("imcd-loop")]
    floors = [k for k in loops if k.startswith("bare_loop")]
    if imcd and floors:
        i = imcd[0]
        f = min(floors, key=lambda k: (phase[i] - phase[k]) % period)
        fl = loops[f]
        fd = [d for d, w in fl]
        both = first = 0
        for d, w in loops[i]:
            j = bisect.bisect_right(fd, d) - 1
            if j < 0 or d - fd[j] > period // 2:
                continue
            df, wf = fl[j]
            if w - d > 300_000 and wf - df > 300_000:
                both += 1
                first += wf < w
        print(f"  {i} and {f} ({(phase[i] - phase[f]) % period / 1e3:.0f} us before it): both > 300 us late "
              f"{both} times, the floor woke first {first} of them")


if __name__ == "__main__":
    main()
