rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    clip_id: ezc3d_qualisys
    frame_count: '340'
    frame_rate_hz: '200.0'
    source_file: /work/shared/data/forceplates/ezc3d_Qualisys.c3d
    terms: pyomeca/ezc3d test file, MIT
  duration:
    nanoseconds: 1695000000
  files:
  - duration:
      nanoseconds: 1695000000
    message_count: 341
    path: ezc3d_qualisys.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 341
  relative_file_paths:
  - ezc3d_qualisys.mcap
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
  - message_count: 340
    topic_metadata:
      name: /mocap/frames
      offered_qos_profiles: []
      serialization_format: cdr
      type: retarget_msgs/msg/MocapFrame
      type_description_hash: 
        RIHS01_5f45cb6503d3820f386c8d760ea65e1a380635609b80d9d5426a5ad374291ac1
  version: 9
