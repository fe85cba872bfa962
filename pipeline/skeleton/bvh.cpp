#include "pipeline/skeleton/bvh.h"

#include <cstdio>
#include <sstream>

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

int BvhFile::Find(const std::string& n) const {
  for (size_t j = 0; j < joints.size(); ++j)
    if (joints[j].name == n) return static_cast<int>(j);
  return -1;
}

Result<BvhFile> ParseBvh(const std::string& text, const std::string& path) {
  std::istringstream in(text);
  BvhFile b;
  std::string tok;
  std::vector<int> stack;
  int last = -1;
  bool in_end = false;
  in >> tok;
  if (tok != "HIERARCHY") return DataLoss(path + ": not a BVH file (no HIERARCHY)");
  while (in >> tok) {
    if (tok == "ROOT" || tok == "JOINT") {
      BvhJoint j;
      in >> j.name;
      j.parent = stack.empty() ? -1 : stack.back();
      b.joints.push_back(j);
      last = static_cast<int>(b.joints.size()) - 1;
    } else if (tok == "End") {
      in >> tok;  // Site
      in_end = true;
    } else if (tok == "{") {
      if (!in_end) stack.push_back(last);
    } else if (tok == "}") {
      if (in_end) {
        in_end = false;
      } else {
        if (stack.empty()) return DataLoss(path + ": unbalanced '}' in the hierarchy");
        stack.pop_back();
      }
    } else if (tok == "OFFSET") {
      Vec3 o;
      in >> o.x() >> o.y() >> o.z();
      if (in_end) {
        if (stack.empty()) return DataLoss(path + ": End Site outside a joint");
        b.joints[stack.back()].end_offset = o;
        b.joints[stack.back()].has_end = true;
      } else {
        if (b.joints.empty()) return DataLoss(path + ": OFFSET before any joint");
        b.joints.back().offset = o;
      }
    } else if (tok == "CHANNELS") {
      int n = 0;
      in >> n;
      if (b.joints.empty() || n < 0 || n > 6) return DataLoss(path + ": bad CHANNELS line");
      for (int i = 0; i < n; ++i) {
        in >> tok;
        b.joints.back().channels.push_back(tok);
      }
    } else if (tok == "MOTION") {
      break;
    }
  }
  if (b.joints.empty()) return DataLoss(path + ": no joints in the hierarchy");
  size_t nframes = 0;
  in >> tok >> nframes >> tok >> tok >> b.frame_time;  // Frames: N  Frame Time: t
  size_t nch = 0;
  for (const auto& j : b.joints) nch += j.channels.size();
  for (size_t f = 0; f < nframes; ++f) {
    std::vector<double> v(nch);
    for (auto& x : v)
      if (!(in >> x)) return DataLoss(path + ": frame " + std::to_string(f) + " is short");
    b.frames.push_back(std::move(v));
  }
  if (b.frames.empty() || !(b.frame_time > 0)) return DataLoss(path + ": no motion");
  return b;
}

Result<BvhFile> ReadBvhFile(const std::string& path) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  return ParseBvh(text, path);
}

BvhPose BvhFramePose(const BvhFile& b, const std::vector<double>& v) {
  BvhPose p;
  size_t k = 0;
  for (const auto& j : b.joints) {
    Quat q = Quat::Identity();
    for (const auto& c : j.channels) {
      const double x = v.at(k++);
      if (c == "Xposition") p.root.x() = x;
      else if (c == "Yposition") p.root.y() = x;
      else if (c == "Zposition") p.root.z() = x;
      else {  // channels compose left to right: R = R_first * R_second * R_third
        const Vec3 axis = c[0] == 'X' ? Vec3::UnitX() : c[0] == 'Y' ? Vec3::UnitY() : Vec3::UnitZ();
        q = q * Quat(Eigen::AngleAxisd(x * M_PI / 180.0, axis));
      }
    }
    p.local.push_back(q.normalized());
  }
  return p;
}

std::vector<Quat> BvhWorldRotations(const BvhFile& b, const BvhPose& p) {
  std::vector<Quat> w(b.joints.size());
  for (size_t j = 0; j < b.joints.size(); ++j)
    w[j] = b.joints[j].parent < 0 ? p.local[j] : (w[b.joints[j].parent] * p.local[j]).normalized();
  return w;
}

std::vector<Vec3> BvhWorldPositions(const BvhFile& b, const BvhPose& p, const std::vector<Quat>& w) {
  std::vector<Vec3> x(b.joints.size());
  for (size_t j = 0; j < b.joints.size(); ++j) {
    const int pj = b.joints[j].parent;
    x[j] = pj < 0 ? Vec3(p.root + b.joints[j].offset) : Vec3(x[pj] + w[pj] * b.joints[j].offset);
  }
  return x;
}

}  // namespace closecap::skeleton
