// LIBERTY parser throughput: the streaming parser against sscanf and iostream
// baselines on the same in-memory stream (16 stations, 240 Hz, items 2,7,8,9,1,
// cm), plus a bounded-memory check (peak RSS while streaming a large input).
//
//   build/bench/liberty_bench                      # benchmarks + ratios
//   build/bench/liberty_bench --memory_check_mb=500
//   build/bench/liberty_bench --write_stream=/tmp/big.txt --stream_mb=1000
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <sstream>
#include <string>

#include "pipeline/liberty/liberty_parser.h"
#include "pipeline/liberty/liberty_synthetic.h"

namespace lib = closecap::liberty;

namespace {

constexpr int kSeconds = 40;  // 40 s at 240 Hz x 16 stations

lib::Format BenchFormat() {
  lib::Format f;
  f.items = {2, 7, 8, 9, 1};
  f.units = lib::Units::kCentimetres;
  f.header = lib::HeaderStyle::kFiveByte;
  f.command_letter = 'P';
  return f;
}

lib::SyntheticStreamOptions BenchStream(int frames) {
  lib::SyntheticStreamOptions o;
  o.stations.clear();
  for (int s = 1; s <= 16; ++s) o.stations.push_back(s);
  o.frames = frames;
  o.rate_hz = 240;
  o.first_frame_count = 1000;
  o.seed = 3;
  return o;
}

const std::string& Stream() {
  static const std::string s = lib::SyntheticStream(BenchFormat(), BenchStream(240 * kSeconds));
  return s;
}

lib::ParserOptions BenchOptions() {
  lib::ParserOptions o;
  o.items = {2, 7, 8, 9, 1};
  o.units = lib::Units::kCentimetres;
  return o;
}

// What every parser computes, so that the comparison is like for like.
struct Digest {
  uint64_t records = 0;
  double sum = 0;
  void Add(int station, double x, double y, double z, double qw, double qx, double qy, double qz,
           uint64_t ts, uint64_t frame) {
    ++records;
    sum += station + x + y + z + qw + qx + qy + qz + 1e-6 * static_cast<double>(ts + frame);
  }
};

struct DigestSink : lib::Sink {
  Digest d;
  void OnSample(const lib::Sample& s) override {
    // Positions back in device units for the same sum as the baselines.
    d.Add(s.station, s.position_m.x() * 100, s.position_m.y() * 100, s.position_m.z() * 100,
          s.orientation.w(), s.orientation.x(), s.orientation.y(), s.orientation.z(), s.timestamp_ms, s.frame);
  }
};

Digest RunParser(const std::string& data, size_t chunk) {
  DigestSink sink;
  auto p = lib::Parser::Create(BenchOptions(), &sink);
  if (!p.ok()) std::abort();
  for (size_t i = 0; i < data.size(); i += chunk) (*p)->Feed(data.data() + i, std::min(chunk, data.size() - i));
  (*p)->Finish();
  return sink.d;
}

// Baseline 1: split lines, sscanf each (copy to a NUL-terminated buffer first).
Digest RunSscanf(const std::string& data) {
  Digest d;
  const char* p = data.data();
  const char* end = p + data.size();
  char line[1024];
  while (p < end) {
    const char* nl = static_cast<const char*>(std::memchr(p, '\n', static_cast<size_t>(end - p)));
    if (!nl) nl = end;
    size_t len = std::min<size_t>(static_cast<size_t>(nl - p), sizeof(line) - 1);
    std::memcpy(line, p, len);
    line[len] = '\0';
    p = nl + 1;
    int station;
    char cmd, err;
    double x, y, z, qw, qx, qy, qz;
    unsigned ts, fc;
    if (std::sscanf(line, "%2d%c%c %lf %lf %lf %lf %lf %lf %lf %u %u", &station, &cmd, &err, &x, &y, &z, &qw,
                    &qx, &qy, &qz, &ts, &fc) == 12) {
      double n = std::sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
      d.Add(station, x, y, z, qw / n, qx / n, qy / n, qz / n, ts, fc);
    }
  }
  return d;
}

// Baseline 2: std::getline + std::istringstream >> per field.
Digest RunIostream(const std::string& data) {
  Digest d;
  std::istringstream in(data);
  std::string line;
  while (std::getline(in, line)) {
    if (line.size() < 5) continue;
    int station = std::stoi(line.substr(0, 2));
    std::istringstream fields(line.substr(5));
    double x, y, z, qw, qx, qy, qz;
    unsigned ts, fc;
    if (fields >> x >> y >> z >> qw >> qx >> qy >> qz >> ts >> fc) {
      double n = std::sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
      d.Add(station, x, y, z, qw / n, qx / n, qy / n, qz / n, ts, fc);
    }
  }
  return d;
}

void BM_Parser(benchmark::State& state) {
  const std::string& data = Stream();
  Digest d;
  for (auto _ : state) {
    d = RunParser(data, data.size());
    benchmark::DoNotOptimize(d.sum);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(data.size()));
  state.counters["records"] = static_cast<double>(d.records);
}
BENCHMARK(BM_Parser)->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_ParserChunked64K(benchmark::State& state) {
  const std::string& data = Stream();
  Digest d;
  for (auto _ : state) {
    d = RunParser(data, 1 << 16);
    benchmark::DoNotOptimize(d.sum);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(data.size()));
  state.counters["records"] = static_cast<double>(d.records);
}
BENCHMARK(BM_ParserChunked64K)->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_BaselineSscanf(benchmark::State& state) {
  const std::string& data = Stream();
  Digest d;
  for (auto _ : state) {
    d = RunSscanf(data);
    benchmark::DoNotOptimize(d.sum);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(data.size()));
  state.counters["records"] = static_cast<double>(d.records);
}
BENCHMARK(BM_BaselineSscanf)->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_BaselineIostream(benchmark::State& state) {
  const std::string& data = Stream();
  Digest d;
  for (auto _ : state) {
    d = RunIostream(data);
    benchmark::DoNotOptimize(d.sum);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(data.size()));
  state.counters["records"] = static_cast<double>(d.records);
}
BENCHMARK(BM_BaselineIostream)->Unit(benchmark::kMillisecond)->MinTime(2.0);

// Collects MB/s per benchmark so that main can print the ratios.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  // CPU-time based (like SetBytesProcessed): the machine is shared, wall time is not ours.
  std::map<std::string, double> mb_per_s;
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      if (r.iterations == 0 || r.cpu_accumulated_time <= 0 || r.run_type != Run::RT_Iteration) continue;
      std::string name = r.benchmark_name();
      name = name.substr(0, name.find('/'));
      double per_iter_s = r.cpu_accumulated_time / static_cast<double>(r.iterations);
      mb_per_s[name] = static_cast<double>(Stream().size()) / per_iter_s / 1e6;
    }
    ConsoleReporter::ReportRuns(runs);
  }
};

long PeakRssKb() {
  struct rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}

// Streams `mb` MB of freshly formatted records through the parser in 64 KB
// pieces (the input never exists in memory as a whole) and reports peak RSS.
int MemoryCheck(double mb) {
  lib::Format f = BenchFormat();
  lib::SyntheticStreamOptions so = BenchStream(240 * 60);
  DigestSink sink;
  auto p = lib::Parser::Create(BenchOptions(), &sink);
  long before = PeakRssKb();
  std::string chunk;
  uint64_t target = static_cast<uint64_t>(mb * 1e6), fed = 0;
  int frame = 0;
  std::vector<lib::StationState> states = lib::SyntheticFrame(so, 0);
  auto t0 = std::chrono::steady_clock::now();
  while (fed < target) {
    chunk.clear();
    while (chunk.size() < (1u << 16)) {
      // Cheap motion: reuse 1 s of trajectories, keep counters increasing.
      states = lib::SyntheticFrame(so, frame % 240);
      for (auto& s : states) {
        s.frame_count = 1000u + static_cast<uint32_t>(frame);
        s.timestamp_ms = static_cast<uint32_t>(std::llround(frame * 1000.0 / 240));
      }
      lib::AppendFrame(f, states, &chunk);
      ++frame;
    }
    (*p)->Feed(chunk);
    fed += chunk.size();
  }
  (*p)->Finish();
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  long after = PeakRssKb();
  const lib::Stats& st = (*p)->stats();
  std::printf("memory check: %.0f MB streamed (%llu records, %llu frames, %llu bad) in %.1f s; "
              "peak RSS %ld KB before, %ld KB after: growth %ld KB\n",
              static_cast<double>(fed) / 1e6, static_cast<unsigned long long>(st.records),
              static_cast<unsigned long long>(st.frames), static_cast<unsigned long long>(st.bad_records), secs,
              before, after, after - before);
  return st.bad_records == 0 && st.gaps == 0 ? 0 : 1;
}

int WriteStream(const char* path, double mb) {
  std::FILE* out = std::fopen(path, "wb");
  if (!out) {
    std::perror(path);
    return 1;
  }
  lib::Format f = BenchFormat();
  lib::SyntheticStreamOptions so = BenchStream(240);
  std::string chunk;
  uint64_t target = static_cast<uint64_t>(mb * 1e6), written = 0;
  int frame = 0;
  while (written < target) {
    chunk.clear();
    while (chunk.size() < (1u << 20)) {
      auto states = lib::SyntheticFrame(so, frame % 240);
      for (auto& s : states) {
        s.frame_count = 1000u + static_cast<uint32_t>(frame);
        s.timestamp_ms = static_cast<uint32_t>(std::llround(frame * 1000.0 / 240));
      }
      lib::AppendFrame(f, states, &chunk);
      ++frame;
    }
    std::fwrite(chunk.data(), 1, chunk.size(), out);
    written += chunk.size();
  }
  std::fclose(out);
  std::printf("wrote %s: %.0f MB, %d frames x 16 stations, items 2,7,8,9,1, cm\n", path,
              static_cast<double>(written) / 1e6, frame);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--parse_loops=", 14) == 0) {  // for perf stat / profiling
      const std::string& data = Stream();
      double sum = 0;
      const bool sscanf_baseline = argc > i + 1 && std::strcmp(argv[i + 1], "sscanf") == 0;
      for (int k = std::atoi(argv[i] + 14); k > 0; --k)
        sum += sscanf_baseline ? RunSscanf(data).sum : RunParser(data, data.size()).sum;
      std::printf("%f\n", sum);
      return 0;
    }
    if (std::strncmp(argv[i], "--memory_check_mb=", 18) == 0) return MemoryCheck(std::atof(argv[i] + 18));
    if (std::strncmp(argv[i], "--write_stream=", 15) == 0) {
      double mb = 1000;
      for (int j = 1; j < argc; ++j)
        if (std::strncmp(argv[j], "--stream_mb=", 12) == 0) mb = std::atof(argv[j] + 12);
      return WriteStream(argv[i] + 15, mb);
    }
  }
  // All parsers must agree before their speeds mean anything.
  const std::string& data = Stream();
  Digest a = RunParser(data, data.size()), b = RunSscanf(data), c = RunIostream(data);
  Digest d = RunParser(data, 4096);
  std::printf("stream: %.2f MB, %llu records; digests parser %.6f, sscanf %.6f, iostream %.6f\n",
              static_cast<double>(data.size()) / 1e6, static_cast<unsigned long long>(a.records), a.sum, b.sum,
              c.sum);
  if (a.records != 16ull * 240 * kSeconds || b.records != a.records || c.records != a.records ||
      d.records != a.records || std::fabs(a.sum - b.sum) > 1e-6 * std::fabs(a.sum) ||
      std::fabs(a.sum - c.sum) > 1e-6 * std::fabs(a.sum) || a.sum != d.sum) {
    std::fprintf(stderr, "parsers disagree: results not comparable\n");
    return 1;
  }
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  auto& m = reporter.mb_per_s;
  if (m.count("BM_Parser") && m.count("BM_BaselineSscanf") && m.count("BM_BaselineIostream")) {
    std::printf("\n(CPU time) parser %.0f MB/s (64 KB chunks %.0f MB/s); sscanf baseline %.1f MB/s, iostream %.1f MB/s\n",
                m["BM_Parser"], m["BM_ParserChunked64K"], m["BM_BaselineSscanf"], m["BM_BaselineIostream"]);
    std::printf("ratio parser/sscanf = %.1fx, parser/iostream = %.1fx (targets: >= 300 MB/s, >= 10x)\n",
                m["BM_Parser"] / m["BM_BaselineSscanf"], m["BM_Parser"] / m["BM_BaselineIostream"]);
  }
  benchmark::Shutdown();
  return 0;
}
