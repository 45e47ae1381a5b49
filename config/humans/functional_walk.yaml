# Simplified human model (Kim et al. Sec. II) fitted to the force plates of FunctionalWalk.c3d
# by retarget_ros.human_fit (Eq. 1). b in the paper's order: calf_radius, thigh_radius, pelvis_radius, trunk_radius, neck_radius, upper_arm_radius, forearm_radius, hand_radius, head_radius, foot_height (m).
# ZMP RMS on 175 plate frames: 54.0 mm (defaults) -> 48.7 mm (fitted).
/**:
  ros__parameters:
    human_model:
      calf_radius: 0.062382
      thigh_radius: 0.082027
      pelvis_radius: 0.163265
      trunk_radius: 0.111558
      neck_radius: 0.042091
      upper_arm_radius: 0.029512
      forearm_radius: 0.02583
      hand_radius: 0.03883
      head_radius: 0.077313
      foot_height: 0.036864
      param_order: [calf_radius, thigh_radius, pelvis_radius, trunk_radius, neck_radius, upper_arm_radius, forearm_radius,
        hand_radius, head_radius, foot_height]
      b: [0.062382, 0.082027, 0.163265, 0.111558, 0.042091, 0.029512, 0.02583, 0.03883, 0.077313, 0.036864]
      b_default: [0.044559, 0.082984, 0.116618, 0.114803, 0.050469, 0.04216, 0.032538, 0.043054, 0.090957, 0.034996]
      scale: [1.4, 0.9885, 1.4, 0.9717, 0.834, 0.7, 0.7939, 0.9019, 0.85, 1.0534]
      mass_kg: 60.0
      height_m: 1.68
      source: 'fit to force plates: FunctionalWalk.c3d'
      density_kg_m3: 1100.3
      marker_set: plug-in-gait
      rms_before_mm: 54.01
      rms_after_mm: 48.73
      fit_frames: 175
      cutoff_hz: 4.0
      regularization: 0.0001
      model_mass_kg: 67.036
      segment_lengths_m: {shank_l: 0.4019, shank_r: 0.3996, thigh_l: 0.3974, thigh_r: 0.4086, pelvis: 0.1579, trunk: 0.363,
        neck: 0.0756, upper_arm_l: 0.2693, upper_arm_r: 0.2693, forearm_l: 0.2437, forearm_r: 0.2437, foot_l: 0.1976, foot_r: 0.1928}
