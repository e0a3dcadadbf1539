#include "covop/core/random.hpp"

#include <Random123/boxmuller.hpp>
#include <Random123/philox.h>
#include <Random123/u01fixedpt.h>

namespace covop {

std::array<std::uint64_t, 2> PhiloxStream::bits(std::uint64_t index) const {
  r123::Philox2x64 generator;
  const r123::Philox2x64::ctr_type counter = {{stream_, index}};
  const r123::Philox2x64::key_type key = {{seed_}};
  const r123::Philox2x64::ctr_type out = generator(counter, key);
  return {out[0], out[1]};
}

double PhiloxStream::uniform(std::uint64_t index) const {
  return u01fixedpt_open_open_64_double(bits(index)[0]);
}

std::pair<double, double> PhiloxStream::normal_pair(std::uint64_t index) const {
  const auto word = bits(index);
  const r123::double2 z = r123::boxmuller(word[0], word[1]);
  return {z.x, z.y};
}

Matrix standard_normal_matrix(int rows, int cols, std::uint64_t seed, std::uint64_t stream) {
  const PhiloxStream rng(seed, stream);
  Matrix M(rows, cols);
  double* data = M.data();
  const Eigen::Index size = M.size();
  for (Eigen::Index k = 0; k < size; k += 2) {
    const auto [a, b] = rng.normal_pair(static_cast<std::uint64_t>(k / 2));
    data[k] = a;
    if (k + 1 < size) data[k + 1] = b;
  }
  return M;
}

}  // namespace covop
