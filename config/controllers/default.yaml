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
        swing_guard: false      # not in the paper, see swing_guard below
        step_adjust: false      # not in the paper, see step_adjust below
        swing_clearance: false  # not in the paper, see swing_clearance below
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
        # not in the paper: e_q becomes the capture-point error e_q + (v_d - v)/omega (v: the measured
        # pelvis velocity, omega = sqrt(g / mean planned CoM height)). Off: on FunctionalWalk with the
        # walk preset, median fall time over 200/250/333 Hz G1 1.17 -> 1.05 s, Talos 2.21 -> 1.90 s
        capture_point: false
        velocity_filter_tau: 0.03   # s, low-pass on the differenced pelvis estimate
        # not in the paper: the ZMP term ramps in linearly over this time after the first tick (0 = off).
        # For clips entered mid-stride (no settle hold), whose first contacts give transient ZMP readings;
        # on in the walk preset, see there and retarget_ros/balance/pelvis_zmp.py
        zmp_ramp_s: 0.0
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
        stance_rotational: false  # ... kept through the stance, on the error to the planned CoP's torque (not in the paper)
        rot_inertia: 0.5
        rot_damping: 30.0
        rot_stiffness: 300.0
        max_angle: 0.1
        landing_window_s: 0.3   # s after a planned touch-down during which the force error acts
        swing_stiffness: 5000.0  # N/m: the height spring while the foot is planned in swing (not in the paper:
        swing_damping: 600.0    # N s/m  an early contact lifts the foot; balance/foot_impedance.py)
      # Swing-foot height guard (not in the paper; retarget_ros/balance/swing_guard.py): the swing
      # target is raised by the integrated shortfall of the measured (IMU + encoders, stance sole's
      # lowest corner on the floor) vs the planned lowest-corner height of the swing sole.
      step_adjust:              # capture-point foot placement (balance/step_adjust.py)
        gain: 1.0
        max_shift: 0.08         # m
        lateral_only: false     # true: the lateral part only (walk preset, G1: measured ZMP inside 80 % against 90 %)
        ramp: 0.5               # of the swing over which the shift ramps in
        velocity_filter_tau: 0.05   # s
        freeze_after: 0.8       # the shift is held from this far into the swing (landing approach)
      # Swing-sole floor clearance (not in the paper; retarget_ros/balance/swing_clearance.py): the
      # commanded swing sole's lowest corner is raised to the floor (+ clearance_m x sin(pi progress))
      # where the plan has it lower. Median fall time over 200/225/250/285/333 Hz, off -> on: G1 modern
      # dance 5.77 -> 6.00 s, Talos 6.19 -> 6.25 s, Talos FunctionalWalk 0.74 -> 1.38 s (salsa, G1 walk
      # unchanged); demo clip measured ZMP inside G1 99.8 -> 100.0 %, Talos 99.6 -> 99.5 % (RMS 46 -> 44 mm);
      # walk preset Talos no fall at 2 of those 5 rates instead of 3. Off: with it the G1 demo clip
      # pushed 20 N to the left at 2 s falls at 4.92 s (test_balance: survived without). clearance_m
      # 0.01 (200 Hz): falls later still (G1 modern 6.45 s) but the demo clip G1 98.9 %, Talos 95.3 %.
      swing_clearance:
        clearance_m: 0.0        # m at mid-swing
        release_tau: 0.1        # s: decay of a raise still held at the planned touch-down
      swing_guard:
        max_raise: 0.05         # m
        filter_tau: 0.02        # s: raise rate = shortfall / filter_tau
        release_tau: 0.1        # s: decay of the raise outside a planned single support
      ik_iterations: 3          # leg IK iterations per tick (warm-started)
      pelvis_source: kinematic  # kinematic (encoders + IMU + planned feet) | odometry (... feet where they landed) | ground_truth
      contact_threshold_N: 5.0
