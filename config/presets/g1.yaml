# G1 preset (`--preset g1`, PipelineOptions(preset="g1")): the walk preset with the dynamic mapping's
# second pass kept; measured better for the Unitree G1 on every clip, but at about 0.6 x the conversion
# speed (bench_pipeline: 120 Hz kin+dyn 1232 -> 736 frames/s, under issue 5's 1000), hence not the
# G1's default. Measured at commit 81e6c71 against no preset (bench_real_clips.py --robots g1
# --control-rates 200,250,333 --preset g1; median fall time, controllers on; planned multibody ZMP
# inside at 100 Hz, and its mean over 90-120 Hz from bench_plan_rates):
#   demo clip        no fall, 99.9 % measured inside, 27 mm RMS -> 100.0 %, 20 mm (./run demo --preset g1
#                    too); planned 99.4 -> 99.6 %
#   modern dance     falls 6.44 -> 7.37 s; planned 95.5 -> 93.3 % (mean 89.8 -> 90.9 %)
#   salsa            falls 1.98 -> 2.41 s; planned 71.1 -> 78.8 % (mean 69.7 -> 75.4 %)
#   FunctionalWalk   falls 0.74 s -> no fall at 250 and 333 Hz (3.47 s at 200 Hz; --preset walk, one
#                    dynamic pass, walks to the end at every rate); planned 99.5 % (mean 96.3 -> 99.8 %)
# Costs besides the speed: shorter strides than the scaled actor's (pelvis RMS salsa 122 -> 149 mm,
# walk 54 -> 91 mm). Stance soles stay within 5 mm (bench_kinematic_limits: salsa 1.0, modern 0.4,
# walk 0.0 mm). On the Talos the same set costs the demo clip (95.1 % inside) and the salsa's stance
# bound (10 mm).
/**:
  ros__parameters:
    extends: walk         # its lower-body options and balance gains (config/presets/walk.yaml)
    dynamic:
      second_pass_below: 0.99  # DynamicOptions' default: the strong-feedback second pass where a plan is below 99 %
