"""Orchestrator: starts each node of the graph as its own OS process (no ``launch`` here).

Every child gets the project's ROS network settings (localhost discovery, explicit domain id),
its parameters from config/*.yaml files, and dies with the orchestrator (PR_SET_PDEATHSIG), so
no orphan is ever left. Log lines are prefixed with the node name. The death of any required
node stops the rest and is reported by name.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from . import stop_request
from .ros_env import ros_environment

PR_SET_PDEATHSIG = 1
LOG_LINES_KEPT = 5000


@dataclass
class NodeSpec:
    """One node process: ``module`` is run as ``python -m module --ros-args ...``."""

    name: str
    module: str
    params_files: list[str] = field(default_factory=list)
    params: dict = field(default_factory=dict)
    required: bool = True  # its death stops the graph (a node may also finish with status 0)
    finishes: bool = False  # exits by itself with status 0 when its work is done

    def command(self, use_sim_time: bool) -> list[str]:
        cmd = [sys.executable, "-m", self.module, "--ros-args", "-r", f"__node:={self.name}"]
        for f in self.params_files:
            cmd += ["--params-file", str(f)]
        params = {"use_sim_time": use_sim_time, **self.params}
        for key, value in params.items():
            cmd += ["-p", f"{key}:={_param_text(value)}"]
        return cmd


def _param_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_param_text(v) for v in value) + "]"
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


def _die_with_parent() -> None:
    # Runs in the child between fork and exec: SIGTERM it when the orchestrator dies, whatever way.
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    # Its own process group: a terminal's Ctrl-C reaches the orchestrator, which stops nodes in order.
    os.setpgid(0, 0)


def describe_exit(code: int | None) -> str:
    if code is None:
        return "running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


class NodeDied(RuntimeError):
    def __init__(self, name: str, code: int):
        self.name = name
        self.code = code
        super().__init__(f"node '{name}' stopped unexpectedly ({describe_exit(code)})")


class Graph:
    """A running set of node processes."""

    def __init__(self, nodes: list[NodeSpec], domain_id: int | None = None, use_sim_time: bool = False,
                 log_dir: str | Path | None = None, echo_logs: bool = True, extra_env: dict | None = None):
        names = [n.name for n in nodes]
        if len(set(names)) != len(names):
            raise ValueError(f"node names must be unique: {names}")
        self.nodes = nodes
        self.env = ros_environment(domain_id)
        if extra_env:
            self.env.update(extra_env)
        self.domain_id = int(self.env["ROS_DOMAIN_ID"])
        self.use_sim_time = use_sim_time
        self.log_dir = Path(log_dir) if log_dir else None
        self.echo_logs = echo_logs
        self.procs: dict[str, subprocess.Popen] = {}
        # The last lines of each node (bounded: a long soak must not grow the orchestrator).
        self.logs: dict[str, deque[str]] = {n.name: deque(maxlen=LOG_LINES_KEPT) for n in nodes}
        self._log_threads: list[threading.Thread] = []
        self._event = threading.Condition()
        self._stopping = False
        self.failure: NodeDied | None = None
        self.stop_seconds: dict[str, float] = {}  # per node, SIGINT to exit (filled by stop())
        self._print_lock = threading.Lock()

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        if self.log_dir:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        for spec in self.nodes:
            proc = subprocess.Popen(
                spec.command(self.use_sim_time), env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, preexec_fn=_die_with_parent, text=True, bufsize=1,
            )
            self.procs[spec.name] = proc
            t = threading.Thread(target=self._pump, args=(spec, proc), daemon=True, name=f"log-{spec.name}")
            t.start()
            self._log_threads.append(t)

    def _pump(self, spec: NodeSpec, proc: subprocess.Popen) -> None:
        log_file = open(self.log_dir / f"{spec.name}.log", "w") if self.log_dir else None
        try:
            for line in proc.stdout:
                line = line.rstrip("\n")
                self.logs[spec.name].append(line)
                if log_file:
                    log_file.write(line + "\n")
                    log_file.flush()
                if self.echo_logs:
                    with self._print_lock:
                        print(f"[{spec.name}] {line}", flush=True)
        finally:
            if log_file:
                log_file.close()
        code = proc.wait()
        with self._event:
            finished_ok = spec.finishes and code == 0
            if not self._stopping and not finished_ok and (spec.required or code != 0) and self.failure is None:
                self.failure = NodeDied(spec.name, code)
            self._event.notify_all()

    def killed_nodes(self) -> list[str]:
        """Nodes whose process has ended by a signal (killed or crashed, not a clean exit)."""
        return [name for name, p in self.procs.items() if p.poll() is not None and p.returncode < 0]

    def pids(self) -> dict[str, int]:
        return {name: p.pid for name, p in self.procs.items()}

    def alive(self) -> dict[str, bool]:
        return {name: p.poll() is None for name, p in self.procs.items()}

    def wait_ready(self, timeout: float = 30.0, probe=None) -> None:
        """Block until every node is discoverable in the ROS graph (or raise NodeDied/TimeoutError)."""
        from .tools.graph_probe import GraphProbe

        own = probe is None
        probe = probe or GraphProbe(self.domain_id)
        try:
            deadline = time.monotonic() + timeout
            wanted = {n.name for n in self.nodes}
            while True:
                stop_request.raise_if_requested()
                self.raise_if_failed()
                missing = wanted - probe.node_names()
                if not missing:
                    return
                if time.monotonic() > deadline:
                    raise TimeoutError(f"nodes not discoverable after {timeout:.0f} s: {', '.join(sorted(missing))}")
                probe.wait_for_graph_change(0.2)
        finally:
            if own:
                probe.close()

    def failure_within(self, timeout_s: float) -> "NodeDied | None":
        """The node death recorded now or within timeout_s (woken by the exit itself)."""
        with self._event:
            self._event.wait_for(lambda: self.failure is not None, timeout=timeout_s)
            return self.failure

    def raise_if_failed(self) -> None:
        if self.failure is not None:
            raise self.failure

    def wait(self, until=None, timeout: float | None = None, poll_s: float = 0.2) -> None:
        """Wait until ``until()`` is true, a node dies (NodeDied), or timeout (TimeoutError).
        Without ``until``, waits until every 'finishes' node has exited with status 0."""
        deadline = None if timeout is None else time.monotonic() + timeout
        finishing = [n.name for n in self.nodes if n.finishes]
        with self._event:
            while True:
                stop_request.raise_if_requested()
                if self.failure is not None:
                    raise self.failure
                if until is not None and until():
                    return
                if until is None and finishing and all(self.procs[n].poll() == 0 for n in finishing):
                    return
                if until is None and not finishing and all(p.poll() is not None for p in self.procs.values()):
                    return
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    raise TimeoutError(f"graph did not finish within {timeout:.0f} s")
                # Woken at once by a node exit; the poll period only bounds how late until() is seen.
                self._event.wait(poll_s if remaining is None else min(poll_s, remaining))

    def stop(self, grace_s: float = 5.0) -> dict[str, int]:
        """SIGINT every node (reverse start order), then SIGTERM, then SIGKILL; returns exit codes.

        ``stop_seconds`` then holds each node's time from the SIGINT to its exit. A node still alive
        after the grace first gets SIGUSR1 (its threads' stacks go to its log), then SIGTERM."""
        with self._event:
            self._stopping = True
        for name in reversed(list(self.procs)):
            proc = self.procs[name]
            if proc.poll() is None:
                try:
                    proc.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    pass
        t0 = time.monotonic()
        self.stop_seconds = {}
        # SIGTERM half a second after SIGUSR1: a fatal signal sent at once would end the process
        # before its handler has written the stacks.
        escalations = [(grace_s, signal.SIGUSR1), (grace_s + 0.5, signal.SIGTERM), (grace_s + 2.5, signal.SIGKILL)]
        with self._event:
            while True:
                now = time.monotonic() - t0
                for name, proc in self.procs.items():
                    if name not in self.stop_seconds and proc.poll() is not None:
                        self.stop_seconds[name] = now
                alive = [name for name in self.procs if name not in self.stop_seconds]
                if not alive:
                    break
                if escalations and now >= escalations[0][0]:
                    sig = escalations.pop(0)[1]
                    for name in alive:
                        try:
                            self.procs[name].send_signal(sig)
                        except ProcessLookupError:
                            pass
                    continue
                # _pump notifies at each exit; the timeout only bounds the escalation's lateness
                wake = escalations[0][0] - now if escalations else 0.5
                self._event.wait(min(0.5, max(0.01, wake)))
        for t in self._log_threads:
            t.join(timeout=2.0)
        return {name: p.returncode for name, p in self.procs.items()}

    def slow_stops(self, threshold_s: float = 2.0) -> str:
        """'name 3.1 s, ...' for the nodes that took longer than threshold_s to stop ('' if none)."""
        slow = {n: s for n, s in self.stop_seconds.items() if s > threshold_s}
        return ", ".join(f"{n} {s:.1f} s" for n, s in sorted(slow.items(), key=lambda kv: -kv[1]))

    def __enter__(self) -> "Graph":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


