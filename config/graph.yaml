# Parameters of every node of the graph (ROS parameter-file form; each node reads its section).
# Robot, human-model and controller gains live in config/robots, config/humans, config/controllers.
mocap_player:
  ros__parameters:
    rate: 1.0
    loop: false
    start_offset_s: 0.0
    autostart: false        # the orchestrator starts the data once every node is discoverable
    publish_clock: true
    lead_in_s: 0.5

human_zmp_estimator:
  ros__parameters:
    human_params: ""        # fitted YAML (config/humans/NAME.yaml); empty: anthropometric defaults
    filter_cutoff_hz: 4.0   # acceleration gain -3 dB (see human_model.DEFAULT_CUTOFF_HZ)
    calibration_s: 1.0      # the clip's first seconds that fix its constants (floor, pelvis, heels): replays agree

kinematic_mapper:
  ros__parameters:
    robot: g1
    preview_rate_hz: 30.0
    call_dynamic_mapping: true
    zmp_method: projection
    service_timeout_s: 120.0

dynamic_mapping_service:
  ros__parameters:
    robot: g1
    padding_s: 3.0
    epsilon_m: 0.0001
    max_iterations: 20

robot_bridge:
  ros__parameters:
    robot: g1
    control_rate_hz: 200.0
    lockstep: true
    publish_clock: false

balance_controller:
  ros__parameters:
    robot: g1
    gains: default
    control_rate_hz: 200.0
    pelvis_zmp_enabled: true
    orientation_enabled: true
    foot_impedance_enabled: true
    # swing_guard_enabled (not in the paper: swing-sole height guard) defaults to the gains file's
    # enabled map, off in config/controllers/default.yaml and on in config/presets/walk.yaml
