#pragma once
// One Ipopt solve at a time per process.
//
// Ipopt's MUMPS (Debian's sequential build, libmumps_seq with its fake MPI) keeps global
// state: two OptimizeTNLP calls running at once in one process crash (measured: a segfault
// when the onboard process primed a new MPC while the previous controller's worker was
// solving). Every OptimizeTNLP call in ctcs holds this mutex.

#include <mutex>

namespace ctcs::nlp {

/// The process-wide mutex that serialises Ipopt solves.
std::mutex& ipopt_mutex();

}  // namespace ctcs::nlp
