/* The NMPC's estimator and terminal weight in C: the twins of control/kalman.py (the extended
 * Kalman filter's transition, gain and update) and control/riccati.py (the discrete algebraic
 * Riccati equation by structured doubling).
 *
 * Matrices are row-major, as numpy's; the filter's state is z = [x (12); d (6); r (6)].
 */
#ifndef NMPC_ESTIMATE_H
#define NMPC_ESTIMATE_H

#define KALMAN_SIZE 24

/* F (24x24) from the interval's A (12x12) and B (12x6) and the sample time h (s). */
void kalman_transition(const double *a, const double *b, double h, double *f);

/* The next measurement's gain (24 x rows) and the covariance after it (24x24), reading the first
   `rows` (6 or 12) entries of the measured state; covariance, process noise (24x24), measurement
   noise (12x12). 0, or 1 when the innovation's covariance is singular (no noise anywhere: the
   gain is then from its pseudo-inverse, as numpy's pinv). */
int kalman_prepare_update(const double *covariance, const double *f, const double *process, const double *noise,
                          int rows, double *gain, double *after);

/* The estimate (24) after a measurement (12): the prior plus the gain (24 x rows) times the innovation. */
void kalman_update(const double *prior, const double *gain, int rows, const double *measured, double *estimate);

/* The stabilising solution P (n x n) of P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q, A n x n, B n x m:
   0, or 1 when the doubling does not converge in max_iterations or meets a singular matrix. */
int riccati_solve(int n, int m, const double *a, const double *b, const double *q, const double *r,
                  int max_iterations, double *p);

#endif
