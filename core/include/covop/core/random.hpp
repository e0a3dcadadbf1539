#pragma once
/** \file
 * \brief Counter-based random numbers: PhiloxStream (Random123's Philox2x64-10) and normal
 * matrices drawn from it.
 *
 * Counter-based random numbers (Random123's Philox2x64-10; Salmon et al., SC'11).
 * Draw \f$i\f$ of stream \f$s\f$ under seed \f$k\f$ is a pure function of \f$(k, s, i)\f$: results
 * are bit-identical for any thread or process count, and any draw can be replayed from
 * (seed, stream, index) alone. Streams are typically trajectory indices.
 */
#include <array>
#include <cstdint>
#include <utility>

#include "covop/core/types.hpp"

namespace covop {

class PhiloxStream {
 public:
  PhiloxStream(std::uint64_t seed, std::uint64_t stream) : seed_(seed), stream_(stream) {}
  std::uint64_t seed() const { return seed_; }
  std::uint64_t stream() const { return stream_; }

  /// The 128 random bits of counter `index`.
  std::array<std::uint64_t, 2> bits(std::uint64_t index) const;
  /// Uniform on the open interval (0, 1), from the first word of counter `index`.
  double uniform(std::uint64_t index) const;
  /// Two independent standard normals (Box-Muller on both words of counter `index`).
  std::pair<double, double> normal_pair(std::uint64_t index) const;

 private:
  std::uint64_t seed_;
  std::uint64_t stream_;
};

/// rows x cols i.i.d. \f$\mathcal{N}(0, 1)\f$, filled column-major, two entries per counter.
Matrix standard_normal_matrix(int rows, int cols, std::uint64_t seed, std::uint64_t stream);

}  // namespace covop
