// QA plot of the field calibration: error vectors before and after correction.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>

#include "stages/field_calibration/field_calibration.h"

namespace closecap::field_calibration {

namespace {

std::string F(const char* fmt, double a) {
  char b[64];
  std::snprintf(b, sizeof b, fmt, a);
  return b;
}

std::string Xml(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else if (c == '"') o += "&quot;";
    else o += c;
  }
  return o;
}

// The largest "nice" length (1, 2, 5 x 10^k) not above x.
double NiceBelow(double x) {
  if (!(x > 0)) return 1.0;
  const double e = std::pow(10.0, std::floor(std::log10(x)));
  for (double m : {5.0, 2.0, 1.0})
    if (m * e <= x) return m * e;
  return e;
}

}  // namespace

std::string RenderQaSvg(const std::vector<CalibrationPoint>& pts, const FitReport& report) {
  // Top view: project along the pole axis (mean step between consecutive
  // sensors of a position), first in-plane axis as close to x as possible.
  std::map<std::pair<std::string, int>, Vec3> by_key;
  for (const auto& p : pts) by_key[{p.position, p.sensor}] = p.true_pose.translation;
  Vec3 axis = Vec3::Zero();
  for (const auto& [k, v] : by_key) {
    auto next = by_key.find({k.first, k.second + 1});
    if (next != by_key.end()) axis += next->second - v;
  }
  const Vec3 e3 = axis.norm() > 1e-9 ? axis.normalized() : Vec3::UnitZ();
  Vec3 e1 = Vec3::UnitX() - Vec3::UnitX().dot(e3) * e3;
  if (e1.norm() < 0.1) e1 = Vec3::UnitY() - Vec3::UnitY().dot(e3) * e3;
  e1.normalize();
  const Vec3 e2 = e3.cross(e1);

  std::vector<int> layers;
  for (const auto& p : pts) layers.push_back(p.sensor);
  std::sort(layers.begin(), layers.end());
  layers.erase(std::unique(layers.begin(), layers.end()), layers.end());

  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  double emax[2] = {0, 0};  // largest horizontal error drawn per row
  auto error_of = [&](size_t i, int row) -> Vec3 {
    if (row == 0) return pts[i].measured_pose.translation - pts[i].true_pose.translation;
    return i < report.lopo_position_residual_m.size() ? report.lopo_position_residual_m[i] : Vec3::Zero();
  };
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec3& t = pts[i].true_pose.translation;
    xmin = std::min(xmin, t.dot(e1)), xmax = std::max(xmax, t.dot(e1));
    ymin = std::min(ymin, t.dot(e2)), ymax = std::max(ymax, t.dot(e2));
    for (int row = 0; row < 2; ++row) {
      const Vec3 e = error_of(i, row);
      emax[row] = std::max(emax[row], std::hypot(e.dot(e1), e.dot(e2)));
    }
  }
  if (pts.empty()) xmin = ymin = 0, xmax = ymax = 1;
  const double span = std::max({xmax - xmin, ymax - ymin, 1e-3});
  const double panel = 300, pad = 60, top = 80, row_gap = 50;
  const double px_per_m = (panel - 2 * pad) / span;
  const int cols = std::max<int>(1, static_cast<int>(layers.size()));
  const double width = std::max(cols * panel, 900.0), height = top + 2 * (panel + row_gap);

  std::string s;
  s += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  s += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + F("%.0f", width) + "\" height=\"" +
       F("%.0f", height) + "\" viewBox=\"0 0 " + F("%.0f", width) + " " + F("%.0f", height) +
       "\" font-family=\"sans-serif\">\n";
  s += "<defs>\n";
  for (const char* c : {"red", "blue"})
    s += std::string("<marker id=\"head_") + c +
         "\" markerWidth=\"6\" markerHeight=\"6\" refX=\"5\" refY=\"3\" orient=\"auto\"><path d=\"M0,0 L6,3 L0,6 z\" fill=\"" +
         c + "\"/></marker>\n";
  s += "</defs>\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";

  const ModelReport* chosen = report.Chosen();
  std::string title = "Field calibration: raw RMS " + F("%.2f", report.raw_position_rms_m * 1e3) + " mm / " +
                      F("%.2f", report.raw_orientation_rms_rad * 180 / M_PI) + " deg";
  if (chosen)
    title += "; corrected (" + chosen->name + ", leave-one-position-out) RMS " +
             F("%.2f", chosen->lopo_position_rms_m * 1e3) + " mm / " +
             F("%.2f", chosen->lopo_orientation_rms_rad * 180 / M_PI) + " deg";
  s += "<text x=\"10\" y=\"22\" font-size=\"15\" font-weight=\"bold\">" + Xml(title) + "</text>\n";
  std::string others;
  for (const auto& m : report.models)
    others += m.name + ": " +
              (m.ok ? F("%.2f", m.lopo_position_rms_m * 1e3) + " mm / " +
                          F("%.2f", m.lopo_orientation_rms_rad * 180 / M_PI) + " deg"
                    : std::string("not fitted")) +
              "   ";
  s += "<text x=\"10\" y=\"42\" font-size=\"12\">leave-one-position-out RMS per model: " + Xml(others) +
       "</text>\n";
  s += "<text x=\"10\" y=\"60\" font-size=\"12\">top view along the pole axis, one panel per pole sensor; "
       "arrows: horizontal components of the position error (RMS figures are 3-D)</text>\n";

  const char* colors[2] = {"red", "blue"};
  const char* row_names[2] = {"before correction: measured - true",
                              "after correction: corrected - true, pole held out of the fit"};
  for (int row = 0; row < 2; ++row) {
    const double oy = top + row * (panel + row_gap);
    // The largest error of the row is drawn 45 px long; rows have their own scale.
    const double px_per_err_m = emax[row] > 0 ? 45.0 / emax[row] : 1e4;
    for (size_t li = 0; li < layers.size(); ++li) {
      const double ox = li * panel;
      s += "<g>\n<rect x=\"" + F("%.1f", ox + 4) + "\" y=\"" + F("%.1f", oy) + "\" width=\"" +
           F("%.1f", panel - 8) + "\" height=\"" + F("%.1f", panel) + "\" fill=\"none\" stroke=\"#bbb\"/>\n";
      s += "<text x=\"" + F("%.1f", ox + 12) + "\" y=\"" + F("%.1f", oy + 16) + "\" font-size=\"12\">pole sensor " +
           std::to_string(layers[li]) + "</text>\n";
      for (size_t i = 0; i < pts.size(); ++i) {
        if (pts[i].sensor != layers[li]) continue;
        const Vec3& t = pts[i].true_pose.translation;
        const double cx = ox + pad + (t.dot(e1) - xmin) * px_per_m;
        const double cy = oy + panel - pad - (t.dot(e2) - ymin) * px_per_m;
        s += "<circle cx=\"" + F("%.1f", cx) + "\" cy=\"" + F("%.1f", cy) + "\" r=\"2\" fill=\"#444\"/>\n";
        const Vec3 e = error_of(i, row);
        const double dx = e.dot(e1) * px_per_err_m, dy = -e.dot(e2) * px_per_err_m;
        if (std::hypot(dx, dy) < 0.5) continue;
        s += "<line x1=\"" + F("%.1f", cx) + "\" y1=\"" + F("%.1f", cy) + "\" x2=\"" + F("%.1f", cx + dx) +
             "\" y2=\"" + F("%.1f", cy + dy) + "\" stroke=\"" + colors[row] +
             "\" stroke-width=\"1.5\" marker-end=\"url(#head_" + colors[row] + ")\"/>\n";
      }
      s += "</g>\n";
    }
    // Row caption and its error scale bar.
    const double by = oy + panel + 22;
    const double err_len = NiceBelow(60.0 / px_per_err_m);
    s += "<line x1=\"20\" y1=\"" + F("%.1f", by) + "\" x2=\"" + F("%.1f", 20 + err_len * px_per_err_m) +
         "\" y2=\"" + F("%.1f", by) + "\" stroke=\"" + colors[row] + "\" stroke-width=\"3\"/>\n";
    s += "<text x=\"" + F("%.1f", 30 + 60) + "\" y=\"" + F("%.1f", by + 4) + "\" font-size=\"12\" fill=\"" +
         colors[row] + "\">error scale " + F("%g", err_len * 1e3) + " mm; " + row_names[row] + "</text>\n";
  }
  const double dist_len = NiceBelow(0.4 * (panel - 2 * pad) / px_per_m);
  const double dy = height - 8;
  s += "<line x1=\"" + F("%.1f", width - 260) + "\" y1=\"" + F("%.1f", dy - 4) + "\" x2=\"" +
       F("%.1f", width - 260 + dist_len * px_per_m) + "\" y2=\"" + F("%.1f", dy - 4) +
       "\" stroke=\"#666\" stroke-width=\"3\"/>\n";
  s += "<text x=\"" + F("%.1f", width - 150) + "\" y=\"" + F("%.1f", dy) + "\" font-size=\"12\">distance " +
       F("%g", dist_len) + " m</text>\n";
  s += "</svg>\n";
  return s;
}

}  // namespace closecap::field_calibration
