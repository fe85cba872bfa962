// CPU cost of writing one Kinect frame pair as PNG, as closecap-record does
// (zlib level 1, RLE strategy), against OpenCV's default strategy at level 1
// (the baseline) and level 3. Uses the Redwood frame when the shared data is
// there, else a synthetic one. Report: per-frame CPU time; at 30 fps the
// recorder needs 30 x that of CPU to keep every frame.
#include <benchmark/benchmark.h>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <vector>

namespace {

struct Frame {
  cv::Mat color, depth;
};

const Frame& TestFrame() {
  static Frame f = [] {
    Frame fr;
    std::filesystem::path d = std::filesystem::path(CLOSECAP_SHARED_DATA) / "rgbd_redwood";
    fr.color = cv::imread((d / "color" / "00000.jpg").string(), cv::IMREAD_COLOR);
    fr.depth = cv::imread((d / "depth" / "00000.png").string(), cv::IMREAD_UNCHANGED);
    if (fr.color.empty() || fr.depth.empty()) {
      fr.color = cv::Mat(480, 640, CV_8UC3);
      fr.depth = cv::Mat(480, 640, CV_16UC1);
      cv::randu(fr.color, 0, 255);
      cv::randu(fr.depth, 500, 4000);
    }
    return fr;
  }();
  return f;
}

void Encode(benchmark::State& state, std::vector<int> params) {
  const Frame& f = TestFrame();
  std::vector<uchar> a, b;
  size_t bytes = 0;
  for (auto _ : state) {
    cv::imencode(".png", f.color, a, params);
    cv::imencode(".png", f.depth, b, params);
    bytes = a.size() + b.size();
    benchmark::DoNotOptimize(a.data());
  }
  state.counters["KB_per_frame"] = static_cast<double>(bytes) / 1024.0;
}

void BM_Level1Default(benchmark::State& s) { Encode(s, {cv::IMWRITE_PNG_COMPRESSION, 1}); }
void BM_Level1Rle(benchmark::State& s) {
  Encode(s, {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_RLE});
}
void BM_Level3Default(benchmark::State& s) { Encode(s, {cv::IMWRITE_PNG_COMPRESSION, 3}); }

}  // namespace

BENCHMARK(BM_Level1Default)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Level1Rle)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Level3Default)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
