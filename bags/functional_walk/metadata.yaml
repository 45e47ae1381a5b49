rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    clip_id: functional_walk
    frame_count: '438'
    frame_rate_hz: '120.0'
    source_file: /work/shared/data/forceplates/FunctionalWalk.c3d
    subject_height_m: '1.68'
    subject_mass_kg: '60.0'
    terms: BTKData sample (Biomechanical ToolKit), BSD-3
  duration:
    nanoseconds: 3641666667
  files:
  - duration:
      nanoseconds: 3641666667
    message_count: 439
    path: functional_walk.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 439
  relative_file_paths:
  - functional_walk.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /mocap/clip
      offered_qos_profiles: []
      serialization_format: cdr
      type: retarget_msgs/msg/ClipInfo
      type_description_hash: 
        RIHS01_fb4a942c345837114b667927d5fd93512ef7edc786d0489dc98c9fe44771c446
  - message_count: 438
    topic_metadata:
      name: /mocap/frames
      offered_qos_profiles: []
      serialization_format: cdr
      type: retarget_msgs/msg/MocapFrame
      type_description_hash: 
        RIHS01_5f45cb6503d3820f386c8d760ea65e1a380635609b80d9d5426a5ad374291ac1
  version: 9
