"""Support detection against the frame rate: footprints of one take at several rates, side by side.

    .venv/bin/python bench/bench_support_rates.py [--clip modern] [--steps 1,2,4] [--seconds 8] [--resample 100]
        [--support-motion-cutoff-hz 5]   (support_phases.SupportOptions.motion_cutoff_hz; default: the option's)

The take is subsampled (``MocapMotion.every``: 120 Hz -> 60, 30 Hz for the CMU modern dance) and,
with ``--resample``, also resampled like the pipeline (kinematic_mapping.resample_actor). Per rate:
each foot's stances in seconds, then the event mismatch to the first rate: for every lift-off and
touch-down of the first rate the distance (s) to the nearest same-kind event of the other rate, and
the stances that have no counterpart. Prints BENCH_RESULT lines for bench/run_all.py.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402
from bench_real_clips import add_support_args, clip_sources, kinematic_options  # noqa: E402


def stances_s(source, step: int, resample_hz: float | None, seconds: float | None, options):
    """Per foot the (start, end) times in s of the detected stances, and the take's rate."""
    from retarget_ros.human_skeleton import HumanLandmarks
    from retarget_ros.kinematic_mapping import extract_actor, resample_actor
    from retarget_ros.pipeline import load_clip_motion
    from retarget_ros.support_phases import detect_support, runs

    motion = load_clip_motion(source, 0.0, seconds)
    if step > 1:
        motion = motion.every(step)
    lower, upper, take_rate = extract_actor(HumanLandmarks.from_motion(motion))
    rate = take_rate
    if resample_hz:
        lower, _, _ = resample_actor(lower, upper, np.zeros((len(lower.pelvis_pos), 2)), rate, resample_hz)
        rate = float(resample_hz)
    sup = detect_support(lower.sole_pos, lower.foot_R, rate, options, contact_points=lower.contact_points)
    return {f: [(a / rate, (b + 1) / rate) for a, b in runs(c)] for f, c in sup.contact.items()}, take_rate


def event_mismatch(ref: list[tuple[float, float]], other: list[tuple[float, float]], t_end: float) -> float:
    """Largest distance (s) from an event of ``ref`` to the nearest same-kind event of ``other``
    (clip ends are not events)."""
    worst = 0.0
    for k in (0, 1):
        mine = [iv[k] for iv in ref if 1e-9 < iv[k] < t_end - 1e-6]
        theirs = np.array([iv[k] for iv in other if 1e-9 < iv[k] < t_end - 1e-6])
        for t in mine:
            worst = max(worst, float(np.min(np.abs(theirs - t))) if theirs.size else t_end)
    return worst


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clip", default="modern")
    ap.add_argument("--steps", default="1,2,4")
    ap.add_argument("--seconds", type=float, default=None, help="first seconds of the take only")
    ap.add_argument("--resample", type=float, default=None, help="then resample to this rate (the pipeline: 100)")
    add_support_args(ap)
    args = ap.parse_args()
    source = clip_sources()[args.clip]
    options = kinematic_options(args).support
    results = []
    for step in (int(s) for s in args.steps.split(",")):
        st, rate = stances_s(source, step, args.resample, args.seconds, options)
        results.append((step, rate, st))
    t_end = min(max(b for iv in st.values() for _, b in iv) for _, _, st in results)
    via = f" -> {args.resample:g} Hz" if args.resample else ""
    for foot in ("left", "right"):
        print(f"\n{args.clip}, {foot} foot stances (s):")
        for step, rate, st in results:
            print(f"  {rate:g} Hz{via}, {len(st[foot])}: " + " ".join(f"{a:.2f}-{b:.2f}" for a, b in st[foot]))
    _, rate0, ref = results[0]
    for step, rate, st in results[1:]:
        for foot in ("left", "right"):
            d = max(event_mismatch(ref[foot], st[foot], t_end), event_mismatch(st[foot], ref[foot], t_end))
            n = len(st[foot]) - len(ref[foot])
            print(f"{foot} at {rate:g} Hz vs {rate0:g} Hz: {len(st[foot])} vs {len(ref[foot])} stances, "
                  f"largest event mismatch {1e3 * d:.0f} ms")
            note = f"{args.clip}, {foot}, {rate:g} vs {rate0:g} Hz{via}"
            tag = f"{args.clip}_{foot}_{rate:g}hz" + (f"_via{args.resample:g}" if args.resample else "")
            report(f"support_rate_{tag}_event_mismatch", 1e3 * d, "ms", note)
            report(f"support_rate_{tag}_stance_count_diff", n, "stances", note)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
