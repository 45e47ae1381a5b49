"""``retarget-ros``: the one user command. Each subcommand imports only what it needs."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .errors import RetargetError


# --- graph -----------------------------------------------------------------------------------

def cmd_graph(args) -> int:
    from .graph_spec import graph_nodes
    from . import stop_request
    from .orchestrator import Graph, NodeDied

    nodes = graph_nodes(args.nodes.split(",") if args.nodes else None, source=args.source, robot=args.robot)
    # With the player in the graph its /clock is the graph's time, unless told otherwise.
    sim_time = args.use_sim_time if args.use_sim_time is not None else any(n.name == "mocap_player" for n in nodes)
    graph = Graph(nodes, domain_id=args.domain_id, use_sim_time=sim_time, log_dir=args.log_dir)
    stop_request.install()
    print(f"starting {len(nodes)} nodes on ROS domain {graph.domain_id} (localhost only): "
          f"{', '.join(n.name for n in nodes)}", flush=True)
    from .tools.graph_probe import GraphProbe

    probe = None
    try:
        graph.start()
        probe = GraphProbe(graph.domain_id, name="retarget_orchestrator")
        t0 = time.monotonic()
        graph.wait_ready(timeout=args.ready_timeout, probe=probe)
        print(f"all nodes discoverable after {time.monotonic() - t0:.2f} s", flush=True)
        ended: list[str] = []
        if "mocap_player" in graph.procs:
            from retarget_msgs.msg import ClipInfo

            probe.watch_clip_events("/mocap/clip", lambda m: ended.append(m.clip_id) if m.event == ClipInfo.EVENT_END else None)
            print(probe.call_trigger("/mocap_player/start"), flush=True)
        until = {"clip-end": lambda: bool(ended), "forever": lambda: False}[args.until]
        graph.wait(until=until, timeout=args.timeout)
        print("graph finished", flush=True)
        return 0
    except NodeDied as exc:
        print(f"error: {exc}; stopping the graph", file=sys.stderr, flush=True)
        return 3
    except (RuntimeError, TimeoutError) as exc:
        # A node that died mid-request shows up first as a failed call: name the node, not the call.
        died = graph.failure_within(2.0)
        if died is not None:
            print(f"error: {died}; stopping the graph", file=sys.stderr, flush=True)
            return 3
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 4
    except KeyboardInterrupt:
        print("interrupted: stopping the graph", file=sys.stderr, flush=True)
        return 130
    finally:
        if probe is not None:
            probe.close(destroy_participant=not graph.killed_nodes())
        codes = graph.stop()
        print("stopped: " + ", ".join(f"{n} ({_exit_text(c)})" for n, c in codes.items()), flush=True)
        if graph.slow_stops():
            print(f"slow to stop: {graph.slow_stops()}", flush=True)


def _exit_text(code: int) -> str:
    from .orchestrator import describe_exit

    return describe_exit(code)


# --- mocap import ----------------------------------------------------------------------------

def cmd_import(args) -> int:
    from .importers import load_motion
    from .ros.bag_export import write_motion_bag

    t0 = time.monotonic()
    motion = load_motion(args.file, units=args.units, up_axis=args.up_axis, mass_kg=args.mass, height_m=args.height)
    if args.start or args.end:
        a = int(round((args.start or 0.0) * motion.rate_hz))
        b = int(round(args.end * motion.rate_hz)) if args.end else motion.frame_count
        motion = motion.slice(a, b)
    if args.every > 1:
        motion = motion.every(args.every)
    out = write_motion_bag(motion, args.output, clip_id=args.clip_id or Path(args.file).stem, storage=args.storage)
    print(f"{args.file}: {motion.frame_count} frames at {motion.rate_hz:g} Hz, {len(motion.point_names)} points, "
          f"{len(motion.force_plates)} force plates -> {out} ({time.monotonic() - t0:.1f} s)")
    for name, spans in motion.gaps.items():
        print(f"  gap left unfilled: {name} frames " + ", ".join(f"{a}-{b}" for a, b in spans))
    return 0


# --- parser ----------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="retarget-ros", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    g = sub.add_parser("graph", help="start nodes of the graph as separate processes")
    g.add_argument("--nodes", help="comma-separated node names (default: all six)")
    g.add_argument("--source", help="bag or mocap file for the player")
    g.add_argument("--robot", default="g1")
    g.add_argument("--domain-id", type=int, default=None)
    g.add_argument("--use-sim-time", action=argparse.BooleanOptionalAction, default=None,
                   help="nodes follow /clock (default: on when the mocap player is in the graph)")
    g.add_argument("--until", choices=["clip-end", "forever"], default="clip-end")
    g.add_argument("--timeout", type=float, default=None)
    g.add_argument("--ready-timeout", type=float, default=30.0)
    g.add_argument("--log-dir")
    g.set_defaults(func=cmd_graph)

    i = sub.add_parser("import", help="import a mocap file (.c3d, .bvh, .amc) into an mcap bag")
    i.add_argument("file")
    i.add_argument("-o", "--output", required=True)
    i.add_argument("--units", choices=["m", "mm", "cm", "in"], help="override the file's length unit")
    i.add_argument("--up-axis", choices=["x", "y", "z"], help="override the file's up axis")
    i.add_argument("--mass", type=float, help="subject mass (kg)")
    i.add_argument("--height", type=float, help="subject height (m)")
    i.add_argument("--start", type=float, help="trim: first second")
    i.add_argument("--end", type=float, help="trim: last second")
    i.add_argument("--every", type=int, default=1, help="keep every Nth frame")
    i.add_argument("--clip-id")
    i.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    i.set_defaults(func=cmd_import)

    for module in ("topic", "bag"):
        try:
            mod = __import__(f"retarget_ros.tools.{module}", fromlist=["add_parser"])
            mod.add_parser(sub)
        except ImportError:
            pass
    from . import cli_commands

    cli_commands.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .tools.graph_probe import exit_if_abandoned

    args = build_parser().parse_args(argv)
    try:
        code = int(args.func(args) or 0)
    except RetargetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        code = 130
    exit_if_abandoned(code)  # a node was killed: see GraphProbe.close
    return code


if __name__ == "__main__":
    raise SystemExit(main())
