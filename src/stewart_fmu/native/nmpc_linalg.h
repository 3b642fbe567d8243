/* Small dense linear algebra for the native NMPC, where the Python one calls numpy.linalg.
 *
 * Row-major matrices, as numpy's. Each routine states which numpy call it stands for; the
 * algorithms are the textbook ones (LU with partial pivoting as LAPACK's gesv, Jacobi rotations
 * for the symmetric eigenproblem and the singular value decomposition), so the answers agree
 * with numpy's to rounding.
 */
#ifndef NMPC_LINALG_H
#define NMPC_LINALG_H

#define LINALG_MAX 24 /* the largest square matrix solved or decomposed here (the Kalman filter's) */

/* c (n x p) = a (n x k) b (k x p); c may not alias a or b. */
void linalg_multiply(int n, int k, int p, const double *a, const double *b, double *c);
/* c (n x p) = a^T b, a (k x n). */
void linalg_multiply_transposed(int n, int k, int p, const double *a, const double *b, double *c);
/* c (n x p) = a b with a's zero entries' terms left out: the same numbers for a finite b. */
void linalg_multiply_skipping_zeros(int n, int k, int p, const double *a, const double *b, double *c);
/* t (p x n) = a^T, a (n x p). */
void linalg_transpose(int n, int p, const double *a, double *t);
/* c (n x p) = a b^T, b (p x k); k, p <= LINALG_MAX. */
void linalg_multiply_by_transposed(int n, int k, int p, const double *a, const double *b, double *c);
/* x (n x p) = a^-1 b (numpy.linalg.solve); 1 when a is exactly singular (numpy raises), or n too large. */
int linalg_solve(int n, int p, const double *a, const double *b, double *x);
/* The pseudo-inverse (n x n) of a symmetric matrix (numpy.linalg.pinv, hermitian=True). */
void linalg_symmetric_pseudo_inverse(int n, const double *a, double *inverse);
/* x (n) minimising ||a x - b|| (a: m x n, m >= n, n <= LINALG_MAX), singular values below
   rcond times the largest taken as zero (numpy.linalg.lstsq); 1 when the sizes are not supported. */
int linalg_least_squares(int m, int n, const double *a, const double *b, double rcond, double *x);
/* The pseudo-inverse (n x m) of a (m x n, m >= n) (numpy.linalg.pinv: rcond 1e-15). */
int linalg_pseudo_inverse(int m, int n, const double *a, double *inverse);

#endif
