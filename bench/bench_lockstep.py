"""Real-time factor of the robot bridge and the balance controller as separate processes in
lockstep (every tick: bridge -> 7 sensor messages -> controller -> command -> bridge).

Run: .venv/bin/python bench/bench_lockstep.py [--seconds 5] [--rates 200 500] [--quick]
Uses ROS domain 77, localhost discovery. Target (issue 7): at least 200 Hz control.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[200.0, 500.0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    if args.quick:
        args.seconds, args.rates = 2.0, [200.0]
    from retarget_ros.perform import synthetic_sway_motion
    from retarget_ros.robot_model import RobotModel
    from retarget_ros.tools.performance import perform_in_graph

    robot = RobotModel.load(args.robot)
    motion = synthetic_sway_motion(robot, duration_s=args.seconds)
    motion.clip = "bench_sway"
    on = {"pelvis_zmp": True, "orientation": True, "foot_impedance": True}
    for rate in args.rates:
        m = perform_in_graph(motion, args.robot, on, control_rate_hz=rate, lockstep=True, domain_id=77,
                             timeout_s=300, echo_logs=False)
        sim_s = m["ticks"] / rate
        rtf = sim_s / m["wall_time_s"]
        print(f"{int(rate)} Hz lockstep, 2 processes: {m['ticks']} ticks, {sim_s:.2f} s simulated in "
              f"{m['wall_time_s']:.2f} s: RTF {rtf:.2f} ({m['ticks'] / m['wall_time_s']:.0f} ticks/s); fell={m['fell']}")
        report(f"lockstep_rtf_{int(rate)}hz", rtf, "x", f"{args.robot}, bridge + controller processes")
        report(f"lockstep_ticks_per_s_{int(rate)}hz", m["ticks"] / m["wall_time_s"], "ticks/s", "")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
