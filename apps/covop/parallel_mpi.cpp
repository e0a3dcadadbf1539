// The MPI build of parallel.hpp: points are split across ranks; rank 0 gathers the
// serialized results (MPI_Gather of the lengths, then MPI_Gatherv of the bytes).
#include <mpi.h>

#include <stdexcept>
#include <string>

#include "parallel.hpp"

namespace covop::app {

std::string parallel_backend() {
  char version[MPI_MAX_LIBRARY_VERSION_STRING];
  int length = 0;
  MPI_Get_library_version(version, &length);
  std::string text(version, static_cast<std::size_t>(length));
  const auto end = text.find_first_of(",\n");
  return end == std::string::npos ? text : text.substr(0, end);
}

Parallel parallel_start() {
  int initialised = 0;
  MPI_Initialized(&initialised);
  if (!initialised) MPI_Init(nullptr, nullptr);
  Parallel p;
  p.mpi = true;
  MPI_Comm_rank(MPI_COMM_WORLD, &p.rank);
  MPI_Comm_size(MPI_COMM_WORLD, &p.size);
  return p;
}

void parallel_stop(const Parallel& parallel) {
  int finalised = 0;
  MPI_Finalized(&finalised);
  if (parallel.mpi && !finalised) MPI_Finalize();
}

std::vector<std::string> gather_to_root(const Parallel& parallel, const std::string& mine) {
  if (parallel.size == 1) return {mine};
  const int length = static_cast<int>(mine.size());
  std::vector<int> lengths(parallel.rank == 0 ? parallel.size : 0);
  MPI_Gather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
  std::vector<int> offsets;
  std::string all;
  if (parallel.rank == 0) {
    offsets.resize(parallel.size);
    int total = 0;
    for (int r = 0; r < parallel.size; ++r) {
      offsets[r] = total;
      total += lengths[r];
    }
    all.resize(static_cast<std::size_t>(total));
  }
  MPI_Gatherv(mine.data(), length, MPI_CHAR, all.data(), lengths.data(), offsets.data(), MPI_CHAR, 0, MPI_COMM_WORLD);
  std::vector<std::string> out;
  if (parallel.rank == 0)
    for (int r = 0; r < parallel.size; ++r) out.push_back(all.substr(offsets[r], lengths[r]));
  return out;
}

void parallel_abort(const Parallel& parallel, int code) {
  if (parallel.mpi && parallel.size > 1) MPI_Abort(MPI_COMM_WORLD, code);
}

}  // namespace covop::app
