// CSV input and output of the field calibration commands.
//
// Calibration CSV (closecap field-calibrate), header required, columns in any
// order, extra columns ignored:
//   position,sensor,true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz,
//   meas_x,meas_y,meas_z,meas_qw,meas_qx,meas_qy,meas_qz
// position: pole position id (any text without commas); sensor: index along
// the pole, 0 = base; true_*: the surveyed pose, meas_*: the tracker's
// reading, both transmitter_from_sensor; positions in the file's units
// (default metres), quaternions w,x,y,z (unit norm within 1 %). Normally one
// row per averaged pole sensor; several rows with the same (position, sensor)
// are taken as that sensor's stream of samples and averaged robustly
// (AveragePoses); their true pose must agree as printed (within half a unit in
// the 6th decimal for positions, in the 8th for quaternion components; q and
// -q agree).
//
// Tracker CSV (closecap field-correct, the liberty2csv format):
//   frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz
// The corrected file has the same columns plus `extrapolated` (0/1); frame,
// station and timestamp_ms are copied verbatim.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "pipeline/status.h"
#include "stages/field_calibration/field_calibration.h"

namespace closecap::field_calibration {

// Metres per unit for "m", "cm", "mm", "in".
Result<double> MetresPerUnit(const std::string& units);

struct CalibrationCsv {
  std::vector<CalibrationPoint> points;  // one per (position, sensor), in order of first appearance
  int num_rows = 0;                      // data rows read
  int num_rejected = 0;                  // samples rejected while averaging repeated rows
};

// `source` names the file in error messages ("<source>:<line>: ...").
Result<CalibrationCsv> ParseCalibrationCsv(std::string_view text, const std::string& source,
                                           double metres_per_unit, const AveragingOptions& averaging = {});
Result<CalibrationCsv> ReadCalibrationCsv(const std::string& path, double metres_per_unit,
                                          const AveragingOptions& averaging = {});

struct CorrectCsvStats {
  int rows = 0;
  int extrapolated = 0;
};

// Corrects every row; returns the output CSV text.
Result<std::string> CorrectTrackerCsv(const FieldCorrection& correction, std::string_view text,
                                      const std::string& source, double metres_per_unit,
                                      CorrectCsvStats* stats = nullptr);
// Reads `in_path`, writes `out_path` atomically.
Status CorrectTrackerCsvFile(const FieldCorrection& correction, const std::string& in_path,
                             const std::string& out_path, double metres_per_unit,
                             CorrectCsvStats* stats = nullptr);

}  // namespace closecap::field_calibration
