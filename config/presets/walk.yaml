# Walk preset (issue 7): kinematic options and controller switches for gait clips (FunctionalWalk),
# selected per clip (`retarget-ros convert --preset walk`, PipelineOptions(preset="walk")) because
# they cost the dances. Fall times of FunctionalWalk (3.65 s), controllers on, median over control
# rates 200/250/333 Hz (the walk is chaotic: single runs move by +-0.5 s):
#   no preset:                                   G1 0.68 s, Talos 0.72 s
#   lower_body only (heel rise, lift, clearance): G1 1.02 s, Talos 1.45 s
#   + balance.enabled.swing_guard (= the preset): G1 1.17 s, Talos 2.21 s
#   (bench_real_clips --preset walk, 200 Hz only: G1 1.18 s, Talos 2.21 s; controllers off G1 2.35 s,
#   Talos 2.08 s: on G1 the controllers still shorten the walk)
# Costs: the lower_body options took the Talos demo clip from 99.5 to 90.7 % measured ZMP inside
# (swing_clearance_m) and made the G1 modern dance fall at 2.27 s instead of 5.71 s (heel_rise_s);
# swing_guard alone on every clip: Talos demo clip ZMP RMS 46 -> 59 mm, others within noise.
/**:
  ros__parameters:
    lower_body:           # retarget_ros.lower_body.LowerBodyOptions fields
      heel_rise_s: 0.15
      swing_lift_sunk_soles: true
      swing_clearance_m: 0.08
    balance:              # merged over config/controllers/default.yaml
      enabled:
        swing_guard: true
