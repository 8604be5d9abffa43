#!/usr/bin/env python3
"""The merging, rendering and comparing of scripts/bench (stdlib only).

  report.py meta --quick 0|1 --seconds S --command CMD
      prints the run's metadata (date, machine, commit, quick, seconds, command) as JSON.
  report.py merge --meta META.json --dir DIR --results R.json --md R.md [--benchmarks B.md]
                  PART=RC ...
      reads DIR/PART/PART.json of every part (RC: the part's exit status; DIR/PART.stderr its
      stderr, whose last line is the reason of a failure), checks each against the contract
      (BENCHMARKS.md, "The scripts/bench contract"), writes R.json (every figure, every part
      with its status) and R.md (the table), replaces the text between the markers of B.md
      with R.md, and prints the table. Exit 1 when a part FAILED, 2 on bad arguments.
  report.py compare OLD.json NEW.json [--as OLD_NAME]
      for every figure id in both: old and new ratio, the change in %, old and new value;
      then the ids only in one of them. Exit 2 when a file is unusable.

A part FAILED when it exited non-zero, wrote no DIR/PART/PART.json, or wrote one that is not
JSON or breaks the contract; the reason is in the table and in R.json.
"""
import json
import math
import os
import platform
import subprocess
import sys
from datetime import datetime, timezone

BEGIN = "<!-- bench:begin -->"
END = "<!-- bench:end -->"
GOAL_KEYS = {"ratio_max", "ratio_min", "value_max", "value_min", "unit"}


class Usage(Exception):
    """Bad arguments or an unusable input file: one line, exit 2."""


class BadPart(Exception):
    """A part's JSON breaks the contract."""


# ---------------------------------------------------------------- reading


def load_json(path, what):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except OSError as e:
        raise Usage(f"{path}: cannot read {what}: {e.strerror}") from e
    except (ValueError, UnicodeDecodeError) as e:
        raise Usage(f"{path}: {what} is not JSON: {e}") from e


def is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_figure(f, i):
    where = f"figure {i}" + (f" ({f['id']})" if isinstance(f, dict) and isinstance(f.get("id"), str) else "")
    if not isinstance(f, dict):
        raise BadPart(f"{where} is not an object")
    for k in ("id", "group", "what", "unit"):
        if not isinstance(f.get(k), str) or not f[k]:
            raise BadPart(f"{where}: '{k}' must be a non-empty string")
    if not is_num(f.get("value")):
        raise BadPart(f"{where}: 'value' must be a finite number, got {f.get('value')!r}")
    n = f.get("n")
    if n is not None and not (isinstance(n, int) and not isinstance(n, bool) and n >= 0):
        raise BadPart(f"{where}: 'n' must be a count or null, got {n!r}")
    fl = f.get("floor")
    ratio = f.get("ratio")
    if fl is None:
        if ratio is not None:
            raise BadPart(f"{where}: a ratio without a floor")
    else:
        if not (isinstance(fl, dict) and isinstance(fl.get("id"), str) and is_num(fl.get("value"))):
            raise BadPart(f"{where}: 'floor' must be null or {{id, what, value}}")
        if fl["value"] != 0:
            want = f["value"] / fl["value"]
            # Parts may round the ratio they print (the contract's example has 2.43 for 34/14).
            if not is_num(ratio) or abs(ratio - want) > max(0.0051, 0.005 * abs(want)):
                raise BadPart(f"{where}: ratio {ratio!r} is not value / floor.value = {want:.6g}")
        elif ratio is not None:
            raise BadPart(f"{where}: a ratio over a floor of 0")
    goal, met = f.get("goal"), f.get("met")
    if goal is None:
        if met is not None:
            raise BadPart(f"{where}: 'met' without a goal")
        return
    if not isinstance(goal, dict) or not goal or not set(goal) <= GOAL_KEYS:
        raise BadPart(f"{where}: 'goal' must be null or an object of {sorted(GOAL_KEYS)}")
    if not isinstance(met, bool):
        raise BadPart(f"{where}: 'met' must be true or false with a goal")
    want = goal_met(f)
    if want is not None and want != met:
        raise BadPart(f"{where}: met is {met} but the goal {goal} says {want}")


def goal_met(f):
    """Whether the figure meets its goal, or None when that cannot be judged (no ratio)."""
    goal, ok = f["goal"], True
    for key, test in (
        ("ratio_max", lambda r, g: r <= g),
        ("ratio_min", lambda r, g: r >= g),
    ):
        if key in goal:
            if f.get("ratio") is None:
                return None
            ok = ok and test(f["ratio"], goal[key])
    if "value_max" in goal:
        ok = ok and f["value"] <= goal["value_max"]
    if "value_min" in goal:
        ok = ok and f["value"] >= goal["value_min"]
    return ok


def check_part(doc, name, quick):
    if not isinstance(doc, dict):
        raise BadPart("not a JSON object")
    if doc.get("part") != name:
        raise BadPart(f"'part' is {doc.get('part')!r}, expected {name!r}")
    if doc.get("quick") is not quick:
        raise BadPart(f"'quick' is {doc.get('quick')!r} in a {'quick' if quick else 'full'} run")
    if not is_num(doc.get("seconds")) or doc["seconds"] < 0:
        raise BadPart("'seconds' must be a non-negative number")
    if not isinstance(doc.get("env"), dict):
        raise BadPart("'env' must be an object")
    figs = doc.get("figures")
    if not isinstance(figs, list) or not figs:
        raise BadPart("'figures' must be a non-empty list")
    ids = set()
    for i, f in enumerate(figs):
        check_figure(f, i)
        if f["id"] in ids:
            raise BadPart(f"figure id {f['id']} appears twice")
        ids.add(f["id"])
    for f in figs:
        if f["floor"] is not None and f["floor"]["id"] not in ids:
            raise BadPart(f"the floor {f['floor']['id']} of {f['id']} is not a figure of the part")
    return doc


def last_line(path):
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            lines = [ln.strip() for ln in f if ln.strip()]
    except OSError:
        return ""
    return lines[-1] if lines else ""


def read_part(directory, name, rc):
    """The part's document, or a FAILED record with the reason."""
    path = os.path.join(directory, name, f"{name}.json")
    if rc != 0:
        why = last_line(os.path.join(directory, f"{name}.stderr"))
        return None, f"exit {rc}" + (f": {why}" if why else "")
    if not os.path.exists(path):
        return None, f"wrote no {name}.json"
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, ValueError, UnicodeDecodeError) as e:
        return None, f"{name}.json is not JSON: {e}"
    return doc, None


# ---------------------------------------------------------------- rendering


def num(v):
    if v is None:
        return "-"
    a = abs(v)
    if a >= 1e6:
        return f"{v / 1e6:.3g} M"
    if a >= 1e4:
        return f"{v / 1e3:.3g} k"
    if a >= 100:
        return f"{v:.0f}"
    return f"{v:.3g}"


def with_unit(v, unit):
    return f"{num(v)} {unit}".strip()


def goal_text(goal):
    if goal is None:
        return "-"
    unit = goal.get("unit", "")
    parts = []
    if "ratio_max" in goal:
        parts.append(f"ratio <= {num(goal['ratio_max'])}")
    if "ratio_min" in goal:
        parts.append(f"ratio >= {num(goal['ratio_min'])}")
    if "value_max" in goal:
        parts.append(f"<= {with_unit(goal['value_max'], unit)}".rstrip())
    if "value_min" in goal:
        parts.append(f">= {with_unit(goal['value_min'], unit)}".rstrip())
    return ", ".join(parts)


def cell(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def render(results):
    m = results["machine"]
    mode = "`scripts/bench --quick`" if results["quick"] else "`scripts/bench`"
    out = [
        f"Measured by {mode} on {results['date']}, commit {results['commit']}: "
        f"{m['cpu']}, {m['cores']} cores, Linux {m['kernel']}, {m['rustc']}; "
        f"{results['seconds']:.0f} s in all.",
        "",
        "| group | what | value | floor | ratio | goal | met |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    figs = results["figures"]
    for p in results["parts"]:
        if p["status"] != "ok":
            out.append(f"| part `{p['part']}` | **FAILED**: {cell(p['reason'])} | | | | | |")
            continue
        last_group = None
        for f in (f for f in figs if f["part"] == p["part"]):
            group = cell(f["group"]) if f["group"] != last_group else ""
            last_group = f["group"]
            fl = f["floor"]
            met = "-" if f["met"] is None else ("yes" if f["met"] else "**no**")
            out.append(
                f"| {group} | {cell(f['what'])} | {with_unit(f['value'], f['unit'])} | "
                f"{with_unit(fl['value'], f['unit']) if fl else '-'} | "
                f"{num(f['ratio']) if f['ratio'] is not None else '-'} | "
                f"{cell(goal_text(f['goal']))} | {met} |"
            )
    out.append("")
    out.append(
        "Parts: "
        + "; ".join(
            f"`{p['part']}` {p['seconds']:.0f} s" + ("" if p["status"] == "ok" else " FAILED")
            for p in results["parts"]
        )
        + "."
    )
    for p in results["parts"]:
        if p["env"]:
            out.append("")
            out.append(f"`{p['part']}`: " + "; ".join(f"{k}: {v}" for k, v in p["env"].items()) + ".")
    return "\n".join(out) + "\n"


def splice(text, table, path):
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise Usage(f"{path}: needs one {BEGIN} followed by one {END}")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{table}{END}{tail}"


# ---------------------------------------------------------------- commands


def git(*args):
    try:
        return subprocess.run(
            ["git", *args], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def cmd_meta(argv):
    opts = parse_opts(argv, {"--quick", "--seconds", "--command"})
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for ln in f:
                if ln.startswith("model name"):
                    cpu = ln.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        rustc = subprocess.run(
            ["rustc", "--version"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        rustc = "rustc unknown"
    commit = git("rev-parse", "--short=12", "HEAD") or "unknown"
    # The bench's own outputs do not make the measured code dirty.
    outputs = [":!bench/results.json", ":!bench/results.md", ":!BENCHMARKS.md"]
    if git("status", "--porcelain", "--untracked-files=no", "--", ".", *outputs):
        commit += " (with uncommitted changes)"
    meta = {
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": {
            "cpu": cpu,
            "cores": os.cpu_count(),
            "kernel": platform.release(),
            "rustc": rustc,
        },
        "commit": commit,
        "quick": opts["--quick"] == "1",
        "seconds": float(opts["--seconds"]),
        "command": opts["--command"],
    }
    print(json.dumps(meta, indent=1))
    return 0


def parse_opts(argv, known, rest_ok=False):
    opts, rest, it = {}, [], iter(argv)
    for a in it:
        if a in known:
            v = next(it, None)
            if v is None:
                raise Usage(f"{a} needs a value")
            opts[a] = v
        elif a.startswith("--") or not rest_ok:
            raise Usage(f"unknown argument {a}")
        else:
            rest.append(a)
    missing = sorted(k for k in known if k not in opts and k != "--benchmarks")
    if missing:
        raise Usage(f"missing {', '.join(missing)}")
    return (opts, rest) if rest_ok else opts


def cmd_merge(argv):
    opts, parts = parse_opts(
        argv, {"--meta", "--dir", "--results", "--md", "--benchmarks"}, rest_ok=True
    )
    meta = load_json(opts["--meta"], "the run's metadata")
    missing = [
        k for k in ("date", "machine", "commit", "quick", "seconds", "command")
        if not isinstance(meta, dict) or k not in meta
    ]
    if missing or not isinstance(meta["quick"], bool):
        raise Usage(f"{opts['--meta']}: not the run's metadata (missing or bad: {missing or ['quick']})")
    quick = meta["quick"]
    if not parts:
        raise Usage("no PART=RC given")
    records, figures, ids = [], [], {}
    for spec in parts:
        name, sep, rc = spec.partition("=")
        if not sep or not name or not rc.lstrip("-").isdigit():
            raise Usage(f"{spec}: expected PART=RC")
        doc, reason = read_part(opts["--dir"], name, int(rc))
        if doc is not None:
            try:
                check_part(doc, name, quick)
                dup = [f["id"] for f in doc["figures"] if f["id"] in ids]
                if dup:
                    raise BadPart(f"figure id {dup[0]} is also a figure of part {ids[dup[0]]}")
            except BadPart as e:
                doc, reason = None, f"{name}.json breaks the contract: {e}"
        rec = {"part": name, "status": "ok" if doc else "FAILED", "reason": reason}
        if doc:
            rec.update(seconds=doc["seconds"], env={k: str(v) for k, v in doc["env"].items()})
            for f in doc["figures"]:
                ids[f["id"]] = name
                figures.append({"part": name, **f})
        else:
            rec.update(seconds=part_seconds(opts["--dir"], name), env={})
        records.append(rec)
    results = {**meta, "parts": records, "figures": figures}
    table = render(results)
    with open(opts["--results"], "w", encoding="utf-8") as f:
        json.dump(results, f, indent=1)
        f.write("\n")
    with open(opts["--md"], "w", encoding="utf-8") as f:
        f.write(table)
    if "--benchmarks" in opts:
        path = opts["--benchmarks"]
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except OSError as e:
            raise Usage(f"{path}: cannot read: {e.strerror}") from e
        with open(path, "w", encoding="utf-8") as f:
            f.write(splice(text, table, path))
    print(table, end="")
    failed = [r["part"] for r in records if r["status"] != "ok"]
    if failed:
        print(f"FAILED: {', '.join(failed)}")
        return 1
    return 0


def part_seconds(directory, name):
    """The part's wall time as scripts/bench measured it (DIR/PART.seconds), else 0."""
    try:
        with open(os.path.join(directory, f"{name}.seconds")) as f:
            return float(f.read().strip())
    except (OSError, ValueError):
        return 0.0


def figures_of(doc, path):
    figs = doc.get("figures") if isinstance(doc, dict) else None
    if not isinstance(figs, list) or not all(
        isinstance(f, dict) and isinstance(f.get("id"), str) and is_num(f.get("value"))
        for f in figs
    ):
        raise Usage(f"{path}: no 'figures' list of {{id, value, ...}}: not a bench result")
    return {f["id"]: f for f in figs}


def change(old, new):
    if old is None or new is None:
        return None
    if old == 0:
        return None
    return (new - old) / abs(old) * 100.0


def cmd_compare(argv):
    names = list(argv)
    if len(argv) == 4 and argv[2] == "--as":
        argv, names = argv[:2], [argv[3], argv[1]]
    if len(argv) != 2:
        raise Usage("compare needs OLD.json NEW.json [--as OLD_NAME]")
    old_doc, new_doc = (load_json(p, "a bench result") for p in argv)
    old, new = figures_of(old_doc, names[0]), figures_of(new_doc, names[1])

    def label(doc):
        return f"{doc.get('date', '?')}, commit {doc.get('commit', '?')}"

    print(f"Compared with {names[0]} ({label(old_doc)}) -> {names[1]} ({label(new_doc)}):")
    print("")
    print("| id | old ratio | new ratio | change | old value | new value |")
    print("| --- | --- | --- | --- | --- | --- |")
    for fid in [i for i in new if i in old]:
        o, n = old[fid], new[fid]
        ro, rn = o.get("ratio"), n.get("ratio")
        if is_num(ro) and is_num(rn):
            c = change(ro, rn)
            ctext = "-" if c is None else f"{c:+.1f} %"
        else:
            c = change(o["value"], n["value"])
            ctext = "-" if c is None else f"{c:+.1f} % (value)"
        print(
            f"| {fid} | {num(ro) if is_num(ro) else '-'} | {num(rn) if is_num(rn) else '-'} | "
            f"{ctext} | {with_unit(o['value'], o.get('unit', ''))} | "
            f"{with_unit(n['value'], n.get('unit', ''))} |"
        )
    only_old = [i for i in old if i not in new]
    only_new = [i for i in new if i not in old]
    print("")
    print(f"Only in {names[0]}: {', '.join(only_old) if only_old else 'none'}")
    print(f"Only in {names[1]}: {', '.join(only_new) if only_new else 'none'}")
    return 0


def main(argv):
    cmds = {"meta": cmd_meta, "merge": cmd_merge, "compare": cmd_compare}
    if not argv or argv[0] not in cmds:
        raise Usage("usage: report.py meta|merge|compare ... (see the file's docstring)")
    return cmds[argv[0]](argv[1:])


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except Usage as e:
        print(f"report.py: {e}", file=sys.stderr)
        sys.exit(2)
