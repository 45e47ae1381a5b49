# Simplified human model (Kim et al. Sec. II): anthropometric defaults.
# de Leva (1996) segment masses (mean of male and female tables) turned into equivalent
# cylinders/spheres/boxes at 10 parameters in the paper's order; density 1050 kg/m^3; radii scale as sqrt(mass/height).
# Use with HumanModelParams.rescaled(height, mass) for another subject (scale stays 1).
/**:
  ros__parameters:
    human_model:
      calf_radius: 0.047157
      thigh_radius: 0.087822
      pelvis_radius: 0.123417
      trunk_radius: 0.121496
      neck_radius: 0.053411
      upper_arm_radius: 0.044618
      forearm_radius: 0.034434
      hand_radius: 0.045324
      head_radius: 0.095753
      foot_height: 0.037627
      param_order: [calf_radius, thigh_radius, pelvis_radius, trunk_radius, neck_radius, upper_arm_radius, forearm_radius,
        hand_radius, head_radius, foot_height]
      b: [0.047157, 0.087822, 0.123417, 0.121496, 0.053411, 0.044618, 0.034434, 0.045324, 0.095753, 0.037627]
      b_default: [0.047157, 0.087822, 0.123417, 0.121496, 0.053411, 0.044618, 0.034434, 0.045324, 0.095753, 0.037627]
      scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      mass_kg: 70.0
      height_m: 1.75
      source: anthropometric defaults (de Leva 1996)
      marker_set: any
