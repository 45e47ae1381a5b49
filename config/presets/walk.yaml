# Walk preset (issue 7): mapping options and controller switches for gait clips (FunctionalWalk),
# selected per clip (`retarget-ros convert --preset walk`, PipelineOptions(preset="walk")) because
# they cost the dances. Fall times of FunctionalWalk (3.65 s), controllers on, median over control
# rates 200/250/333 Hz (the walk is chaotic: single runs move by +-0.5 s):
#   no preset:                                   G1 0.68 s, Talos 0.72 s
#   lower_body only (heel rise, lift, clearance): G1 1.02 s, Talos 1.45 s
#   + balance.enabled.swing_guard (= the preset): G1 1.17 s, Talos 2.21 s
#   + pelvis_zmp.zmp_ramp_s 0.25 and foot_impedance.rotational (issue 7, walk2): median over 7 rates
#   200/215/225/240/250/285/333 Hz, before -> after: G1 1.18 -> 2.30 s (one rate no fall), Talos
#   2.03 -> 2.47 s (every rate >= 2.23 s; before 1.94..3.23 s). Alone: ramp G1 2.02 s, Talos 1.93 s;
#   rotational G1 1.15 s, Talos 1.90 s: the two together. The fall time (base height) lags the loss
#   of balance: the sim CoM first 10 cm off the planned one (200/250/333 Hz) went G1 0.71/0.69/0.69 s
#   -> never/1.52/2.55 s, Talos 0.84/0.76/0.87 -> 1.61/2.05/1.66 s. The ramp: a clip entered mid-stride has no
#   settle hold, the first contacts' ZMP readings saturated the ZMP term (pelvis 23 mm forward in
#   0.1 s on G1, the robot left the first double support too fast and tipped on the stance toe).
#   The rotational landing compliance lets a landing sole pitch/roll to its ankle torque instead of
#   landing on an edge. Other variants measured (5 rates, with the ramp): pelvis-term ramp, max_speed
#   0.1, orientation kP 0.6, landing feedback for the feet down at the first tick, edge_margin
#   10/20 mm zmp_off: all worse or within noise.
#   (bench_real_clips --preset walk, 200 Hz only, before: G1 1.18 s, Talos 2.21 s; controllers off G1
#   2.35 s, Talos 2.08 s: on G1 the controllers still shortened the walk)
#   + foot_impedance.stance_rotational (the stance ankle yields to its torque error against the
#   planned CoP; in single support the Talos sole rocked on its toe edge at ~28 Hz): median over 7
#   rates 200/215/240/250/285/333/400 Hz, G1 2.30 -> 2.45 s, Talos 2.47 -> 2.96 s. On every clip it
#   costs Talos (demo clip measured inside 99.5 -> 89.3 %, modern dance falls at 3.87 s instead of
#   6.12 s; G1 demo 99.8 -> 100 %), hence only here.
# Costs: the lower_body options took the Talos demo clip from 99.5 to 90.7 % measured ZMP inside
# (swing_clearance_m) and made the G1 modern dance fall at 2.27 s instead of 5.71 s (heel_rise_s);
# swing_guard alone on every clip: Talos demo clip ZMP RMS 46 -> 59 mm, others within noise.
/**:
  ros__parameters:
    lower_body:           # retarget_ros.lower_body.LowerBodyOptions fields
      heel_rise_s: 0.15
      swing_lift_sunk_soles: true
      swing_clearance_m: 0.08
      # shorter strides than the scaled actor's (a footprint at most 0.5 leg length ahead of the
      # other, default 0.9): on flat feet the trailing knee straightened at the end of each stance
      # and reversed at lift-off. Median fall time over 200/225/250/285/333 Hz G1 2.46 -> 3.16 s
      # (one rate no fall), Talos 3.06 -> 3.11 s (every rate >= 2.98 s); planned inside G1 89.3 ->
      # 96.7 %, Talos 97.8 -> 97.3 %; pelvis RMS to the scaled actor G1 66 -> 89 mm (0.4: G1 3.39 s,
      # Talos 3.03 s over 200/250/333 Hz; 0.7: G1 1.81 s, Talos 2.48 s)
      max_step_forward: 0.5
    dynamic:              # retarget_ros.dynamic_mapping.DynamicOptions fields
      # the strong-feedback second pass plans FunctionalWalk better (multibody ZMP inside G1 89.3 ->
      # 95.1 %, Talos 97.8 -> 99.7 %, with this preset) but the walk performs worse with it: median fall
      # time over 200/250/333 Hz G1 2.57 -> 2.04 s, Talos 3.21 -> 2.72 s (its CoM kinks that cancel the
      # planned knee-reversal spikes are not what a PD-tracked knee does)
      second_pass_below: null
    balance:              # merged over config/controllers/default.yaml
      # legged odometry for the pelvis estimate, and capture-point foot placement
      # (balance/step_adjust.py): with the pelvis estimated from the planned footholds the G1
      # drifted sideways on its 5 cm sole edge and fell at 2.9-3.5 s; with the simulator's true
      # pelvis it walked to the end at every rate (a diagnostic, not a sensor). With these two the
      # G1 walks FunctionalWalk to the end at all 10 control rates measured (200, 210, 225, 240,
      # 250, 270, 285, 300, 333, 400 Hz; measured ZMP inside 90-93 %); odometry alone: 8 of 10,
      # falls at 3.58 / 3.62 s. Talos: no fall at 3 of 5 rates (250, 285, 333 Hz; falls at 2.88 and
      # 3.04 s), was none (median fall 3.11 s). Lateral-only steps: G1 10 of 10 at 80-86 % inside,
      # Talos 1 of 5.
      # These gains are tuned on the simulator's default (stale) measurements (sim param
      # consistent_measurements off, retarget_ros/sim/mujoco_robot.py). With it on, this preset at
      # 200/225/250/285/333 Hz (fall time, "-" no fall; measured ZMP inside at 200 Hz): G1
      # -/-/-/3.47/3.54 s (68 %), Talos 2.42/2.96/3.34/2.62/2.48 s (47 %), against off G1 -/-/-/-/-
      # (90 %), Talos 3.04/2.88/-/-/- s (38 %). Re-tuned for it on (foot_impedance rot_damping 60,
      # max_angle 0.06, pelvis_zmp zmp_ramp_s 0.4, step_adjust gain 0.9): G1 -/-/-/-/- (89 %), Talos
      # -/-/-/-/- (84 %); over 20 rates (200-400 Hz) no fall G1 18/20, Talos 18/20, against this
      # preset off G1 19/20, Talos 7/20. Not adopted: with it on the default gains fail the sway and
      # push tests (test_balance; the fresh foot force readings, ~50-65 N RMS off the stale ones).
      # Reproduce: bench/bench_real_clips.py --clips walk --preset walk --control-rates
      #   200,225,250,285,333 [--consistent-measurements on]; the re-tuned set:
      #   bench/sweep_walk_gains.py --consistent-measurements on --variant 'retuned={"foot_impedance":
      #   {"rot_damping": 60.0, "max_angle": 0.06}, "pelvis_zmp": {"zmp_ramp_s": 0.4}, "step_adjust": {"gain": 0.9}}'
      pelvis_source: odometry
      enabled:
        swing_guard: true
        step_adjust: true
      pelvis_zmp:
        zmp_ramp_s: 0.25    # s, ZMP term ramp-in after the (moving) start
      foot_impedance:
        rotational: true    # landing sole yields in roll/pitch to its ankle torque
        stance_rotational: true  # ... and the stance sole to its torque error against the planned CoP
        swing_stiffness: 30000.0  # the landing's spring in swing too: the soft default (5000) cost the walk
        swing_damping: 1500.0     # (G1 measured inside 89.8 -> 69.6 %, a fall at 250 Hz; Talos 5 of 5 rates fall)
