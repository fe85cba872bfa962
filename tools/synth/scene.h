// The simulator's scene description (YAML, see docs/synth_scene.md).
//
// A scene fixes everything the simulator needs to write one raw session: the
// world (floor, ArUco markers, transmitter), the physics of the sensors
// (magnetic distortion field, tracker noise, Kinect depth and colour model),
// the clocks, the objects and the list of recordings. Same scene + same seed =
// same session bytes.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::synth {

// Rotation from LIBERTY-style Euler angles (degrees): azimuth about Z, then
// elevation about the new Y, then roll about the new X.
Quat QuatFromZyxDeg(double az_deg, double el_deg, double roll_deg);
// Inverse of QuatFromZyxDeg (degrees).
Vec3 ZyxDegFromQuat(const Quat& q);
// A camera pose looking from `eye` at `target` with world +Z up, in the OpenCV
// camera convention (x right, y down, z forward): returns world_from_camera.
Rigid3 LookAt(const Vec3& eye, const Vec3& target);

struct MarkerPlacement {
  int id = 0;               // ArUco id in the dictionary
  Vec3 center_m{0, 0, 0};   // centre on the floor, world frame
  double yaw_deg = 0.0;     // rotation about world +Z
};

struct FloorOptions {
  Vec3 center_m{0.5, 0.0, 0.0};           // floor is the plane z = center.z
  std::array<double, 2> size_m{2.4, 2.4};  // extent along world x and y
  std::array<int, 3> color_rgb{150, 140, 125};
  double texel_m = 0.001;                   // floor texture resolution
  // ArUco markers printed on white paper and laid on the floor.
  std::string dictionary = "DICT_4X4_50";   // OpenCV predefined dictionary name
  double marker_size_m = 0.12;              // black square side (ArUco markerLength)
  double paper_margin_m = 0.02;             // white border around each marker
  std::vector<MarkerPlacement> markers;     // exactly 4
  // Honest truth (helper S): each printed marker's TRUE placement is off the nominal (center_m, yaw_deg) by a
  // random horizontal translation up to this bound and a rotation about z up to bound / (marker_size_m / 2) rad.
  // 0 = the markers lie exactly as planned.
  double layout_error_m = 0.0;
  Status Check() const;
};

// Honest truth (helper S): the tape survey of the transmitter. The TRUE world_from_transmitter is the nominal
// pose with its origin moved by a random vector (uniform direction, magnitude uniform in [0, position_m], world
// frame) and its rotation turned by a random world-frame rotation (uniform axis, angle uniform in
// [0, rotation_deg]): true = (exp(w) * R_nominal, p_nominal + dp). 0 = exact.
struct SurveyError {
  double position_m = 0.0;
  double rotation_deg = 0.0;
  bool Enabled() const { return position_m > 0 || rotation_deg > 0; }
};

struct DistortionOptions {
  // |position error| grows as near + (ref - near) * (d / ref_distance)^exponent.
  double position_near_m = 0.002;     // at the transmitter
  double position_ref_m = 0.016;      // at ref_distance_m
  double rotation_near_deg = 0.3;
  double rotation_ref_deg = 1.6;
  double ref_distance_m = 1.0;
  double exponent = 2.0;
  double wavelength_m = 1.5;          // spatial scale over which the error direction turns
  // A metal region (e.g. a table leg): a Gaussian bump of extra error.
  Vec3 metal_center_m{1.1, 0.5, 0.2};  // world frame
  double metal_radius_m = 0.3;         // Gaussian sigma
  double metal_position_m = 0.012;     // extra |position error| at its centre
  double metal_rotation_deg = 1.5;     // extra |rotation error| at its centre
  Status Check() const;
};

struct LibertyOptions {
  std::string identification = "Polhemus LIBERTY 16 (simulated by closecap-synth) serial 0000";
  std::vector<int> stations;          // active stations (all recordings)
  double rate_hz = 240.0;
  double clock_ppm = 35.0;            // tracker oscillator rate error
  double latency_s = 0.0035;          // sample -> start of bytes on the wire
  double usb_poll_s = 0.001;          // host read() period
  double usb_jitter_s = 0.0004;       // uniform extra delay per read
  int usb_max_chunk = 512;            // bytes per read at most
  uint32_t timestamp_start_ms = 0;    // device timestamp at the session's Q0 reset
  double position_rms_m = 0.00071;    // per-axis noise (spec: 0.71 mm RMS)
  double orientation_rms_deg = 0.15;  // per-axis noise (spec: 0.15 deg RMS)
  // Every sensor of every recording must stay at least this far in front of
  // the hemisphere plane (transmitter x = 0, the session tracks +X): behind it
  // the device reports the mirrored position, so generation fails instead.
  double hemisphere_margin_m = 0.05;
  Status Check() const;
};

struct KinectOptions {
  int width = 640, height = 480;
  double fx = 525.0, fy = 525.0, cx = 319.5, cy = 239.5;
  double rate_hz = 30.0;
  double clock_ppm = -60.0;
  double latency_s = 0.030;           // exposure -> host receipt
  double jitter_s = 0.003;            // uniform extra host delay
  // Depth (Nguyen, Izadi & Lovell 2012; disparity quantisation).
  double sigma_a_m = 0.0012;          // sigma_z = a + b (z - z0)^2 + incidence term
  double sigma_b = 0.0019;
  double sigma_z0_m = 0.4;
  double sigma_incidence = 0.0001;    // * theta^2 / (pi/2 - theta)^2 / sqrt(z)
  double ir_focal_px = 580.0;
  double baseline_m = 0.075;
  int subpixel = 8;                   // disparity steps per pixel
  double max_incidence_deg = 80.0;    // beyond this the pattern is lost
  int depth_noise_cell_px = 6;        // correlation length of the depth noise (px)
  double edge_jump_m = 0.03;          // depth discontinuity that drops the far side
  double min_range_m = 0.45, max_range_m = 4.0;
  // Colour.
  double color_noise_sigma = 0.25;    // 8-bit levels, integer noise after blur (low: PNG size, see docs)
  double blur_sigma_px = 0.6;
  int supersample = 1;                // colour samples per pixel side (markers are anti-aliased anyway)
  Vec3 light_dir{0.3, -0.4, 1.0};     // towards the light, world
  double ambient = 0.45;
  // The device's true optics, drawn per session around the nominal values above
  // (tools/synth/calibration.h; kinect/intrinsics.yaml keeps the nominal ones,
  // gt/scene.json the truth). All zero = the exact nominal pinhole.
  double true_focal_error = 0.0;            // true_intrinsics_error.focal: fx, fy x (1 +- u * focal)
  double true_principal_error_px = 0.0;     // true_intrinsics_error.principal_px: cx, cy +- u * principal_px
  std::array<double, 2> distortion_k1{0, 0};  // distortion.k1: [lo, hi] (Brown/OpenCV radial, colour camera)
  std::array<double, 2> distortion_k2{0, 0};  // distortion.k2: [lo, hi]
  std::array<double, 2> depth_scale_error{0, 0};  // |s| in [lo, hi], random sign: true z = reported z * (1 + s)
  std::array<double, 2> registration_px{0, 0};    // depth image shifted against colour by [lo, hi] px, random direction
  Status Check() const;
};

// A ChArUco camera_calibration recording (Kinect only, no LIBERTY): the board
// lies face up on the floor and the operator holds the Kinect over it in
// `frames` views at varied tilts. frames = 0: no recording.
struct CameraCalibrationOptions {
  std::string label = "camera_calibration";
  int frames = 0;
  int squares_x = 5, squares_y = 7;   // the camera_intrinsics stage's board options
  double square_length_m = 0.04;
  double marker_length_m = 0.02;
  std::string dictionary = "DICT_6X6_250";
  Vec3 center_m{0.5, 0.0, 0.0};       // board centre on the floor (z is the floor's)
  double yaw_deg = 0.0;               // board x axis from world x, about +z
  std::array<double, 2> distance_m{0.5, 0.7};  // eye to board centre
  std::array<double, 2> tilt_deg{15.0, 40.0};  // view direction from the board normal
  double spread = 0.6;                // board centre's image offset, fraction of the half image
  // Colour samples per pixel side for these frames (at least kinect.supersample): without it the
  // board's edges alias and the corners err by ~0.06 px on average (0.03 with 2), which costs
  // the calibration's focal length 0.2-0.4 % over 16 views (0.03-0.2 % with 2).
  int supersample = 2;
  Status Check() const;
};

enum class ObjectKind { kBottle, kCup, kPen, kBox };

struct ObjectOptions {
  std::string id;
  ObjectKind kind = ObjectKind::kBox;
  // Per kind: bottle [radius, height, cap_height]; cup [radius, height, wall];
  // pen [radius, length, cap_length]; box [x, y, z]. Metres.
  std::array<double, 3> size_m{0.05, 0.05, 0.05};
  std::array<int, 3> color_rgb{200, 60, 50};
  std::array<int, 3> cap_color_rgb{30, 30, 160};
  int station = 0;                    // LIBERTY station of its sensor
  Rigid3 object_from_marker;          // sensor mounting before any slip
  double slip_position_m = 0.003;     // per-take slip (uniform radius)
  double slip_rotation_deg = 2.0;
  // Honest truth (helper S): the sensor is taken off and stuck back elsewhere on the object's surface before
  // this take (and stays there for the later takes); empty = never.
  std::string reattach_before_take;
  Status Check() const;
};

struct FieldCalibrationOptions {
  std::string label_prefix = "fieldcal";
  std::vector<int> stations;          // base first
  double pole_spacing_m = 0.2;
  double base_height_m = 0.1;         // first sensor above the floor
  std::array<double, 2> grid_origin_m{0.2, -0.5};  // cell (0,0), world x,y
  double grid_spacing_m = 0.25;
  int grid_size = 5;
  double duration_s = 0.4;
  double pole_yaw_jitter_deg = 20.0;  // the pole's rotation about its axis differs per cell
  // Honest truth (helper S): each placement's true base is displaced horizontally from its grid point by a
  // magnitude uniform in [lo, hi] in a random direction ({0, 0} = on the grid point).
  std::array<double, 2> placement_error_m{0.0, 0.0};
  // Honest truth (helper S): each pole sensor's fixed (per session) mounting rotation M_k, angle uniform in
  // [lo, hi] deg about a random axis: true world_from_sensor rotation = Rz(yaw_cell) * M_k ({0, 0} = none).
  std::array<double, 2> mount_tilt_deg{0.0, 0.0};
};

struct LandmarkSensor {
  int station = 0;
  int marker_index = 0;   // index in floor.markers
  int corner = 0;         // ArUco corner order 0..3
};

struct LandmarkOptions {
  std::string label = "landmarks";
  double duration_s = 1.0;
  std::vector<LandmarkSensor> sensors;
  // Honest truth (helper S): each landmark sensor's centre sits a height uniform in [lo, hi] above its corner
  // (world +z); with sensor_turned it is also turned by a random yaw about world z ("as it lies").
  std::array<double, 2> sensor_height_m{0.0, 0.0};
  bool sensor_turned = false;
};

struct CameraView {
  Vec3 eye{0, 0, 1};
  Vec3 target{0, 0, 0};
};

struct WorldScanOptions {
  std::string label = "world_scan";
  std::vector<CameraView> views;
};

struct ObjectScanOptions {
  std::string label;
  std::string object;
  int views = 24;
  double radius_m = 0.65;
  double height_m = 0.55;
  double view_rate_hz = 5.0;          // frames kept per second (every k-th Kinect frame)
  std::array<double, 3> rest_xy_yaw{0.5, 0.0, 0.0};  // object on the floor: x, y (m), yaw (deg)
  // The last top_views of the views look steeply down into the object (an operator looks into a cup
  // from above: the circle's views are too low to see a deep cavity's bottom). 0 = none (off).
  int top_views = 0;
  double top_elevation_deg = 65.0;    // above the horizontal, from the object's mid-height centre
  double top_distance_m = 0.8;        // eye to the object's mid-height centre (Kinect range >= 0.5 m)
  double top_azimuth_deg = 0.0;       // azimuth of the first top view; the others are evenly spaced
};

struct TakeObject {
  std::string id;
  std::array<double, 3> rest_xy_yaw{0.5, 0.0, 0.0};
  std::string hand = "right";         // which hand manipulates it
  std::string rest_face = "base";     // base | side (helper S: side = the object lies on its side on the floor)
};

struct TakeOptions {
  std::string id;
  double duration_s = 6.0;
  double kinect_s = 1.0;
  double kinect_start_s = 0.0;        // the Kinect records [kinect_start_s, kinect_start_s + kinect_s] of the take
  bool two_hand = false;              // actor: every object of the take is grasped by its own hand (at most one per hand)
  CameraView camera;
  std::vector<TakeObject> objects;
  std::string action = "reach_grasp_manipulate_release";
};

struct ActorOptions {
  std::string kind = "hands";         // hands | full_body
  std::map<int, std::string> rig;     // station -> role
  double height_m = 1.75;
  std::string skeleton;               // configs/skeletons/<name>.yaml when the actor library is present
  std::string marker_set;
  // Honest truth (helper S): the simulated actor differs from the nominal skeleton/marker set files: every
  // bone (joint offset) scaled by 1 +- u (u uniform in bone_scale, random sign, per bone), every sensor
  // placement moved by up to sensor_offset_m (uniform in a ball) and turned by up to sensor_rotation_deg.
  struct Morphology {
    std::array<double, 2> bone_scale{0.0, 0.0};
    double sensor_offset_m = 0.0;
    double sensor_rotation_deg = 0.0;
    bool Enabled() const { return bone_scale[1] > 0 || sensor_offset_m > 0 || sensor_rotation_deg > 0; }
  } morphology;
};

// The actor's range-of-motion recording (tools/synth/rom_motion.h), after the takes; duration_s = 0: none.
struct ActorCalibrationOptions {
  std::string label = "rom";
  double duration_s = 0.0;
};

struct Scene {
  std::filesystem::path file;
  uint64_t seed = 1;
  std::string session_id = "s00";
  int64_t host_start_ns = 3600000000000;          // host CLOCK_MONOTONIC at the first recording
  int64_t wall_start_ns = 1797130800000000000;    // host CLOCK_REALTIME at the same instant
  double gap_s = 2.0;                             // idle time between recordings
  FloorOptions floor;
  Rigid3 world_from_transmitter;                  // NOMINAL (as surveyed); the truth adds transmitter_survey_error
  SurveyError transmitter_survey_error;           // transmitter.survey_error (helper S)
  DistortionOptions distortion;
  LibertyOptions liberty;
  KinectOptions kinect;
  std::vector<ObjectOptions> objects;
  ActorOptions actor;
  FieldCalibrationOptions field_calibration;
  LandmarkOptions landmarks;
  WorldScanOptions world_scan;
  CameraCalibrationOptions camera_calibration;
  ActorCalibrationOptions actor_calibration;
  std::vector<ObjectScanOptions> object_scans;
  std::vector<TakeOptions> takes;

  const ObjectOptions* FindObject(const std::string& id) const;
  // True when any honest-truth key (helper S) is switched on: gt/ then carries the extra truth fields.
  bool HonestTruth() const;
  Status Check() const;
};

// Loads a scene YAML; errors name the file and the key path.
Result<Scene> LoadScene(const std::filesystem::path& file);

}  // namespace closecap::synth
