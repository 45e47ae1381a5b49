"""Run every bench/bench_*.py (each its own subprocess, in turn), print ONE table, write JSON.

    .venv/bin/python bench/run_all.py [--quick] [--only replay,latency] [--soak MINUTES]
                                      [--json PATH] [--compare OLD.json] [--timeout 1800]
    .venv/bin/python bench/run_all.py --load NEW.json --compare OLD.json   # compare two stored runs

``./run bench`` calls this. A bench reports machine-readable results by printing lines
``BENCH_RESULT {"metric": ..., "value": ..., "unit": ..., "note": ...}`` (bench/_bench.py: report());
benches that print none still run: the table says so and their output tail goes to the log file.
``--quick`` is passed on to the benches whose source mentions ``--quick`` (the others run as they
are). Every bench also gets wall time and peak memory rows: the largest single process's peak RSS
(os.wait4 ru_maxrss: the bench process or any descendant it reaped) and the peak of the whole
process tree's summed RSS (psutil, sampled every 0.2 s).
Results: JSON (default out/bench/results-<UTC timestamp>.json) plus a .log beside it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _bench import ROOT, parse_result_line

from retarget_ros.orchestrator import _die_with_parent

TAIL_LINES = 40


def discover(only: list[str] | None) -> list[Path]:
    scripts = sorted(HERE.glob("bench_*.py"))
    if only:
        scripts = [s for s in scripts if any(o in s.stem for o in only)]
    return scripts


def supports_quick(script: Path) -> bool:
    try:
        return "--quick" in script.read_text(errors="replace")
    except OSError:
        return False


def tree_rss(proc) -> int:
    import psutil

    total = 0
    try:
        procs = [proc] + proc.children(recursive=True)
    except psutil.NoSuchProcess:
        return 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return total


def run_one(script: Path, extra: list[str], timeout_s: float, stream: bool, env: dict) -> dict:
    import psutil

    cmd = [sys.executable, str(script)] + extra
    load_before = os.getloadavg()[0]
    t0 = time.monotonic()
    # Own process group and SIGTERM when run_all dies (as the orchestrator does for nodes): on a
    # timeout or Ctrl-C this bench's group is ended; its graph children die with it.
    proc = subprocess.Popen(cmd, cwd=str(ROOT), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, errors="replace", bufsize=1, env=env,
                            preexec_fn=_die_with_parent)  # noqa: PLW1509
    lines: list[str] = []

    def pump():
        for line in proc.stdout:
            line = line.rstrip("\n")
            lines.append(line)
            if stream:
                print(f"  | {line}", flush=True)

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    ps = psutil.Process(proc.pid)
    peak_tree = 0
    timed_out = False
    status = ru = None
    killer = None
    try:
        while True:
            pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid == proc.pid:
                break
            peak_tree = max(peak_tree, tree_rss(ps))
            if time.monotonic() - t0 > timeout_s and not timed_out:
                timed_out = True
                print(f"  ! {script.name}: timeout after {timeout_s:.0f} s, stopping it", flush=True)
                _kill_group(proc.pid, signal.SIGTERM)
                killer = threading.Timer(5.0, lambda: _kill_group(proc.pid))
                killer.start()
            time.sleep(0.2)
    except BaseException:  # Ctrl-C / SIGTERM of run_all: don't leave the bench running
        _kill_group(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            proc.wait()
        raise
    if killer is not None:
        killer.cancel()
    proc.returncode = os.waitstatus_to_exitcode(status)
    reader.join(timeout=5.0)
    wall = time.monotonic() - t0
    results = [r for r in (parse_result_line(ln) for ln in lines) if r is not None]
    malformed = sum(1 for ln in lines if ln.lstrip().startswith("BENCH_RESULT") and parse_result_line(ln) is None)
    return {
        "bench": script.stem, "script": os.path.relpath(script, ROOT), "cmd": cmd[1:], "returncode": proc.returncode,
        "timed_out": timed_out, "wall_s": wall, "peak_rss_max_process_mb": ru.ru_maxrss / 1024.0,
        "peak_rss_tree_mb": peak_tree / (1024.0 * 1024.0), "machine_readable": bool(results), "results": results,
        "malformed_result_lines": malformed, "loadavg_1min_before": load_before, "loadavg_1min_after": os.getloadavg()[0],
        "output": lines,
    }


def _kill_group(pgid: int, sig: int = signal.SIGKILL) -> None:
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:
        pass


def rows_of(run: dict) -> list[dict]:
    """Flat table rows: every result, plus wall time, peak memory and exit status."""
    rows = []
    for b in run["benches"]:
        name = b["bench"]
        if not b["results"]:
            rows.append({"bench": name, "metric": "(no BENCH_RESULT lines)", "value": None, "unit": "",
                         "note": "see the log for its output"})
        for r in b["results"]:
            rows.append({"bench": name, **{k: r.get(k) for k in ("metric", "value", "unit", "note")}})
        rows.append({"bench": name, "metric": "wall_time", "value": b["wall_s"], "unit": "s", "note": ""})
        rows.append({"bench": name, "metric": "peak_rss_max_process", "value": b["peak_rss_max_process_mb"],
                     "unit": "MB", "note": "largest single process (ru_maxrss)"})
        rows.append({"bench": name, "metric": "peak_rss_tree", "value": b["peak_rss_tree_mb"], "unit": "MB",
                     "note": "sum over the process tree, sampled"})
        if b.get("malformed_result_lines"):
            rows.append({"bench": name, "metric": "malformed_BENCH_RESULT_lines", "value": b["malformed_result_lines"],
                         "unit": "lines", "note": "not JSON with metric and value"})
        if b["returncode"] != 0:
            rows.append({"bench": name, "metric": "exit_status", "value": b["returncode"], "unit": "",
                         "note": "timeout" if b["timed_out"] else "nonzero exit"})
    return rows


def fmt_value(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if v != 0 and (abs(v) >= 1e6 or abs(v) < 1e-3):
            return f"{v:.3e}"
        if float(v).is_integer() and abs(v) < 1e6:
            return f"{int(v)}"
        return f"{v:.3f}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def print_table(rows: list[dict]) -> None:
    wb = max([5] + [len(r["bench"]) for r in rows])
    wm = max([6] + [len(r["metric"]) for r in rows])
    print(f"{'bench':{wb}s}  {'metric':{wm}s}  {'value':>12s}  unit")
    print(f"{'-' * wb}  {'-' * wm}  {'-' * 12}  ----")
    prev = None
    for r in rows:
        b = r["bench"] if r["bench"] != prev else ""
        prev = r["bench"]
        print(f"{b:{wb}s}  {r['metric']:{wm}s}  {fmt_value(r['value']):>12s}  {r['unit']}")


def print_compare(new_rows: list[dict], old_path: Path) -> None:
    old = json.loads(old_path.read_text())
    old_map = {(r["bench"], r["metric"]): r for r in old.get("rows") or rows_of(old)}
    print(f"\ncompared with {old_path} ({old.get('timestamp', '?')}): ratio = new / old")
    wb = max([5] + [len(r["bench"]) for r in new_rows])
    wm = max([6] + [len(r["metric"]) for r in new_rows])
    print(f"{'bench':{wb}s}  {'metric':{wm}s}  {'old':>12s}  {'new':>12s}  {'ratio':>8s}  unit")
    seen = set()
    for r in new_rows:
        key = (r["bench"], r["metric"])
        seen.add(key)
        o = old_map.get(key)
        ov = o["value"] if o else None
        nv = r["value"]
        ratio = "-"
        if isinstance(ov, (int, float)) and isinstance(nv, (int, float)):
            ratio = f"{nv / ov:.3f}" if ov != 0 else ("1.000" if nv == 0 else "inf")
        print(f"{r['bench']:{wb}s}  {r['metric']:{wm}s}  {fmt_value(ov) if o else '(absent)':>12s}  "
              f"{fmt_value(nv):>12s}  {ratio:>8s}  {r['unit']}")
    for key, o in old_map.items():
        if key not in seen:
            print(f"{key[0]:{wb}s}  {key[1]:{wm}s}  {fmt_value(o['value']):>12s}  {'(absent)':>12s}  {'-':>8s}  {o.get('unit', '')}")


def _sigterm(_signum, _frame):
    raise KeyboardInterrupt


def main() -> int:
    signal.signal(signal.SIGTERM, _sigterm)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="pass --quick to the benches that accept it")
    ap.add_argument("--only", default="", help="comma-separated substrings of bench names (e.g. replay,latency)")
    ap.add_argument("--soak", type=float, default=None, metavar="MINUTES", help="also run bench/soak.py --minutes MINUTES")
    ap.add_argument("--json", default=None, help="results file (default out/bench/results-<timestamp>.json)")
    ap.add_argument("--compare", default=None, metavar="OLD.json", help="print new/old ratios against a stored run")
    ap.add_argument("--load", default=None, metavar="NEW.json", help="don't run: take the results from this file")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per-bench timeout (s)")
    ap.add_argument("--quiet", action="store_true", help="don't stream the benches' output")
    args = ap.parse_args()

    if args.load:
        run = json.loads(Path(args.load).read_text())
        rows = run.get("rows") or rows_of(run)
        print_table(rows)
        if args.compare:
            print_compare(rows, Path(args.compare))
        return 0

    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    json_path = Path(args.json) if args.json else ROOT / "out" / "bench" / f"results-{stamp}.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    log_path = json_path.with_suffix(".log")
    only = [o.strip() for o in args.only.split(",") if o.strip()]
    scripts = discover(only)
    jobs = [(s, ["--quick"] if args.quick and supports_quick(s) else []) for s in scripts]
    if args.soak is not None:
        jobs.append((HERE / "soak.py", ["--minutes", f"{args.soak:g}"]))
    if not jobs:
        print(f"no bench matches --only {args.only!r}", file=sys.stderr)
        return 2
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    print(f"running {len(jobs)} bench(es){' (quick)' if args.quick else ''}; load average {os.getloadavg()[0]:.2f}, "
          f"{os.cpu_count()} CPUs; results -> {json_path}", flush=True)
    benches = []
    for script, extra in jobs:
        note = "" if not args.quick or extra else " (no --quick option: full run)"
        print(f"\n== {script.name} {' '.join(extra)}{note}", flush=True)
        b = run_one(script, extra, args.timeout, not args.quiet, env)
        b["quick_passed"] = "--quick" in extra
        print(f"== {script.name}: exit {b['returncode']}, {b['wall_s']:.1f} s, {len(b['results'])} results, "
              f"peak RSS {b['peak_rss_max_process_mb']:.0f} MB (tree {b['peak_rss_tree_mb']:.0f} MB), "
              f"load average {b['loadavg_1min_before']:.1f} -> {b['loadavg_1min_after']:.1f}", flush=True)
        benches.append(b)

    run = {"timestamp": stamp, "host": platform.node(), "python": sys.version.split()[0], "cpus": os.cpu_count(),
           "loadavg_at_start": os.getloadavg(), "argv": sys.argv[1:], "quick": args.quick,
           "benches": [{k: v for k, v in b.items() if k != "output"} | {"stdout_tail": b["output"][-TAIL_LINES:]}
                       for b in benches]}
    run["rows"] = rows_of(run)
    json_path.write_text(json.dumps(run, indent=1))
    with open(log_path, "w") as log:
        for b in benches:
            log.write(f"===== {b['bench']}  cmd: {' '.join(b['cmd'])}  exit {b['returncode']}  {b['wall_s']:.1f} s\n")
            if not b["machine_readable"]:
                log.write(f"(no BENCH_RESULT lines; last {TAIL_LINES} lines of its output:)\n")
                log.write("\n".join(b["output"][-TAIL_LINES:]) + "\n")
            else:
                log.write("\n".join(b["output"]) + "\n")
            log.write("\n")

    print()
    print_table(run["rows"])
    silent = [b["bench"] for b in benches if not b["machine_readable"]]
    if silent:
        print(f"\nno machine-readable results (BENCH_RESULT lines) from: {', '.join(silent)}; "
              f"their output tail is in {log_path}")
    failed = [f"{b['bench']} ({'timeout' if b['timed_out'] else 'exit ' + str(b['returncode'])})"
              for b in benches if b["returncode"] != 0]
    if failed:
        print(f"failed: {', '.join(failed)}")
    print(f"\nresults: {json_path}\nlog:     {log_path}")
    if args.compare:
        print_compare(run["rows"], Path(args.compare))
    return 1 if failed else 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except KeyboardInterrupt:
        print("\ninterrupted: the running bench was stopped; no results written", file=sys.stderr)
        raise SystemExit(130) from None
