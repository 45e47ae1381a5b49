# PAL Talos (talos_reduced.urdf) for retarget_ros. ROS 2 parameter-file form; also read by the
# ROS-free library through retarget_ros.robot_model.RobotModel.load('talos').
# Paths are relative to example-robot-data's robots/ dir (or absolute). Frame names are pinocchio
# frames (URDF links or joints). Lists must be non-empty (ROS param typing).
/**:
  ros__parameters:
    robot:
      name: talos
      urdf: talos_data/robots/talos_reduced.urdf
      srdf: talos_data/srdf/talos.srdf
      reference_pose: half_sitting   # SRDF group_state used as the initial pose
      base_frame: base_link
      legs:
        left:
          joints: [leg_left_1_joint, leg_left_2_joint, leg_left_3_joint, leg_left_4_joint, leg_left_5_joint, leg_left_6_joint]
          hip_frame: leg_left_1_joint
        right:
          joints: [leg_right_1_joint, leg_right_2_joint, leg_right_3_joint, leg_right_4_joint, leg_right_5_joint, leg_right_6_joint]
          hip_frame: leg_right_1_joint
      feet:
        left:
          frame: left_sole_link
          sole_offset: [0.0, 0.0, 0.0]
        right:
          frame: right_sole_link
          sole_offset: [0.0, 0.0, 0.0]
        length: 0.21
        width: 0.13
      # Arms: see g1.yaml. Talos' zero arm pose hangs straight down (hand_neutral = zeros).
      arms:
        left:
          joints: [arm_left_1_joint, arm_left_2_joint, arm_left_3_joint, arm_left_4_joint, arm_left_5_joint, arm_left_6_joint, arm_left_7_joint]
          shoulder_frame: arm_left_2_joint
          elbow_frame: arm_left_4_joint
          wrist_frame: arm_left_7_joint
          hand_frame: gripper_left_base_link
          hand_offset: [0.0, 0.0, -0.08]
          hand_neutral: {arm_left_1_joint: 0.0}
          hand_rpy: [0.0, 0.0, 0.0]
        right:
          joints: [arm_right_1_joint, arm_right_2_joint, arm_right_3_joint, arm_right_4_joint, arm_right_5_joint, arm_right_6_joint, arm_right_7_joint]
          shoulder_frame: arm_right_2_joint
          elbow_frame: arm_right_4_joint
          wrist_frame: arm_right_7_joint
          hand_frame: gripper_right_base_link
          hand_offset: [0.0, 0.0, -0.08]
          hand_neutral: {arm_right_1_joint: 0.0}
          hand_rpy: [0.0, 0.0, 0.0]
      torso:
        joints: [torso_1_joint, torso_2_joint]
        frame: torso_2_link
      head:
        joints: [head_1_joint, head_2_joint]
        frame: head_2_link
      # Overrides on top of the SRDF reference pose (none needed: half_sitting as is).
      initial_pose:
        gripper_left_joint: 0.0
        gripper_right_joint: 0.0
      velocity_limit_scale: 1.0
      position_limit_margin: 0.0
