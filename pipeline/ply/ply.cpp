#include "pipeline/ply/ply.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <sstream>

namespace closecap {
namespace {

enum class Format { kAscii, kBinaryLE, kBinaryBE };
enum class Scalar { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

struct Property {
  std::string name;
  Scalar type = Scalar::kFloat32;
  bool is_list = false;
  Scalar count_type = Scalar::kUInt8;
};

struct Element {
  std::string name;
  size_t count = 0;
  std::vector<Property> properties;
};

bool ParseScalar(const std::string& s, Scalar* out) {
  static const std::pair<const char*, Scalar> kNames[] = {
      {"char", Scalar::kInt8},     {"int8", Scalar::kInt8},      {"uchar", Scalar::kUInt8},
      {"uint8", Scalar::kUInt8},   {"short", Scalar::kInt16},    {"int16", Scalar::kInt16},
      {"ushort", Scalar::kUInt16}, {"uint16", Scalar::kUInt16},  {"int", Scalar::kInt32},
      {"int32", Scalar::kInt32},   {"uint", Scalar::kUInt32},    {"uint32", Scalar::kUInt32},
      {"float", Scalar::kFloat32}, {"float32", Scalar::kFloat32}, {"double", Scalar::kFloat64},
      {"float64", Scalar::kFloat64}};
  for (const auto& [n, t] : kNames) {
    if (s == n) {
      *out = t;
      return true;
    }
  }
  return false;
}

size_t ScalarSize(Scalar t) {
  switch (t) {
    case Scalar::kInt8: case Scalar::kUInt8: return 1;
    case Scalar::kInt16: case Scalar::kUInt16: return 2;
    case Scalar::kInt32: case Scalar::kUInt32: case Scalar::kFloat32: return 4;
    case Scalar::kFloat64: return 8;
  }
  return 4;
}

// Sequential reader over the body; every failure names the file and position.
class Body {
 public:
  Body(const std::string& data, size_t pos, Format format, std::string file)
      : data_(data), pos_(pos), format_(format), file_(std::move(file)) {}

  Status Read(Scalar t, double* out) {
    if (format_ == Format::kAscii) return ReadAscii(out);
    size_t n = ScalarSize(t);
    if (pos_ + n > data_.size())
      return DataLoss(file_ + ": truncated PLY body at byte " + std::to_string(pos_));
    unsigned char b[8];
    std::memcpy(b, data_.data() + pos_, n);
    pos_ += n;
    bool host_le = true;
    {
      uint16_t one = 1;
      unsigned char c;
      std::memcpy(&c, &one, 1);
      host_le = c == 1;
    }
    bool file_le = format_ == Format::kBinaryLE;
    if (host_le != file_le) std::reverse(b, b + n);
    switch (t) {
      case Scalar::kInt8: { int8_t v; std::memcpy(&v, b, 1); *out = v; break; }
      case Scalar::kUInt8: { uint8_t v; std::memcpy(&v, b, 1); *out = v; break; }
      case Scalar::kInt16: { int16_t v; std::memcpy(&v, b, 2); *out = v; break; }
      case Scalar::kUInt16: { uint16_t v; std::memcpy(&v, b, 2); *out = v; break; }
      case Scalar::kInt32: { int32_t v; std::memcpy(&v, b, 4); *out = v; break; }
      case Scalar::kUInt32: { uint32_t v; std::memcpy(&v, b, 4); *out = v; break; }
      case Scalar::kFloat32: { float v; std::memcpy(&v, b, 4); *out = v; break; }
      case Scalar::kFloat64: { double v; std::memcpy(&v, b, 8); *out = v; break; }
    }
    return Status::Ok();
  }
  size_t pos() const { return pos_; }

 private:
  Status ReadAscii(double* out) {
    while (pos_ < data_.size() && std::isspace(static_cast<unsigned char>(data_[pos_]))) ++pos_;
    if (pos_ >= data_.size())
      return DataLoss(file_ + ": truncated ascii PLY body at byte " + std::to_string(pos_));
    const char* begin = data_.c_str() + pos_;
    char* end = nullptr;
    double v = std::strtod(begin, &end);
    if (end == begin)
      return DataLoss(file_ + ": bad number in ascii PLY body at byte " + std::to_string(pos_));
    pos_ += static_cast<size_t>(end - begin);
    *out = v;
    return Status::Ok();
  }

  const std::string& data_;
  size_t pos_;
  Format format_;
  std::string file_;
};

struct Parsed {
  std::vector<Eigen::Vector3d> points, normals;
  std::vector<Rgb8> colors;
  std::vector<Eigen::Vector3i> faces;
};

Result<Parsed> Parse(const fs::path& path) {
  const std::string file = path.string();
  CLOSECAP_ASSIGN_OR_RETURN(std::string data, ReadFile(path));
  if (data.compare(0, 3, "ply") != 0) return DataLoss(file + ": not a PLY file (no 'ply' magic)");
  size_t header_end = data.find("end_header");
  if (header_end == std::string::npos) return DataLoss(file + ": PLY header has no end_header");
  size_t body = data.find('\n', header_end);
  if (body == std::string::npos) return DataLoss(file + ": PLY header not terminated");
  ++body;
  std::istringstream header(data.substr(0, header_end));
  std::string line;
  Format format = Format::kAscii;
  bool have_format = false;
  std::vector<Element> elements;
  int line_no = 0;
  while (std::getline(header, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    auto bad = [&](const std::string& why) {
      return DataLoss(file + ": PLY header line " + std::to_string(line_no) + ": " + why);
    };
    if (kw == "format") {
      std::string f;
      ls >> f;
      if (f == "ascii") format = Format::kAscii;
      else if (f == "binary_little_endian") format = Format::kBinaryLE;
      else if (f == "binary_big_endian") format = Format::kBinaryBE;
      else return bad("unknown format '" + f + "'");
      have_format = true;
    } else if (kw == "element") {
      Element e;
      long long count = -1;
      ls >> e.name >> count;
      if (count < 0) return bad("bad element count");
      e.count = static_cast<size_t>(count);
      elements.push_back(e);
    } else if (kw == "property") {
      if (elements.empty()) return bad("property before any element");
      Property p;
      std::string t;
      ls >> t;
      if (t == "list") {
        std::string ct, vt;
        ls >> ct >> vt >> p.name;
        if (!ParseScalar(ct, &p.count_type) || !ParseScalar(vt, &p.type)) return bad("bad list types");
        p.is_list = true;
      } else {
        ls >> p.name;
        if (!ParseScalar(t, &p.type)) return bad("unknown property type '" + t + "'");
      }
      elements.back().properties.push_back(p);
    }
  }
  if (!have_format) return DataLoss(file + ": PLY header has no format line");

  Parsed out;
  Body reader(data, body, format, file);
  for (const Element& e : elements) {
    const bool is_vertex = e.name == "vertex";
    const bool is_face = e.name == "face";
    int ix = -1, iy = -1, iz = -1, inx = -1, iny = -1, inz = -1, ir = -1, ig = -1, ib = -1, ifl = -1;
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const std::string& n = e.properties[k].name;
      int ik = static_cast<int>(k);
      if (n == "x") ix = ik; else if (n == "y") iy = ik; else if (n == "z") iz = ik;
      else if (n == "nx") inx = ik; else if (n == "ny") iny = ik; else if (n == "nz") inz = ik;
      else if (n == "red" || n == "r" || n == "diffuse_red") ir = ik;
      else if (n == "green" || n == "g" || n == "diffuse_green") ig = ik;
      else if (n == "blue" || n == "b" || n == "diffuse_blue") ib = ik;
      else if (n == "vertex_indices" || n == "vertex_index") ifl = ik;
    }
    if (is_vertex && (ix < 0 || iy < 0 || iz < 0))
      return DataLoss(file + ": PLY vertex element lacks x, y or z");
    const bool want_normals = is_vertex && inx >= 0 && iny >= 0 && inz >= 0;
    const bool want_colors = is_vertex && ir >= 0 && ig >= 0 && ib >= 0;
    if (is_vertex) {
      out.points.reserve(e.count);
      if (want_normals) out.normals.reserve(e.count);
      if (want_colors) out.colors.reserve(e.count);
    }
    std::vector<double> vals(e.properties.size());
    std::vector<int> list;
    for (size_t i = 0; i < e.count; ++i) {
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const Property& p = e.properties[k];
        if (!p.is_list) {
          Status st = reader.Read(p.type, &vals[k]);
          if (!st.ok()) return st.WithContext("element " + e.name + " #" + std::to_string(i));
          continue;
        }
        double cnt = 0;
        CLOSECAP_RETURN_IF_ERROR(reader.Read(p.count_type, &cnt));
        if (cnt < 0 || cnt > 1e6)
          return DataLoss(file + ": bad list length in element " + e.name + " #" + std::to_string(i));
        list.clear();
        for (int j = 0; j < static_cast<int>(cnt); ++j) {
          double v = 0;
          CLOSECAP_RETURN_IF_ERROR(reader.Read(p.type, &v));
          list.push_back(static_cast<int>(v));
        }
        if (is_face && static_cast<int>(k) == ifl) {
          if (list.size() < 3)
            return DataLoss(file + ": face #" + std::to_string(i) + " has fewer than 3 vertices");
          for (size_t j = 1; j + 1 < list.size(); ++j)
            out.faces.emplace_back(list[0], list[j], list[j + 1]);
        }
      }
      if (is_vertex) {
        out.points.emplace_back(vals[ix], vals[iy], vals[iz]);
        if (want_normals) out.normals.emplace_back(vals[inx], vals[iny], vals[inz]);
        if (want_colors) {
          auto c8 = [&](int idx) {
            double v = vals[idx];
            // Float colours are in [0, 1].
            if (e.properties[idx].type == Scalar::kFloat32 || e.properties[idx].type == Scalar::kFloat64)
              v *= 255.0;
            return static_cast<uint8_t>(std::lround(std::clamp(v, 0.0, 255.0)));
          };
          out.colors.push_back({c8(ir), c8(ig), c8(ib)});
        }
      }
    }
  }
  for (const auto& p : out.points) {
    if (!p.allFinite()) return DataLoss(file + ": PLY has a non-finite vertex coordinate");
  }
  const int nv = static_cast<int>(out.points.size());
  for (size_t i = 0; i < out.faces.size(); ++i) {
    const auto& f = out.faces[i];
    if (f.minCoeff() < 0 || f.maxCoeff() >= nv)
      return DataLoss(file + ": face #" + std::to_string(i) + " has a vertex index out of range");
  }
  return out;
}

void PutF(std::string* s, double v) {
  float f = static_cast<float>(v);
  char b[4];
  std::memcpy(b, &f, 4);
  s->append(b, 4);  // x86/ARM little endian hosts only; checked below.
}
void PutI(std::string* s, int32_t v) {
  char b[4];
  std::memcpy(b, &v, 4);
  s->append(b, 4);
}

std::string Header(const PlyWriteOptions& o, size_t nv, bool normals, bool colors, size_t nf) {
  std::string h = "ply\nformat binary_little_endian 1.0\n";
  for (const auto& c : o.comments) h += "comment " + c + "\n";
  h += "element vertex " + std::to_string(nv) + "\n";
  h += "property float x\nproperty float y\nproperty float z\n";
  if (normals) h += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors) h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (nf > 0) h += "element face " + std::to_string(nf) + "\nproperty list uchar int vertex_indices\n";
  h += "end_header\n";
  return h;
}

std::string Encode(const std::vector<Eigen::Vector3d>& pts, const std::vector<Eigen::Vector3d>& normals,
                   const std::vector<Rgb8>& colors, const std::vector<Eigen::Vector3i>* faces,
                   const PlyWriteOptions& o) {
  static_assert(sizeof(float) == 4, "float32 expected");
  const bool wn = !pts.empty() && normals.size() == pts.size();
  const bool wc = !pts.empty() && colors.size() == pts.size();
  const size_t nf = faces ? faces->size() : 0;
  std::string s = Header(o, pts.size(), wn, wc, nf);
  s.reserve(s.size() + pts.size() * (12 + (wn ? 12 : 0) + (wc ? 3 : 0)) + nf * 13);
  for (size_t i = 0; i < pts.size(); ++i) {
    for (int k = 0; k < 3; ++k) PutF(&s, pts[i][k]);
    if (wn)
      for (int k = 0; k < 3; ++k) PutF(&s, normals[i][k]);
    if (wc) s.append(reinterpret_cast<const char*>(colors[i].data()), 3);
  }
  for (size_t i = 0; i < nf; ++i) {
    s.push_back(static_cast<char>(3));
    for (int k = 0; k < 3; ++k) PutI(&s, (*faces)[i][k]);
  }
  return s;
}

}  // namespace

Result<PointCloud> ReadPlyPointCloud(const fs::path& path) {
  CLOSECAP_ASSIGN_OR_RETURN(Parsed p, Parse(path));
  PointCloud c;
  c.points = std::move(p.points);
  c.normals = std::move(p.normals);
  c.colors = std::move(p.colors);
  return c;
}

Result<TriangleMesh> ReadPlyMesh(const fs::path& path) {
  CLOSECAP_ASSIGN_OR_RETURN(Parsed p, Parse(path));
  TriangleMesh m;
  m.vertices = std::move(p.points);
  m.normals = std::move(p.normals);
  m.colors = std::move(p.colors);
  m.faces = std::move(p.faces);
  return m;
}

std::string EncodePlyPointCloud(const PointCloud& c, const PlyWriteOptions& o) {
  return Encode(c.points, c.normals, c.colors, nullptr, o);
}
std::string EncodePlyMesh(const TriangleMesh& m, const PlyWriteOptions& o) {
  return Encode(m.vertices, m.normals, m.colors, &m.faces, o);
}

Status WritePlyPointCloud(const fs::path& path, const PointCloud& c, const PlyWriteOptions& o) {
  return WriteFileAtomic(path, EncodePlyPointCloud(c, o));
}
Status WritePlyMesh(const fs::path& path, const TriangleMesh& m, const PlyWriteOptions& o) {
  return WriteFileAtomic(path, EncodePlyMesh(m, o));
}

}  // namespace closecap
