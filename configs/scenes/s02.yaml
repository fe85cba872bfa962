# Sample session s02: full-body sensor set (right hand, head, torso, left forearm and hand, feet), a pen and a box.
# In each take the first object is grasped and manipulated by its hand (actor motion generator);
# the second stays on the table. The Kinect part of each take (kinect_start_s) shows the approach and grasp.
# Schema: docs/synth_scene.md. Regenerate with scripts/make_sample_sessions.sh.
seed: 202
session_id: s02
host_start_ns: 7200000000000
wall_start_ns: 1797138000000000000
gap_s: 2.0
# The table (floor) is 1.5 x 1.0 m: the full-body actor stands on the ground beside its -y edge (y = -0.5),
# at x 0.3-0.5 m, i.e. well inside the transmitter's tracked +x hemisphere (transmitter at x = -0.2) and
# next to the field-calibration grid (x 0..1, y -0.5..0.5), whose cells span the whole table width.
floor:
  center_m: [0.5, 0.0, 0.0]
  size_m: [1.5, 1.0]
  color_rgb: [150, 140, 125]
  dictionary: DICT_4X4_50
  marker_size_m: 0.12
  paper_margin_m: 0.02
  layout_error_m: 0.0005           # honest: printed markers off the plan
  markers:
    - {id: 4, center_m: [0.2, -0.3, 0.0], yaw_deg: 15}
    - {id: 5, center_m: [0.8, -0.3, 0.0], yaw_deg: 0}
    - {id: 6, center_m: [0.8, 0.3, 0.0], yaw_deg: -30}
    - {id: 7, center_m: [0.2, 0.3, 0.0], yaw_deg: 180}
transmitter:
  position_m: [-0.2, 0.1, 0.02]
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
  metal_center_m: [0.9, -0.6, 0.3]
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
  - id: pen
    kind: pen
    size_m: [0.0055, 0.14, 0.045]
    color_rgb: [40, 60, 170]
    cap_color_rgb: [20, 20, 25]
    station: 13
    object_from_marker: {position_m: [-0.03, 0.0, 0.0075], rotation_zyx_deg: [0, 0, 0]}
  - id: box
    kind: box
    size_m: [0.09, 0.06, 0.12]
    color_rgb: [210, 160, 60]
    station: 14
    object_from_marker: {position_m: [0.0, 0.0, 0.124], rotation_zyx_deg: [30, 0, 0]}
    reattach: {before_take: t03}       # honest: sensor stuck back elsewhere before t03
actor:
  kind: full_body
  skeleton: ../skeletons/adult.yaml               # relative to this file
  morphology: {bone_scale: [0.05, 0.10], sensor_offset_m: 0.003, sensor_rotation_deg: 5.0}   # honest: true actor
  marker_set: ../marker_sets/full_body.yaml  # fills the rig: stations 1-12
field_calibration:
  stations: [1, 2, 3, 4, 5]
  pole_spacing_m: 0.18
  base_height_m: 0.01             # the lowest pole sensor 1 cm above the table: fingertips on a lying pen are inside the grid volume
  grid_origin_m: [0.0, -0.5]
  grid_spacing_m: 0.25
  grid_size: 5
  duration_s: 0.3
  pole_yaw_jitter_deg: 1.0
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
  - {object: pen, label: scan_pen, views: 20, radius_m: 0.5, height_m: 0.5, rest_xy_yaw: [0.5, 0.0, 20.0]}
  - {object: box, label: scan_box, views: 20, radius_m: 0.6, height_m: 0.55, rest_xy_yaw: [0.5, 0.0, 0.0]}
takes:
  # The actor stands on the ground beside the table's -y edge, facing +y, the grasped object 0.12 m to its right
  # hand's side (+x) and ~0.15 m in from the edge; the Kinect looks from beyond the table's -x end, beside the
  # -y edge (the actor's left, the grasping hand on the far side of the object; 1.3-1.4 m from the objects),
  # so the table top does not hide the legs, and three or four floor markers are in view (camera pose).
  - id: t01
    duration_s: 5.0
    kinect_s: 0.4
    kinect_start_s: 1.15             # approach and grasp: the fingers close on the resting object
    camera: {eye_m: [-0.75, -0.3, 0.65], target_m: [0.45, -0.25, -0.2]}
    objects:
      - {id: box, rest_xy_yaw: [0.5, -0.34, 0.0], hand: right}
      - {id: pen, rest_xy_yaw: [0.55, -0.1, 150.0], hand: left}
  - id: t02
    duration_s: 5.0
    kinect_s: 0.4
    kinect_start_s: 1.25             # approach and grasp: the fingers close on the resting object
    camera: {eye_m: [-0.7, -0.35, 0.6], target_m: [0.5, -0.25, -0.2]}
    objects:
      - {id: box, rest_xy_yaw: [0.55, -0.33, 35.0], hand: right}
      - {id: pen, rest_xy_yaw: [0.35, -0.15, 70.0], hand: left}
  - id: t03
    duration_s: 5.0
    kinect_s: 0.4
    kinect_start_s: 1.2             # approach and grasp: the fingers close on the resting object
    camera: {eye_m: [-0.75, -0.25, 0.7], target_m: [0.45, -0.3, -0.2]}
    objects:
      - {id: pen, rest_xy_yaw: [0.5, -0.37, 150.0], hand: right}
      - {id: box, rest_xy_yaw: [0.4, -0.12, 100.0], hand: left}
# The actor's range-of-motion recording (after the takes): each finger on its own, fist and wrists, arms, spine, legs.
# The actor_calibration stage estimates bone lengths and sensor placements from it.
actor_calibration: {label: rom, duration_s: 18.0}
