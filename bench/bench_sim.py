"""Real-time factor of SimRobot + BalanceController in one process (no ROS).

    .venv/bin/python bench/bench_sim.py [--robot g1] [--seconds 3]

Per control tick: ``cmd, dbg = controller.update(t, state); sim.step(cmd, dbg['joint_velocity_cmd']);
state = sim.state()`` - the same calls the ROS bridge/controller nodes make. Prints the real-time
factor (simulated s / wall s) and the per-tick cost split, at 200 Hz and 500 Hz control rates.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from retarget_ros.balance import BalanceController  # noqa: E402
from retarget_ros.perform import synthetic_sway_motion  # noqa: E402
from retarget_ros.robot_model import RobotModel  # noqa: E402
from retarget_ros.sim import SimRobot  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402


def bench(robot, motion, rate: float, seconds: float, controllers_on: bool = True) -> dict:
    sim = SimRobot(robot, rate)
    en = {k: controllers_on for k in ("pelvis_zmp", "orientation", "foot_impedance")}
    ctrl = BalanceController(robot, motion, None, en)
    st = sim.reset(motion.q_full(0))
    n = int(seconds * rate)
    dt = 1.0 / rate
    t_ctrl = t_step = t_state = 0.0
    w0 = time.perf_counter()
    for k in range(n):
        a = time.perf_counter()
        cmd, dbg = ctrl.update(k * dt, st, dt)
        b = time.perf_counter()
        sim.step(cmd, dbg["joint_velocity_cmd"])
        c = time.perf_counter()
        st = sim.state()
        d = time.perf_counter()
        t_ctrl += b - a
        t_step += c - b
        t_state += d - c
    wall = time.perf_counter() - w0
    return {"rate": rate, "substeps": sim.n_substeps, "rtf": n * dt / wall, "us_ctrl": 1e6 * t_ctrl / n,
            "us_step": 1e6 * t_step / n, "us_state": 1e6 * t_state / n, "fell": st.fallen}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    robot = RobotModel.load(args.robot)
    motion = synthetic_sway_motion(robot, duration_s=args.seconds, amplitude=0.03)
    print(f"{robot.name}: sway clip {args.seconds:.1f} s, one process, physics dt <= 2 ms")
    for on in (True, False):
        for rate in (200.0, 500.0):
            r = bench(robot, motion, rate, args.seconds, on)
            print(f"  {int(rate):3d} Hz ({r['substeps']} substep(s)), controllers {'on ' if on else 'off'}: RTF {r['rtf']:5.1f}  "
                  f"per tick: controller {r['us_ctrl']:6.0f} us, sim.step {r['us_step']:5.0f} us, sim.state {r['us_state']:4.0f} us"
                  + ("  FELL" if r["fell"] else ""))
            report(f"sim_rtf_{int(rate)}hz_controllers_{'on' if on else 'off'}", r["rtf"], "x", "one process")


if __name__ == "__main__":
    main()
