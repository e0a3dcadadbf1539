// The single-process build of parallel.hpp (covop built without MPI).
#include <cstdlib>
#include <string>

#include "covop/core/errors.hpp"
#include "parallel.hpp"

namespace covop::app {

std::string parallel_backend() { return "none"; }

Parallel parallel_start() {
  // Open MPI, MPICH/Hydra and PMIx launchers announce the world size to each process.
  for (const char* variable : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS"}) {
    const char* value = std::getenv(variable);
    if (value && std::atoi(value) > 1) {
      throw InputError("mpirun",
                       std::string("this covop was built without MPI, but ") + variable + " = " + value +
                           " says it was started as one of several ranks; each rank would run the whole batch "
                           "and write the same files. Run it without mpirun (use --threads), or rebuild with "
                           "Open MPI (scripts/install-deps installs libopenmpi-dev; -DCOVOP_WITH_MPI=ON)");
    }
  }
  return {};
}

void parallel_stop(const Parallel&) {}

std::vector<std::string> gather_to_root(const Parallel&, const std::string& mine) { return {mine}; }

void parallel_abort(const Parallel&, int) {}

}  // namespace covop::app
