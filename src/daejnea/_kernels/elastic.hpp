// The motor side of the elastic-joint model (eqs 14, 27, 44, 45; see daejnea/dynamics/elastic.py): from the link
// trajectory q, q', q'' and the elastic torque tau_e, tau_e', tau_e'' to the motor position, velocity and
// acceleration theta = q + tau_e / K (and derivatives) and the motor torque tau = B theta'' + tau_e.
#pragma once

namespace dk {

// qs (>= 3, nv), tau_e (3, nv), K, B (nv) -> theta (3, nv), tau (nv)
inline void motor_side(const double* qs, const double* tau_e, const double* K, const double* B, int nv, double* theta,
                       double* tau) {
  for (int n = 0; n < 3; ++n)
    for (int k = 0; k < nv; ++k) theta[n * nv + k] = qs[n * nv + k] + tau_e[n * nv + k] / K[k];  // eqs (14), (27), (44)
  for (int k = 0; k < nv; ++k) tau[k] = B[k] * theta[2 * nv + k] + tau_e[k];  // eq (45)
}

}  // namespace dk
