// Test helper: a small processed database as `closecap run` lays it out
// (docs/engine.md), without running the pipeline: cache/<key>/ entries with
// their files, manifest.json and outputs.sha256, and the database tree of
// relative symlinks into them. Two sessions, three objects, three takes; the
// takes' take.glb is the Khronos RiggedFigure sample (animated, skinned,
// tests/data/export_reference/), so a browser has a real animation to play.
#pragma once

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/fs.h"
#include "pipeline/hash.h"

namespace closecap::testing {

namespace fs = std::filesystem;

struct FakeNode {
  std::string key;
  std::map<std::string, std::string> files;
};

class FakeDatabase {
 public:
  explicit FakeDatabase(fs::path dir) : dir_(std::move(dir)) {}

  fs::path config() const { return dir_ / "db.yaml"; }
  fs::path output() const { return dir_ / "out"; }

  // Writes the config, the raw folders and every node. `variant` changes take s01/t01 (its IK result,
  // and with variant > 0 a warning): as if that take alone had been re-processed.
  void Build(int variant = 0) {
    fs::create_directories(dir_ / "raw" / "s01");
    fs::create_directories(dir_ / "raw" / "s02");
    Write(config(),
          "database: tiny\noutput: out\nsessions:\n"
          "  - id: s01\n    path: raw/s01\n"
          "    objects:\n      - {id: bottle, scan: scan_bottle, station: 13}\n      - {id: cup, scan: scan_cup, station: 14}\n"
          "    takes:\n      - {id: t01, objects: [bottle]}\n      - {id: t02, objects: [bottle, cup]}\n"
          "  - id: s02\n    path: raw/s02\n"
          "    objects:\n      - {id: pen, scan: scan_pen, station: 13}\n"
          "    takes:\n      - {id: t01, objects: [pen]}\n");
    auto glb = ReadFile(fs::path(CLOSECAP_SOURCE_DIR) / "tests/data/export_reference/RiggedFigure.glb");
    ASSERT_TRUE(glb.ok());
    struct Take {
      std::string session, take;
      std::vector<std::string> objects;
    };
    const std::vector<Take> takes = {{"s01", "t01", {"bottle"}}, {"s01", "t02", {"bottle", "cup"}}, {"s02", "t01", {"pen"}}};
    std::map<std::string, FakeNode> field, mesh;
    for (const std::string s : {"s01", "s02"}) {
      field[s] = Node("field_calibration", "session", s, "", "",
                      {{"correction.json", "{\"model\": \"poly3\"}\n"},
                       {"qa.json", "{\n  \"rms_before_mm\": 11.5,\n  \"rms_after_mm\": 1.25\n}\n"},
                       {"qa.svg", Svg("field calibration " + s)}},
                      {}, {});
    }
    for (const auto& [s, o] : std::vector<std::pair<std::string, std::string>>{{"s01", "bottle"}, {"s01", "cup"}, {"s02", "pen"}})
      mesh[s + "/" + o] = Node("poisson_mesh", "object", s, o, "",
                               {{"mesh.ply", "ply\nformat ascii 1.0\ncomment " + o +
                                                 "\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                                                 "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                                                 "0 0 0\n0.1 0 0\n0 0.1 0\n3 0 1 2\n"},
                                {"report.json", "{\"faces\": 1}\n"}},
                               {}, {});
    for (const auto& t : takes) {
      const bool changed = t.session == "s01" && t.take == "t01" && variant > 0;
      std::vector<std::string> ik_warnings;
      if (changed) ik_warnings.push_back("skeleton_ik: sensor right_index_tip fits to 9.1 mm RMS only");
      if (t.session == "s01" && t.take == "t02")
        ik_warnings.push_back("skeleton_ik: sensor left_thumb_tip fits to 8.0 mm RMS only");
      const std::string residual = changed ? std::to_string(2.5 + variant) : "1.75";
      FakeNode ik = Node("skeleton_ik", "take", t.session, "", t.take,
                         {{"joints.csv", "frame,time_s,Hips.tx\n0,0," + residual + "\n1,0.004,0.5\n"},
                          {"motion.bvh", "HIERARCHY\nROOT Hips\n"},
                          {"qa.json", "{\n  \"frames\": 300,\n  \"max_position_residual_mm\": " + residual +
                                          ",\n  \"root\": \"solved\",\n  \"sensors\": []\n}\n"},
                          {"qa.svg", Svg("skeleton_ik " + t.session + " " + t.take)},
                          {"skeleton.yaml", "name: adult\n"}},
                         {{"field_calibration/correction.json", field[t.session], "correction.json"}}, ik_warnings);
      FakeNode om = Node("object_motion", "take", t.session, "", t.take,
                         {{"objects.csv", "frame,object,x,y,z\n0," + t.objects[0] + ",0,0,0\n"},
                          {"qa.json", "{\n  \"status\": \"ok\",\n  \"objects\": {\"" + t.objects[0] +
                                          "\": {\"fitness\": 0.97, \"inlier_rmse_mm\": 1.2}}\n}\n"}},
                         {{"field_calibration/correction.json", field[t.session], "correction.json"}}, {});
      std::vector<Input> ex_in = {{"skeleton_ik/joints.csv", ik, "joints.csv"},
                                  {"object_motion/objects.csv", om, "objects.csv"}};
      for (const auto& o : t.objects) ex_in.push_back({"poisson_mesh/mesh.ply", mesh[t.session + "/" + o], "mesh.ply"});
      Node("export", "take", t.session, "", t.take,
           {{"take.glb", *glb},
            {"take.fbx", std::string("Kaydara FBX Binary (fake) ") + t.session + t.take},
            {"motion.bvh", "HIERARCHY\nROOT Hips\n"},
            {"report.json", "{\n  \"tracker_frames\": 300,\n  \"tracker_rate_hz\": 240.0,\n  \"keys\": 300,\n"
                            "  \"joints\": 19,\n  \"resample_error\": {\"max_mm\": 0.0, \"rms_mm\": 0.0}\n}\n"}},
           ex_in, {});
    }
  }

 private:
  struct Input {
    std::string name;
    FakeNode from;
    std::string file;
  };

  static void Write(const fs::path& p, const std::string& data) {
    fs::create_directories(p.parent_path());
    ASSERT_TRUE(WriteFileAtomic(p, data).ok()) << p;
  }
  static std::string Svg(const std::string& title) {
    return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"200\" height=\"60\"><text x=\"5\" y=\"30\">" + title +
           "</text></svg>\n";
  }

  // One cache entry and its database link. The key hashes everything that defines the node.
  FakeNode Node(const std::string& stage, const std::string& kind, const std::string& session,
                const std::string& object, const std::string& take, const std::map<std::string, std::string>& files,
                const std::vector<Input>& inputs, const std::vector<std::string>& warnings) {
    nlohmann::json in = nlohmann::json::array();
    for (const auto& i : inputs)
      in.push_back({{"name", i.name},
                    {"path", "cache/" + i.from.key + "/" + i.file},
                    {"sha256", Sha256Hex(i.from.files.at(i.file))}});
    nlohmann::json out = nlohmann::json::array();
    std::string sums;
    for (const auto& [f, data] : files) {
      out.push_back({{"file", f}, {"sha256", Sha256Hex(data)}, {"size", data.size()}});
      sums += Sha256Hex(data) + "  " + f + "\n";
    }
    const std::string scope = kind == "session" ? session : kind == "object" ? session + "/obj:" + object : session + "/" + take;
    FakeNode n;
    n.files = files;
    n.key = Sha256Hex(stage + "@" + scope + in.dump() + out.dump() + nlohmann::json(warnings).dump());
    nlohmann::json m = {{"closecap_manifest", 1},
                        {"node", stage + "@" + scope},
                        {"stage", stage},
                        {"version", 1},
                        {"key", n.key},
                        {"scope", {{"kind", kind}, {"session", session}, {"object", object}, {"take", take}}},
                        {"inputs", in},
                        {"outputs", out},
                        {"tool_version", "test"},
                        {"warnings", warnings}};
    const fs::path entry = output() / "cache" / n.key;
    if (!fs::exists(entry / "manifest.json")) {
      for (const auto& [f, data] : files) Write(entry / f, data);
      Write(entry / "outputs.sha256", sums);
      Write(entry / "manifest.json", m.dump(2) + "\n");
    }
    fs::path rel = kind == "session" ? fs::path(session) / stage
                   : kind == "object" ? fs::path(session) / "objects" / object / stage
                                      : fs::path(session) / "takes" / take / stage;
    fs::path up;
    for (auto it = rel.begin(); it != rel.end(); ++it) up /= "..";
    const fs::path link = output() / "database" / rel;
    fs::create_directories(link.parent_path());
    EXPECT_TRUE(ReplaceSymlink(up / "cache" / n.key, link).ok()) << link;
    return n;
  }

  fs::path dir_;
};

}  // namespace closecap::testing
