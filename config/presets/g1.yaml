# G1 preset (`--preset g1`, PipelineOptions(preset="g1")): the walk preset's lower-body options and balance
# gains with the dynamic mapping's second pass kept, measured better for the Unitree G1 on every clip, but
# at about 0.6 x the conversion speed (bench_pipeline: 120 Hz kin+dyn 1232 -> 736 frames/s, under issue 5's
# 1000), hence not the G1's default. Measured at commit 81e6c71, G1, against no preset
# (bench_real_clips.py --robots g1 --control-rates 200,250,333 --preset g1; median fall time with the
# controllers on, and the planned multibody ZMP inside at 100 Hz):
#   demo clip        no fall 99.9 % measured inside, ZMP RMS 27 mm -> no fall 100.0 %, 20 mm (through the
#                    six nodes, ./run demo --preset g1: 100 %, 20 mm); planned 99.4 -> 99.6 %
#   modern dance     falls 6.44 -> 7.37 s; planned 95.5 -> 93.3 % (mean over 90-120 Hz 89.8 -> 90.9 %)
#   salsa            falls 1.98 -> 2.41 s; planned 71.1 -> 78.8 % (mean 69.7 -> 75.4 %)
#   FunctionalWalk   falls 0.74 s -> no fall at 250 and 333 Hz (3.47 s at 200 Hz); planned 99.5 -> 99.5 %
#                    (mean 96.3 -> 99.8 %); `--preset walk` (one dynamic pass) walks to the end at every rate
# The planned means: bench_plan_rates.py --against . --options '{"lower": {...the four below}}'.
# Costs besides the speed: the shorter strides take the robot further from the scaled actor's path
# (pelvis RMS salsa 122 -> 149 mm, FunctionalWalk 54 -> 91 mm). Every stance sole stays within 5 mm of
# its footprint (bench_kinematic_limits: salsa 1.0, modern 0.4, walk 0.0 mm; measured at the toe edge
# where the heel is raised). On the Talos the same set costs the demo clip (95.1 % measured inside) and
# the stance bound on the salsa (10 mm).
/**:
  ros__parameters:
    lower_body:           # retarget_ros.lower_body.LowerBodyOptions fields (the module doc's "better together")
      heel_rise_s: 0.15
      swing_lift_sunk_soles: true
      swing_clearance_m: 0.08
      max_step_forward: 0.5
    balance:              # merged over config/controllers/default.yaml (see config/presets/walk.yaml for each)
      pelvis_source: odometry
      enabled:
        swing_guard: true
        step_adjust: true
      pelvis_zmp:
        zmp_ramp_s: 0.25
      foot_impedance:
        rotational: true
        stance_rotational: true
        swing_stiffness: 30000.0
        swing_damping: 1500.0
