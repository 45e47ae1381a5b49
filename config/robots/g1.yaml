# Unitree G1 (29 DoF, rev 1.0) for retarget_ros. ROS 2 parameter-file form; also read by the
# ROS-free library through retarget_ros.robot_model.RobotModel.load('g1').
# Paths are relative to example-robot-data's robots/ dir (or absolute). Every frame name below is a
# pinocchio frame (URDF link or joint) of that URDF. Lists must be non-empty (ROS param typing):
# leave a group out instead of writing [].
/**:
  ros__parameters:
    robot:
      name: g1
      urdf: g1_description/urdf/g1_29dof_rev_1_0.urdf
      base_frame: pelvis
      # Legs: hip -> ankle order. hip_frame = the frame taken as the hip joint centre.
      legs:
        left:
          joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint, left_ankle_roll_joint]
          hip_frame: left_hip_roll_joint
        right:
          joints: [right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint, right_ankle_pitch_joint, right_ankle_roll_joint]
          hip_frame: right_hip_roll_joint
      # Feet: the sole centre is `sole_offset` (xyz, m) in `frame`; the sole is the rectangle
      # length x width around it (G1: the 4 contact spheres of the ankle_roll link, r=5 mm).
      feet:
        left:
          frame: left_ankle_roll_link
          sole_offset: [0.035, 0.0, -0.035]
        right:
          frame: right_ankle_roll_link
          sole_offset: [0.035, 0.0, -0.035]
        length: 0.17
        width: 0.05
      # Arms: shoulder -> wrist joints; shoulder/elbow/wrist frames are points on the chain used
      # for the arm length and the upper-arm direction (the wrist is the IK position target);
      # hand_frame + hand_offset (in that frame) is the hand point. Its orientation is calibrated
      # so that in the `hand_neutral` arm pose (arm hanging, palm towards the thigh; joints not
      # named are 0; may lie outside the limits, FK only) it is parallel to the torso frame, which
      # is the actor hand convention's identity (human_skeleton); hand_rpy adds a fixed rotation.
      arms:
        left:
          joints: [left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, left_wrist_pitch_joint, left_wrist_yaw_joint]
          shoulder_frame: left_shoulder_roll_joint
          elbow_frame: left_elbow_joint
          wrist_frame: left_wrist_pitch_joint
          hand_frame: left_rubber_hand
          hand_offset: [0.05, 0.0, 0.0]
          hand_neutral: {left_elbow_joint: 1.5708}
          hand_rpy: [0.0, 0.0, 0.0]
        right:
          joints: [right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint, right_wrist_pitch_joint, right_wrist_yaw_joint]
          shoulder_frame: right_shoulder_roll_joint
          elbow_frame: right_elbow_joint
          wrist_frame: right_wrist_pitch_joint
          hand_frame: right_rubber_hand
          hand_offset: [0.05, 0.0, 0.0]
          hand_neutral: {right_elbow_joint: 1.5708}
          hand_rpy: [0.0, 0.0, 0.0]
      torso:
        joints: [waist_yaw_joint, waist_roll_joint, waist_pitch_joint]
        frame: torso_link
      # G1 has no head joints: the head frame is fixed to the torso (no `joints` key).
      head:
        frame: head_link
      # Initial pose (rad): bent-knee stance; joints not named are 0. The base is placed so that
      # both soles are flat on z = 0 (RobotModel.q_initial).
      initial_pose:
        left_hip_pitch_joint: -0.30
        left_knee_joint: 0.60
        left_ankle_pitch_joint: -0.30
        right_hip_pitch_joint: -0.30
        right_knee_joint: 0.60
        right_ankle_pitch_joint: -0.30
        left_shoulder_pitch_joint: 0.20
        left_shoulder_roll_joint: 0.20
        left_elbow_joint: 0.90
        right_shoulder_pitch_joint: 0.20
        right_shoulder_roll_joint: -0.20
        right_elbow_joint: 0.90
      # Velocity limits: the URDF's, times this scale (planning margin).
      velocity_limit_scale: 1.0
      # Position limits are shrunk by this margin (rad) on each side for planning.
      position_limit_margin: 0.0
