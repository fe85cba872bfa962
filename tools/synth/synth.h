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

#include <filesystem>
#include <string>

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

}  // namespace closecap::synth
