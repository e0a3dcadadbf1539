#pragma once
// Process-level parallelism of `covop verify`: MPI when covop is built with it
// (parallel_mpi.cpp), a single process otherwise (parallel_serial.cpp). A build without
// MPI started by mpirun with several ranks refuses: every rank would run the whole batch
// and write the same files.
#include <string>
#include <vector>

namespace covop::app {

struct Parallel {
  int rank = 0;
  int size = 1;
  bool mpi = false;  ///< built with MPI and initialised
};

/// "open-mpi 4.1" or "none".
std::string parallel_backend();
/// Initialises MPI (once) or, without MPI, checks that no multi-rank launcher started us
/// (InputError naming "mpirun" otherwise).
Parallel parallel_start();
void parallel_stop(const Parallel& parallel);
/// Rank 0 receives every rank's string in rank order (others get an empty vector).
std::vector<std::string> gather_to_root(const Parallel& parallel, const std::string& mine);
/// Ends every rank after a failure on one (MPI_Abort); no-op for a single process.
void parallel_abort(const Parallel& parallel, int code);

}  // namespace covop::app
