rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    clip_id: cmu_05_02_modern_dance_5s
    frame_count: '600'
    frame_rate_hz: '120.0'
    source_file: /work/shared/data/dance/cmu_05_02_modern_dance.amc
    terms: CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu; free for 
      research and commercial use, no resale; created with funding from NSF 
      EIA-0196217.
  duration:
    nanoseconds: 4991666667
  files:
  - duration:
      nanoseconds: 4991666667
    message_count: 601
    path: cmu_05_02_modern_dance_5s.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 601
  relative_file_paths:
  - cmu_05_02_modern_dance_5s.mcap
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
  - message_count: 600
    topic_metadata:
      name: /mocap/frames
      offered_qos_profiles: []
      serialization_format: cdr
      type: retarget_msgs/msg/MocapFrame
      type_description_hash: 
        RIHS01_5f45cb6503d3820f386c8d760ea65e1a380635609b80d9d5426a5ad374291ac1
  version: 9
