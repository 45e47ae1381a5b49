# Simplified human model (Kim et al. Sec. II) fitted to the force plates of ezc3d_Qualisys.c3d
# by retarget_ros.human_fit (Eq. 1). b in the paper's order: calf_radius, thigh_radius, pelvis_radius, trunk_radius, neck_radius, upper_arm_radius, forearm_radius, hand_radius, head_radius, foot_height (m).
# ZMP RMS on 172 plate frames: 50.5 mm (defaults) -> 44.9 mm (fitted).
/**:
  ros__parameters:
    human_model:
      calf_radius: 0.054016
      thigh_radius: 0.081756
      pelvis_radius: 0.146958
      trunk_radius: 0.162282
      neck_radius: 0.045647
      upper_arm_radius: 0.030429
      forearm_radius: 0.024274
      hand_radius: 0.036191
      head_radius: 0.077425
      foot_height: 0.067978
      param_order: [calf_radius, thigh_radius, pelvis_radius, trunk_radius, neck_radius, upper_arm_radius, forearm_radius,
        hand_radius, head_radius, foot_height]
      b: [0.054016, 0.081756, 0.146958, 0.162282, 0.045647, 0.030429, 0.024274, 0.036191, 0.077425, 0.067978]
      b_default: [0.045465, 0.084671, 0.118989, 0.117137, 0.051494, 0.043017, 0.033199, 0.043116, 0.091088, 0.037766]
      scale: [1.1881, 0.9656, 1.2351, 1.3854, 0.8864, 0.7074, 0.7312, 0.8394, 0.85, 1.8]
      mass_kg: 60.2602615228566
      height_m: 1.6207209553354862
      source: 'fit to force plates: ezc3d_Qualisys.c3d'
      density_kg_m3: 1085.45
      marker_set: qualisys
      rms_before_mm: 50.54
      rms_after_mm: 44.86
      fit_frames: 172
      cutoff_hz: 4.0
      regularization: 0.0001
      model_mass_kg: 78.947
      segment_lengths_m: {shank_l: 0.3783, shank_r: 0.3759, thigh_l: 0.3619, thigh_r: 0.3716, pelvis: 0.1523, trunk: 0.388,
        neck: 0.0967, upper_arm_l: 0.2461, upper_arm_r: 0.2473, forearm_l: 0.2227, forearm_r: 0.2304, foot_l: 0.1705, foot_r: 0.1712}
