"""Human ZMP estimator speed: streaming per-frame latency and offline throughput.

    python bench/bench_human_zmp.py [FILE]      (default: FunctionalWalk.c3d from the data folder)

Prints the per-push latency of StreamingZmpEstimator (mean, p50, p99 in microseconds) and the
offline frames/s of model_zmp (landmarks given) and of the whole from_motion + model_zmp path.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from retarget_ros.config import real_data_dir  # noqa: E402
from retarget_ros.human_model import (  # noqa: E402
    HumanModelParams, ModelGeometry, ModelKinematics, StreamingZmpEstimator, model_zmp,
)
from retarget_ros.human_skeleton import from_motion  # noqa: E402
from retarget_ros.importers import load_motion  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402


def main(argv: list[str]) -> int:
    data = real_data_dir() or Path("../shared/data")
    path = Path(argv[1]) if len(argv) > 1 else data / "forceplates" / "FunctionalWalk.c3d"
    if not path.is_file():
        print(f"SKIP: {path} not found (set RETARGET_DATA_DIR or pass a file)")
        return 0
    motion = load_motion(path)
    lm = from_motion(motion)
    params = HumanModelParams.default(lm.height_m, lm.mass_kg)
    frames = [lm.frame(i) for i in range(lm.frame_count)]

    # streaming: per push (landmark frame dict -> ZMP, CoM), 3 passes over the clip
    lat = []
    for _ in range(3):
        est = StreamingZmpEstimator(params, lm.mass_kg, rate_hz=lm.rate_hz, geometry=ModelGeometry.from_landmarks(lm))
        for i, fr in enumerate(frames):
            t0 = time.perf_counter()
            est.push(fr, i / lm.rate_hz)
            lat.append(time.perf_counter() - t0)
    lat_us = np.array(lat[lm.frame_count // 2:]) * 1e6  # drop the warm-up of the first pass
    print(f"{path.name}: {lm.frame_count} frames at {lm.rate_hz:g} Hz ({lm.marker_set})")
    print(f"streaming push: mean {lat_us.mean():.0f} us, p50 {np.percentile(lat_us, 50):.0f} us, "
          f"p99 {np.percentile(lat_us, 99):.0f} us; output latency {est.latency_frames} frames "
          f"({est.latency_s * 1000:.0f} ms)")

    report("human_zmp_streaming_push_p50", np.percentile(lat_us, 50), "us", path.name)
    report("human_zmp_streaming_push_p99", np.percentile(lat_us, 99), "us", path.name)
    # offline
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        model_zmp(lm, params.b, lm.mass_kg)
    dt = (time.perf_counter() - t0) / reps
    print(f"offline model_zmp: {lm.frame_count / dt:,.0f} frames/s ({dt * 1000:.1f} ms per clip)")
    kin = ModelKinematics(lm)
    t0 = time.perf_counter()
    for _ in range(200):
        kin.zmp(params.b)
    dt = (time.perf_counter() - t0) / 200
    print(f"ZMP for a new b (kinematics cached, as in the fit): {lm.frame_count / dt:,.0f} frames/s")
    t0 = time.perf_counter()
    for _ in range(5):
        model_zmp(from_motion(motion), params.b, lm.mass_kg)
    dt = (time.perf_counter() - t0) / 5
    print(f"offline from_motion + model_zmp: {lm.frame_count / dt:,.0f} frames/s")
    report("human_zmp_offline_fps", lm.frame_count / dt, "frames/s", "landmarks + model ZMP")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
