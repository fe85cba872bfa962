// Deterministic random numbers for the simulator.
//
// std::normal_distribution is implementation-defined, so the simulator uses its
// own generator (xoshiro256**, seeded through SplitMix64) and Box-Muller: the
// same seed gives the same numbers with any standard library. Every stream is
// derived from the scene seed and a label, so frames can be generated in any
// order or in parallel and still give the same bytes.
#pragma once

#include <cmath>
#include <cstdint>
#include <string_view>

namespace closecap::synth {

inline uint64_t SplitMix64(uint64_t* state) {
  uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// FNV-1a of a label, mixed with a seed and an index: the key of one stream.
inline uint64_t StreamKey(uint64_t seed, std::string_view label, uint64_t index = 0) {
  uint64_t h = 1469598103934665603ull;
  for (char c : label) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  uint64_t s = seed ^ h;
  uint64_t a = SplitMix64(&s);
  s = a ^ (index * 0xD1B54A32D192ED03ull);
  return SplitMix64(&s);
}

class Rng {
 public:
  explicit Rng(uint64_t key) {
    uint64_t s = key;
    for (auto& x : s_) x = SplitMix64(&s);
  }
  Rng(uint64_t seed, std::string_view label, uint64_t index = 0) : Rng(StreamKey(seed, label, index)) {}

  uint64_t Next() {
    const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = Rotl(s_[3], 45);
    return result;
  }
  // Uniform in [0, 1).
  double Uniform() { return static_cast<double>(Next() >> 11) * (1.0 / 9007199254740992.0); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Standard normal (Box-Muller; the second value is cached).
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1 = Uniform();
    double u2 = Uniform();
    if (u1 < 1e-300) u1 = 1e-300;
    double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * M_PI * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * M_PI * u2);
  }
  double Normal(double sigma) { return sigma * Normal(); }

 private:
  static uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t s_[4];
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace closecap::synth
