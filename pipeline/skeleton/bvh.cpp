#include "pipeline/skeleton/bvh.h"

#include <cstdio>

#include "pipeline/fs.h"

namespace closecap::skeleton {
namespace {

void Append(std::string* s, const char* fmt, double a, double b, double c, int prec) {
  char buf[160];
  std::snprintf(buf, sizeof buf, fmt, prec, a, prec, b, prec, c);
  *s += buf;
}

void WriteJoint(const Skeleton& sk, int j, int depth, const BvhOptions& o, std::string* out) {
  const Joint& jt = sk.joints[j];
  const std::string ind(2 * depth, ' ');
  if (jt.end_site) {
    *out += ind + "End Site\n" + ind + "{\n";
    Append(out, (ind + "  OFFSET %.*f %.*f %.*f\n").c_str(), jt.offset.x() * o.length_scale,
           jt.offset.y() * o.length_scale, jt.offset.z() * o.length_scale, o.precision);
    *out += ind + "}\n";
    return;
  }
  *out += ind + (jt.parent < 0 ? "ROOT " : "JOINT ") + jt.name + "\n" + ind + "{\n";
  const Vec3 off = jt.parent < 0 ? Vec3::Zero() : Vec3(jt.offset * o.length_scale);
  Append(out, (ind + "  OFFSET %.*f %.*f %.*f\n").c_str(), off.x(), off.y(), off.z(), o.precision);
  std::string ch;
  for (int a : jt.rotation_order) ch += std::string(" ") + static_cast<char>('X' + a) + "rotation";
  *out += ind + (jt.parent < 0 ? "  CHANNELS 6 Xposition Yposition Zposition" : "  CHANNELS 3") + ch + "\n";
  for (int c : jt.children) WriteJoint(sk, c, depth + 1, o, out);
  *out += ind + "}\n";
}

}  // namespace

Status BvhOptions::Check() const {
  if (!(length_scale > 0)) return InvalidArgument("BvhOptions.length_scale must be > 0");
  if (precision < 1 || precision > 12) return InvalidArgument("BvhOptions.precision must be in 1..12");
  return Status::Ok();
}

Result<std::string> FormatBvh(const Skeleton& sk, const std::vector<MotionFrame>& frames, double rate_hz,
                              const BvhOptions& o) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  if (sk.joints.empty()) return InvalidArgument("FormatBvh: empty skeleton");
  if (!(rate_hz > 0)) return InvalidArgument("FormatBvh: rate_hz must be > 0");
  std::string out = "HIERARCHY\n";
  WriteJoint(sk, 0, 0, o, &out);
  char buf[96];
  std::snprintf(buf, sizeof buf, "MOTION\nFrames: %zu\nFrame Time: %.9f\n", frames.size(), 1.0 / rate_hz);
  out += buf;
  // Depth-first order, as the hierarchy was written.
  std::vector<int> order;
  std::vector<int> stack = {0};
  while (!stack.empty()) {
    int j = stack.back();
    stack.pop_back();
    if (sk.joints[j].end_site) continue;
    order.push_back(j);
    for (auto it = sk.joints[j].children.rbegin(); it != sk.joints[j].children.rend(); ++it) stack.push_back(*it);
  }
  const double r2d = 180.0 / M_PI;
  for (size_t fi = 0; fi < frames.size(); ++fi) {
    const MotionFrame& f = frames[fi];
    if (f.angles.size() != sk.joints.size())
      return InvalidArgument("FormatBvh: frame " + std::to_string(fi) + " has " + std::to_string(f.angles.size()) +
                             " joint angles, skeleton '" + sk.name + "' has " + std::to_string(sk.joints.size()) +
                             " joints");
    std::string line;
    for (size_t k = 0; k < order.size(); ++k) {
      const Joint& jt = sk.joints[order[k]];
      Quat q = LocalRotation(jt, f.angles[order[k]]);
      if (jt.parent < 0) {
        const Rigid3 bvh_from_root = o.bvh_from_world * f.world_from_root;
        const Vec3 p = (bvh_from_root * jt.offset) * o.length_scale;
        Append(&line, "%.*f %.*f %.*f ", p.x(), p.y(), p.z(), o.precision);
        q = bvh_from_root.rotation * q;
      }
      const Vec3 e = RotationToEuler(q.toRotationMatrix(), jt.rotation_order) * r2d;
      const auto& ro = jt.rotation_order;
      Append(&line, "%.*f %.*f %.*f ", e[ro[0]], e[ro[1]], e[ro[2]], o.precision);
    }
    line.back() = '\n';
    out += line;
  }
  return out;
}

Status WriteBvh(const std::string& path, const Skeleton& sk, const std::vector<MotionFrame>& frames, double rate_hz,
                const BvhOptions& o) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, FormatBvh(sk, frames, rate_hz, o));
  Status st = WriteFileAtomic(path, text);
  if (!st.ok()) return st.WithContext("writing BVH " + path);
  return Status::Ok();
}

}  // namespace closecap::skeleton
