// The one status the kernels report (bound to Python as daejnea._kernels.Status; daejnea._kernels'
// raise_for_status turns it into the library's exceptions).
#pragma once

namespace dk {

enum class Status : int {
  OK = 0,
  NON_FINITE = 1,   // a NaN or an infinity in an input, an intermediate or a result
  SINGULAR = 2,     // a matrix the kernel must factor is singular (or, for a Cholesky factor, not positive definite)
  UNCONVERGED = 3,  // the IK's Newton projection stopped above its tolerance
  FALLBACK = 4,     // the IK cannot take this sample (a hand error angle near pi, a singular Newton step):
                    // the caller redoes it another way
};

// A status carried in a float row (the IK's out row)
inline double status_value(Status s) { return static_cast<double>(static_cast<int>(s)); }
inline Status status_of(double v) { return static_cast<Status>(static_cast<int>(v)); }

}  // namespace dk
