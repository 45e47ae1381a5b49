"""Repeat a graph test under CPU load and count unclean outcomes (a flaky failure needs many runs).

    .venv/bin/python bench/stress_node_kill.py [--runs 40] [--hogs 2] [--test replay]

Runs the test ``--runs`` times, each in a fresh pytest process, with ``--hogs`` busy-loop
processes loading the CPUs. Prints each failure's last assertion line and the count at the end.
``--test``:

* ``node-kill`` (default): ``test_faults.py::test_node_killed_mid_demo_is_named_and_bag_stays_readable``
  (the crash it guards against, a Fast DDS SIGSEGV in the orchestrator after a node is SIGKILLed,
  showed up about once in 20 runs on a loaded machine);
* ``replay``: ``test_end_to_end.py::test_two_replays_of_a_bag_give_the_same_plan_and_performance``
  (two replays of a bag differed under load while the kinematic mapper's preview and the clip's
  mapping shared the robot model from two threads).
"""

from __future__ import annotations

import argparse
import multiprocessing
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = {"node-kill": "test/test_faults.py::test_node_killed_mid_demo_is_named_and_bag_stays_readable",
         "replay": "test/test_end_to_end.py::test_two_replays_of_a_bag_give_the_same_plan_and_performance"}


def _hog() -> None:
    while True:
        pass


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--test", choices=sorted(TESTS), default="node-kill")
    args = ap.parse_args()
    hogs = [multiprocessing.Process(target=_hog, daemon=True) for _ in range(args.hogs)]
    for h in hogs:
        h.start()
    failed = 0
    try:
        for i in range(1, args.runs + 1):
            proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", TESTS[args.test]], cwd=ROOT,
                                  capture_output=True, text=True, timeout=300)
            if proc.returncode != 0:
                failed += 1
                lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("E ") and "assert" in ln]
                print(f"run {i}: FAILED {lines[-1] if lines else proc.stdout[-300:]}", flush=True)
            else:
                print(f"run {i}: ok", flush=True)
    finally:
        for h in hogs:
            h.kill()
    print(f"{args.test} test: {failed} of {args.runs} runs failed ({args.hogs} CPU hogs)", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
