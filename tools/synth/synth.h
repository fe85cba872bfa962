// closecap-synth: writes a complete raw session (docs/session_format.md) from a
// scene (docs/synth_scene.md), plus the ground truth in <session>/gt/
// (docs/ground_truth.md).
//
// Recordings, in order: field calibration (one per grid cell), landmarks, world
// scan, object scans, takes. The tracker bytes come from the LIBERTY formatter
// (closecap_liberty) after distortion, noise and hemisphere folding; host times
// come from a model of the two device clocks and of the USB/serial chunking.
// Same scene + seed = same bytes, whatever the thread count.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "tools/synth/scene.h"

namespace closecap::synth {

struct GenerateOptions {
  // Worker threads for rendering (0 = TBB default). The output does not depend on it.
  int threads = 0;
  // Replace an existing session folder (only one that holds a session.yaml).
  bool force = false;
  Status Check() const;
};

struct GenerateReport {
  int recordings = 0;
  int kinect_frames = 0;
  int64_t liberty_bytes = 0;
  int64_t total_bytes = 0;  // everything under the session folder, gt included
  int64_t gt_bytes = 0;
};

Result<GenerateReport> GenerateSession(const Scene& scene, const std::filesystem::path& out_dir,
                                       const GenerateOptions& options = {});

// The sensor mounting of `object` during recording `label`: the nominal
// object_from_marker perturbed by that recording's slip (deterministic).
Rigid3 ObjectFromMarkerFor(const Scene& scene, const ObjectOptions& object, const std::string& label);

// Label of the field-calibration recording of grid cell (row, col).
std::string FieldCalibrationLabel(const Scene& scene, int row, int col);

// ---- Honest truth (helper S): the truth drawn around the scene's nominal (operator) values. With the
// honest-truth keys off every function returns the nominal value exactly.

// The true world_from_transmitter: the nominal pose with the survey error (transmitter.survey_error).
Rigid3 TrueWorldFromTransmitter(const Scene& scene);
// The true placements of floor.markers (floor.layout_error_m), in the same order.
std::vector<MarkerPlacement> TrueMarkers(const Scene& scene);
// scene.floor with the TRUE markers: what every renderer of the session must draw.
FloorOptions TrueFloor(const Scene& scene);
// Nominal world corners of marker `index` (the renderer's convention: (-h, h), (h, h), (h, -h), (-h, -h) in the
// marker frame, world_from_marker = Rz(yaw_deg) at center_m on the floor plane).
std::array<Vec3, 4> NominalMarkerCorners(const Scene& scene, int index);

struct PolePlacement {
  Vec3 base_nominal;  // world: the grid point at base height
  Vec3 base;          // world: the true base (placement_error_m)
  double yaw_deg = 0; // the pole's turn about world z (pole_yaw_jitter_deg)
};
PolePlacement TruePolePlacement(const Scene& scene, int row, int col);
// The pole sensor's fixed mounting rotation M_k (field_calibration.mount_tilt_deg): world_from_sensor rotation =
// Rz(yaw) * M_k. Identity when off.
Quat PoleMountRotation(const Scene& scene, int station);
// The true world_from_sensor of pole sensor `index` (0 = base) at placement `p`.
Rigid3 PoleWorldFromSensor(const Scene& scene, const PolePlacement& p, size_t index);

// A landmark sensor as it lies: centre `height_m` above its (true) corner, turned by `turn_deg` about world z
// from the marker's axes.
struct LandmarkTruth {
  Rigid3 world_from_sensor;
  Vec3 corner_world;
  double height_m = 0;
  double turn_deg = 0;
};
// `world_from_marker` and `corner_world`: the TRUE marker (the renderer's).
LandmarkTruth TrueLandmark(const Scene& scene, const LandmarkSensor& sensor, const Rigid3& world_from_marker,
                           const Vec3& corner_world);

// The object's sensor mounting after its re-attachment (objects[].reattach), before any slip: on the object's
// surface, at least 15 mm and 20 deg from object.object_from_marker. Equals object_from_marker without reattach.
Rigid3 ReattachedObjectFromMarker(const Scene& scene, const ObjectOptions& object);
// The mounting (before slip) during recording `label`: the re-attached one for takes from reattach.before_take on.
Rigid3 MountFor(const Scene& scene, const ObjectOptions& object, const std::string& label);

}  // namespace closecap::synth
