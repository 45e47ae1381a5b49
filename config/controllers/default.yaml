# Online balance controller gains (paper Sec. V), ROS 2 parameter-file form. Read by the library
# through retarget_ros.balance.load_gains() and by the controller node (--params-file).
# Units: SI (m, s, rad, N). Axis pairs are [x, y] (pelvis-ZMP) or [roll, pitch] (orientation).
/**:
  ros__parameters:
    balance:
      enabled:
        pelvis_zmp: true
        orientation: true
        foot_impedance: true
      # Eq. 13: u = qdot_d - zmp_sign * kp * (p_d - p) + kq * (q_d - q), integrated into a pelvis
      # xy offset. zmp_sign +1 = the paper's sign: stable for kq > kp (cart-table model), best
      # dynamic behaviour in MuJoCo; -1 removes static ZMP offsets but only with slow gains
      # (kp 0.3, kq 0.1). See retarget_ros/balance/pelvis_zmp.py for the analysis and measurements.
      pelvis_zmp:
        kp: [2.0, 2.0]          # 1/s, ZMP error gain
        kq: [4.0, 4.0]          # 1/s, pelvis position error gain
        zmp_sign: 1.0
        zmp_filter_tau: 0.1     # s, first-order low-pass on the desired and the measured ZMP
        max_offset: 0.05        # m
        max_speed: 0.3          # m/s
        edge_margin: 0.0        # m: measured ZMP this close to the support edge = tipping ->
        edge_action: freeze     #    hold the offset (freeze) or drop only the ZMP term (zmp_off);
                                #    0 = never (the hold froze the controller while a pushed G1 tipped over)
      # Eq. 14: phi_ref = phi_d + kP (phi_d - phi) + kI * integral(phi_d - phi)
      orientation:
        kP: [0.3, 0.3]
        kI: [2.0, 2.0]          # 1/s
        max_integral: 0.03      # rad s (anti-windup clamp; 0.1 wound up after a 20 N lateral push on the
                                #   dance: 1.5 s leaning, then an overshoot and a fall; push grid 29 -> 30 of 32)
        max_correction: 0.15    # rad
      # Foot landing impedance (Park 2001): M z'' + B z' + K z = F_meas - F_des
      foot_impedance:
        mass: 10.0              # kg
        damping: 1500.0         # N s/m
        stiffness: 30000.0      # N/m
        max_offset: 0.02        # m
        rotational: false       # roll/pitch compliance to the ankle torque
        rot_inertia: 0.5
        rot_damping: 30.0
        rot_stiffness: 300.0
        max_angle: 0.1
        landing_window_s: 0.3   # s after a planned touch-down during which the force error acts
      ik_iterations: 3          # leg IK iterations per tick (warm-started)
      pelvis_source: kinematic  # kinematic (encoders + IMU + planned feet) | ground_truth
      contact_threshold_N: 5.0
