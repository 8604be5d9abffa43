#!/usr/bin/env python3
"""bench/timer/trace_report.py TRACE [COMM...]: reads an ftrace text dump of bench/timer/trace_vm.sh
(trace clock mono; events sched_switch, sched_wakeup, hrtimer_start, hrtimer_expire_entry) and, for
each periodic sleeper named (default: imcd-loop and bare_loop), splits every wake-up's lateness
(switch-in - the timer's soft expiry, the deadline asked for) into
  timer: hrtimer fire - deadline (slack, interrupt delivery), and
  sched: switch-in - fire (who ran on the one vCPU meanwhile),
prints percentiles of each, and for the late wake-ups (above the thread's p99) what ran between
the deadline and the switch-in (CPU time per task), summed over those wake-ups."""
import re
import sys
from collections import defaultdict

LINE = re.compile(r"^\s*(.+?)-(\d+)\s+\[\d+\]\s+\S+\s+([\d.]+): (\w+): (.*)$")


def kv(s):
    return dict(re.findall(r"(\w+)=(\S+)", s))


def pct(xs, q):
    if not xs:
        return float("nan")
    s = sorted(xs)
    import math
    return s[min(len(s), max(1, math.ceil(q * len(s)))) - 1]


def main():
    path = sys.argv[1]
    names = sys.argv[2:] or ["imcd-loop", "bare_loop"]
    events = []
    with open(path) as f:
        for line in f:
            m = LINE.match(line)
            if m:
                comm, pid, ts, ev, rest = m.groups()
                events.append((int(float(ts) * 1e9 + 0.5), int(pid), comm.strip(), ev, rest))
    # The tids of the named threads: from sched_switch next_comm.
    tid_of = {}
    for t, pid, comm, ev, rest in events:
        if ev == "sched_switch":
            k = kv(rest)
            if k.get("next_comm") in names:
                tid_of.setdefault(k["next_comm"], set()).add(int(k["next_pid"]))
    # Running intervals per task (from sched_switch), to attribute CPU time to windows.
    runs = []  # (start, end, comm, pid)
    cur = None
    for t, pid, comm, ev, rest in events:
        if ev == "sched_switch":
            k = kv(rest)
            if cur is not None:
                runs.append((cur[0], t, cur[1], cur[2]))
            cur = (t, k["next_comm"], int(k["next_pid"]))
    irq_runs = []  # hard/soft irq entries are short: count them per window by kind
    for t, pid, comm, ev, rest in events:
        if ev in ("irq_handler_entry", "softirq_entry"):
            irq_runs.append((t, ev + ":" + (kv(rest).get("name") or rest.split("action=")[-1].rstrip("]"))))

    for name in names:
        tids = tid_of.get(name, set())
        if not tids:
            print(f"{name}: not in the trace")
            continue
        pending = {}  # hrtimer ptr -> (deadline, hard)
        fired = {}  # tid -> (deadline, fire)
        ticks = []  # (deadline, fire, switch_in)
        wait_fire = {}  # tid -> (deadline, fire) awaiting switch-in
        timer_of = {}
        for t, pid, comm, ev, rest in events:
            if ev == "hrtimer_start" and pid in tids:
                k = kv(rest)
                if k.get("function") == "hrtimer_wakeup":
                    pending[k["hrtimer"]] = (pid, int(k["softexpires"]), int(k["expires"]))
            elif ev == "hrtimer_expire_entry":
                k = kv(rest)
                p = pending.pop(k["hrtimer"], None)
                if p:
                    wait_fire[p[0]] = (p[1], int(k["now"]))
            elif ev == "sched_switch":
                k = kv(rest)
                nt = int(k["next_pid"])
                if nt in wait_fire:
                    d, fi = wait_fire.pop(nt)
                    ticks.append((d, fi, t))
        lat = [s - d for d, fi, s in ticks]
        tim = [fi - d for d, fi, s in ticks]
        sch = [s - fi for d, fi, s in ticks]
        print(f"== {name} (tids {sorted(tids)}): {len(ticks)} wake-ups")
        for label, xs in [("lateness", lat), ("  timer (fire - deadline)", tim), ("  sched (switch-in - fire)", sch)]:
            print(f"{label:28s} p50 {pct(xs,.5)/1e3:8.1f}  p90 {pct(xs,.9)/1e3:8.1f}  p99 {pct(xs,.99)/1e3:8.1f}  max {max(xs)/1e3:8.1f} us")
        p99 = pct(lat, 0.99)
        late = [x for x in ticks if x[2] - x[0] >= p99]
        # What ran in [deadline, switch-in] of the late wake-ups.
        who = defaultdict(int)
        hits = defaultdict(int)
        for d, fi, s in late:
            seen = set()
            for a, b, c, p in runs:
                if b <= d or a >= s:
                    continue
                ov = min(b, s) - max(a, d)
                key = c if c != name else c + " (itself?)"
                who[key] += ov
                seen.add(key)
            for key in seen:
                hits[key] += 1
        print(f"  {len(late)} wake-ups at or above p99 {p99/1e3:.1f} us: mean timer part "
              f"{sum(fi-d for d,fi,s in late)/len(late)/1e3:.1f} us, mean sched part {sum(s-fi for d,fi,s in late)/len(late)/1e3:.1f} us")
        print("  CPU time in [deadline, switch-in] of those wake-ups, by task (total us, in how many):")
        for k, v in sorted(who.items(), key=lambda kv_: -kv_[1])[:12]:
            print(f"    {k:24s} {v/1e3:9.1f} us  in {hits[k]}")
        # Phase of the deadline within the period relative to the other named thread's deadlines.
    # Relative phases of all the periodic sleepers (deadline mod 10 ms) to see coincidences.
    print("== deadline phase (mod 10 ms, us) of the periodic sleepers (median)")
    phases = defaultdict(list)
    comm_of = {}
    for t, pid, comm, ev, rest in events:
        if ev == "hrtimer_start":
            k = kv(rest)
            if k.get("function") == "hrtimer_wakeup":
                phases[pid].append(int(k["softexpires"]) % 10_000_000)
                comm_of[pid] = comm
    for pid, ph in sorted(phases.items(), key=lambda kv_: -len(kv_[1])):
        if len(ph) < 100:
            continue
        print(f"  {comm_of[pid]:16s} {pid:6d}  n {len(ph):6d}  phase p50 {pct(ph,.5)/1e3:8.1f}  p10 {pct(ph,.1)/1e3:8.1f}  p90 {pct(ph,.9)/1e3:8.1f}")


if __name__ == "__main__":
    main()
