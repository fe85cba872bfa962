// Stage object_motion (take scope): objects.csv (world_from_object of every
// object of the take at every tracker frame) and qa.json. Reads the take's
// tracker samples, the session's field correction (optional) and world
// alignment, and template_alignment/poses.json (object_from_marker per
// object). poses.json is declared optional so a pipeline without the
// template_alignment stage still builds; then objects.csv holds only its
// header and qa.json says why (status "no_template_alignment"). Every row of
// objects.csv carries where its object's offset came from (method, confident,
// flag: object_motion.h FormatObjectsCsv), and a take whose object rests on a
// low-confidence or manual offset gets a run warning.
#include <cmath>

#include "pipeline/fs.h"
#include "pipeline/stage.h"
#include "stages/object_motion/object_motion.h"

namespace closecap::objectmotion {
namespace {

nlohmann::json PoseJson(const Rigid3& p) {
  Quat q = p.rotation;
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  return {{"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}},
          {"translation_m", {p.translation.x(), p.translation.y(), p.translation.z()}}};
}

class ObjectMotionStage : public Stage {
 public:
  std::string Name() const override { return "object_motion"; }
  int Version() const override { return 2; }  // v2: offset_method, offset_confident, flag columns
  Scope GetScope() const override { return Scope::kTake; }
  bool AppliesTo(const StageContext& ctx) const override { return !ctx.take->objects.empty(); }
  std::vector<InputDecl> Inputs() const override {
    return {{"tracker_import", "tracker.csv", Relation::kSame, false},
            {"field_calibration", "correction.json", Relation::kSession, /*optional=*/true},
            {"world_alignment", "world.json", Relation::kSession, false},
            {"template_alignment", "poses.json", Relation::kSame, /*optional=*/true}};
  }
  std::vector<std::string> Outputs() const override { return {"objects.csv", "qa.json"}; }
  nlohmann::json DefaultOptions() const override {
    // Same default as skeleton_ik, so hand and object see the same corrected field.
    return {{"correct_orientations", true}};
  }
  Status Run(const StageContext& ctx) const override {
    const std::string where = "session " + ctx.scope.session + ", take " + ctx.scope.take;
    const bool correct_orientations = ctx.options.at("correct_orientations").get<bool>();
    nlohmann::json qa = {{"session", ctx.scope.session}, {"take", ctx.scope.take}};
    auto poses_in = ctx.Inputs("template_alignment/poses.json");
    if (poses_in.empty()) {
      qa["status"] = "no_template_alignment";
      qa["message"] = "template_alignment/poses.json is not available (stage not in the pipeline): no object motion";
      ctx.Warn("object_motion " + where + ": no template_alignment/poses.json (template_alignment not in the "
               "pipeline): objects.csv holds only its header");
      CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "objects.csv", FormatObjectsCsv({})));
      return WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n");
    }
    CLOSECAP_ASSIGN_OR_RETURN(std::string poses_text, ReadFile(poses_in[0]->path));
    nlohmann::json poses = nlohmann::json::parse(poses_text, nullptr, false);
    if (poses.is_discarded()) return DataLoss(poses_in[0]->path.string() + ": not valid JSON");

    std::map<std::string, int> station_of_object;
    std::map<std::string, Rigid3> object_from_marker;
    std::map<std::string, OffsetSource> offset_source;
    for (const std::string& id : ctx.take->objects) {
      const ObjectConfig* o = ctx.session->FindObject(id);
      if (!o) return InvalidArgument(where + ": object " + id + " is not an object of the session");
      if (o->station <= 0) return InvalidArgument(where + ": object " + id + " has no sensor station");
      auto p = ParseObjectFromMarker(poses, id, poses_in[0]->path.string());
      if (!p.ok() && p.status().code() == StatusCode::kNotFound) {
        // template_alignment found no pose for this object (and none to carry over): no motion for it.
        ctx.Warn("object_motion " + where + ": object " + id + " skipped: " + p.status().message());
        qa["skipped"][id] = p.status().message();
        continue;
      }
      if (!p.ok()) return p.status().WithContext(where);
      auto src = ParseOffsetSource(poses, id, poses_in[0]->path.string());
      if (!src.ok()) return src.status().WithContext(where);
      station_of_object[id] = o->station;
      object_from_marker[id] = *p;
      offset_source[id] = *src;
    }

    CLOSECAP_ASSIGN_OR_RETURN(take_input::TakeSensorInputs inputs, take_input::LoadTakeSensorInputs(ctx));
    const auto& samples = inputs.samples;
    const auto& correction = inputs.correction;
    const Sim3& world_from_magnetic = inputs.world_from_magnetic;

    CLOSECAP_ASSIGN_OR_RETURN(auto tracks, TrackObjects(samples, station_of_object, object_from_marker,
                                                        correction ? &*correction : nullptr, world_from_magnetic,
                                                        correct_orientations, where));
    qa["status"] = "ok";
    qa["field_corrected"] = correction.has_value();
    qa["orientations_corrected"] = correction.has_value() && correct_orientations;
    qa["objects"] = nlohmann::json::object();
    for (auto& t : tracks) {
      t.offset = offset_source.at(t.id);
      const std::string flag = OffsetFlag(t.offset);
      if (flag != "ok")
        ctx.Warn("object_motion " + where + ": object " + t.id + " rests on a " +
                 (flag == "manual" ? std::string("manual") : flag == "low_confidence" ? "low-confidence" : "unscored") +
                 " offset (template_alignment method " + t.offset.method + "): its " + std::to_string(t.frames.size()) +
                 " rows of objects.csv are flagged " + flag);
      const auto& src = poses["objects"][t.id];
      nlohmann::json e = {{"station", t.station}, {"frames", t.frames.size()}, {"flag", flag},
                          {"object_from_marker", PoseJson(t.object_from_marker)}};
      for (const char* k : {"confident", "method", "fitness", "inlier_rmse_mm"})
        if (src.contains(k)) e[k] = src[k];
      qa["objects"][t.id] = e;
    }
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "objects.csv", FormatObjectsCsv(tracks)));
    return WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(ObjectMotionStage);

}  // namespace
}  // namespace closecap::objectmotion
