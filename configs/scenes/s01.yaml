# Sample session s01: intricate two-hand sensor set (12 sensors on both hands), a bottle and a cup.
# In t01 and t03 the first object is grasped and manipulated by its hand (actor motion generator)
# and the second stays on the table; t02 is a two-hand take: each hand grasps its own object.
# Schema: docs/synth_scene.md. Regenerate with scripts/make_sample_sessions.sh.
seed: 101
session_id: s01
host_start_ns: 3600000000000
wall_start_ns: 1797130800000000000
gap_s: 2.0
floor:
  center_m: [0.5, 0.0, 0.0]
  size_m: [2.4, 2.4]
  color_rgb: [150, 140, 125]
  dictionary: DICT_4X4_50
  marker_size_m: 0.12
  paper_margin_m: 0.02
  layout_error_m: 0.0005           # honest: printed markers off the plan
  markers:
    - {id: 0, center_m: [0.22, -0.28, 0.0], yaw_deg: 0}
    - {id: 1, center_m: [0.78, -0.28, 0.0], yaw_deg: 30}
    - {id: 2, center_m: [0.78, 0.28, 0.0], yaw_deg: 90}
    - {id: 3, center_m: [0.22, 0.28, 0.0], yaw_deg: -45}
transmitter:
  position_m: [-0.15, 0.0, 0.05]
  rotation_zyx_deg: [0, 0, 180]     # x along world x, z pointing down (mounted upside down)
  survey_error: {position_m: 0.002, rotation_deg: 0.5}   # honest: tape survey error
distortion:
  position_near_m: 0.002
  position_ref_m: 0.016
  rotation_near_deg: 0.3
  rotation_ref_deg: 1.6
  ref_distance_m: 1.0
  exponent: 2.0
  wavelength_m: 1.5
  metal_center_m: [1.05, 0.55, 0.15]
  metal_radius_m: 0.25
  metal_position_m: 0.012
  metal_rotation_deg: 1.5
liberty:
  stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
  clock_ppm: 35
  latency_s: 0.0035
kinect:
  clock_ppm: -60
objects:
  - id: bottle
    kind: bottle
    size_m: [0.035, 0.2, 0.025]
    color_rgb: [60, 150, 70]
    cap_color_rgb: [220, 200, 40]
    station: 13
    object_from_marker: {position_m: [0.039, 0.0, 0.07], rotation_zyx_deg: [0, -90, 0]}
    reattach: {before_take: t03}       # honest: sensor stuck back elsewhere before t03
  - id: cup
    kind: cup
    size_m: [0.04, 0.09, 0.004]
    color_rgb: [200, 70, 60]
    station: 14
    object_from_marker: {position_m: [0.0, -0.044, 0.045], rotation_zyx_deg: [90, 0, 0]}
actor:
  kind: hands
  skeleton: ../skeletons/adult.yaml               # relative to this file
  morphology: {bone_scale: [0.05, 0.10], sensor_offset_m: 0.003, sensor_rotation_deg: 5.0}   # honest: true actor
  marker_set: ../marker_sets/intricate_two_hand.yaml  # fills the rig: stations 1-12
field_calibration:
  stations: [1, 2, 3, 4, 5]
  pole_spacing_m: 0.18
  base_height_m: 0.05
  grid_origin_m: [0.0, -0.5]
  grid_spacing_m: 0.25
  grid_size: 5
  duration_s: 0.3
  pole_yaw_jitter_deg: 180
  placement_error_m: [0.0005, 0.002]   # honest
  mount_tilt_deg: [0.5, 1.5]            # honest
landmarks:
  duration_s: 1.0
  sensor_height_m: [0.003, 0.006]   # honest
  sensor_turned: true
  sensors:
    - {station: 1, marker: 0, corner: 0}
    - {station: 2, marker: 0, corner: 2}
    - {station: 3, marker: 1, corner: 0}
    - {station: 4, marker: 1, corner: 2}
    - {station: 5, marker: 2, corner: 0}
    - {station: 6, marker: 2, corner: 2}
    - {station: 7, marker: 3, corner: 0}
    - {station: 8, marker: 3, corner: 2}
world_scan:
  views:
    - {eye_m: [-0.2, -0.5, 0.9], target_m: [0.5, 0.0, 0.0]}
    - {eye_m: [-0.2, 0.5, 0.9], target_m: [0.5, 0.0, 0.0]}
    - {eye_m: [0.5, -0.9, 0.8], target_m: [0.5, 0.0, 0.0]}
    - {eye_m: [0.5, 0.9, 0.8], target_m: [0.5, 0.0, 0.0]}
object_scans:
  - {object: bottle, label: scan_bottle, views: 20, radius_m: 0.6, height_m: 0.55, rest_xy_yaw: [0.5, 0.0, 0.0]}
  # The last 6 of the 26 views look down into the cup from 68 deg, 0.7 m away (the circle, about 46 deg above the rim,
  # cannot see its inner bottom: a 72 mm wide, 86 mm deep cavity needs about 50 deg). 26 views at 6.5 Hz take about
  # as long as 20 at 5 Hz, so the session's other recordings keep their times and bytes.
  - {object: cup, label: scan_cup, views: 26, view_rate_hz: 6.5, radius_m: 0.55, height_m: 0.55, rest_xy_yaw: [0.5, 0.0, 40.0],
     top_views: 6, top_elevation_deg: 68, top_distance_m: 0.7, top_azimuth_deg: 0}
takes:
  - id: t01
    duration_s: 5.0
    kinect_s: 0.4
    kinect_start_s: 1.1              # approach and grasp: the fingers close on the resting object
    camera: {eye_m: [-0.3, 0.35, 0.8], target_m: [0.55, 0.0, 0.05]}
    objects:
      - {id: bottle, rest_xy_yaw: [0.5, -0.1, 0.0], hand: right}
      - {id: cup, rest_xy_yaw: [0.5, 0.12, 20.0], hand: left}
  - id: t02
    duration_s: 5.0
    kinect_s: 0.4
    kinect_start_s: 1.2              # approach and grasp: the fingers close on the resting object
    two_hand: true
    camera: {eye_m: [-0.3, -0.35, 0.8], target_m: [0.55, 0.0, 0.05]}
    objects:
      - {id: bottle, rest_xy_yaw: [0.45, 0.1, 30.0], hand: right}
      - {id: cup, rest_xy_yaw: [0.55, -0.12, -60.0], hand: left}
  - id: t03
    duration_s: 5.0
    kinect_s: 0.4
    kinect_start_s: 1.2              # approach and grasp: the fingers close on the resting object
    camera: {eye_m: [-0.35, 0.0, 0.85], target_m: [0.55, 0.0, 0.05]}
    objects:
      - {id: bottle, rest_xy_yaw: [0.58, -0.06, 45.0], hand: right}
      - {id: cup, rest_xy_yaw: [0.4, 0.1, 90.0], hand: left}
# The actor's range-of-motion recording (after the takes): each finger on its own, fist and wrists.
# The actor_calibration stage estimates bone lengths and sensor placements from it.
actor_calibration: {label: rom, duration_s: 12.0}
