/* Small dense linear algebra for the native NMPC (nmpc_linalg.h). */
#include "nmpc_linalg.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MAX_N LINALG_MAX

/* The products add each entry's terms in the order of the inner dimension, as a dot product
   would, but a row of c at a time (c_i += a_il b_l): the innermost loop runs along rows of b and
   c, which the compiler vectorises without reordering any sum (the same numbers). */

/* c_i += s b_l: a row of c and a row of b (p entries each). */
static void add_row(int p, double s, const double *b_l, double *c_i) {
    int j;
    for (j = 0; j < p; ++j) c_i[j] += s * b_l[j];
}

/* c (n x p) = a (n x k) b (k x p), row-major; c may not alias a or b. */
void linalg_multiply(int n, int k, int p, const double *a, const double *b, double *c) {
    int i, l;
    memset(c, 0, sizeof(double) * (size_t)n * (size_t)p);
    for (i = 0; i < n; ++i)
        for (l = 0; l < k; ++l) add_row(p, a[i * k + l], b + l * p, c + i * p);
}

/* c (n x p) = a^T b with a (k x n), b (k x p). */
void linalg_multiply_transposed(int n, int k, int p, const double *a, const double *b, double *c) {
    int i, l;
    memset(c, 0, sizeof(double) * (size_t)n * (size_t)p);
    for (i = 0; i < n; ++i)
        for (l = 0; l < k; ++l) add_row(p, a[l * n + i], b + l * p, c + i * p);
}

/* c (n x p) = a b with a's zero entries' terms left out of the sums: for a finite b the same
   numbers as linalg_multiply (a sum that starts at +0 is not changed by a zero term). */
void linalg_multiply_skipping_zeros(int n, int k, int p, const double *a, const double *b, double *c) {
    int i, l;
    memset(c, 0, sizeof(double) * (size_t)n * (size_t)p);
    for (i = 0; i < n; ++i)
        for (l = 0; l < k; ++l)
            if (a[i * k + l] != 0.0) add_row(p, a[i * k + l], b + l * p, c + i * p);
}

/* t (p x n) = a^T with a (n x p). */
void linalg_transpose(int n, int p, const double *a, double *t) {
    int i, j;
    for (i = 0; i < n; ++i)
        for (j = 0; j < p; ++j) t[j * n + i] = a[i * p + j];
}

/* c (n x p) = a b^T with a (n x k), b (p x k); k, p <= LINALG_MAX. */
void linalg_multiply_by_transposed(int n, int k, int p, const double *a, const double *b, double *c) {
    double b_t[MAX_N * MAX_N];
    linalg_transpose(p, k, b, b_t);
    linalg_multiply(n, k, p, a, b_t, c);
}

/* x (n x p) = a^-1 b by LU with partial pivoting (a: n x n, kept); 1 when a is singular. */
int linalg_solve(int n, int p, const double *a, const double *b, double *x) {
    double lu[MAX_N * MAX_N];
    int i, j, k;
    if (n > MAX_N) return 1;
    memcpy(lu, a, sizeof(double) * (size_t)n * n);
    memcpy(x, b, sizeof(double) * (size_t)n * p);
    for (k = 0; k < n; ++k) {
        int best = k;
        for (i = k + 1; i < n; ++i)
            if (fabs(lu[i * n + k]) > fabs(lu[best * n + k])) best = i;
        if (lu[best * n + k] == 0.0) return 1;
        if (best != k) {
            for (j = 0; j < n; ++j) {
                double t = lu[k * n + j];
                lu[k * n + j] = lu[best * n + j];
                lu[best * n + j] = t;
            }
            for (j = 0; j < p; ++j) {
                double t = x[k * p + j];
                x[k * p + j] = x[best * p + j];
                x[best * p + j] = t;
            }
        }
        for (i = k + 1; i < n; ++i) {
            double factor = lu[i * n + k] / lu[k * n + k];
            lu[i * n + k] = factor;
            for (j = k + 1; j < n; ++j) lu[i * n + j] -= factor * lu[k * n + j];
            for (j = 0; j < p; ++j) x[i * p + j] -= factor * x[k * p + j];
        }
    }
    for (k = n - 1; k >= 0; --k)
        for (j = 0; j < p; ++j) {
            double sum = x[k * p + j];
            for (i = k + 1; i < n; ++i) sum -= lu[k * n + i] * x[i * p + j];
            x[k * p + j] = sum / lu[k * n + k];
        }
    return 0;
}

/* The pseudo-inverse (n x n) of a symmetric matrix, by cyclic Jacobi rotations: eigenvalues below
   1e-15 of the largest count as zero (numpy's pinv with hermitian=True). */
void linalg_symmetric_pseudo_inverse(int n, const double *a, double *inverse) {
    double m[MAX_N * MAX_N], v[MAX_N * MAX_N], largest = 0.0;
    int i, j, k, sweep;
    memcpy(m, a, sizeof(double) * (size_t)n * n);
    for (i = 0; i < n * n; ++i) v[i] = (i % (n + 1)) ? 0.0 : 1.0;
    for (sweep = 0; sweep < 100; ++sweep) {
        double off = 0.0;
        for (i = 0; i < n; ++i)
            for (j = i + 1; j < n; ++j) off += m[i * n + j] * m[i * n + j];
        if (off == 0.0) break;
        for (i = 0; i < n; ++i)
            for (j = i + 1; j < n; ++j) {
                double theta, t, c, s;
                if (m[i * n + j] == 0.0) continue;
                theta = (m[j * n + j] - m[i * n + i]) / (2.0 * m[i * n + j]);
                t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                c = 1.0 / sqrt(t * t + 1.0);
                s = t * c;
                for (k = 0; k < n; ++k) { /* columns i, j */
                    double ki = m[k * n + i], kj = m[k * n + j];
                    m[k * n + i] = c * ki - s * kj;
                    m[k * n + j] = s * ki + c * kj;
                }
                for (k = 0; k < n; ++k) { /* rows i, j */
                    double ik = m[i * n + k], jk = m[j * n + k];
                    m[i * n + k] = c * ik - s * jk;
                    m[j * n + k] = s * ik + c * jk;
                }
                for (k = 0; k < n; ++k) {
                    double ki = v[k * n + i], kj = v[k * n + j];
                    v[k * n + i] = c * ki - s * kj;
                    v[k * n + j] = s * ki + c * kj;
                }
            }
    }
    for (i = 0; i < n; ++i)
        if (fabs(m[i * n + i]) > largest) largest = fabs(m[i * n + i]);
    for (i = 0; i < n; ++i)
        for (j = 0; j < n; ++j) {
            double sum = 0.0;
            for (k = 0; k < n; ++k)
                if (fabs(m[k * n + k]) > 1e-15 * largest) sum += v[i * n + k] * v[j * n + k] / m[k * n + k];
            inverse[i * n + j] = sum;
        }
}


/* a = U diag(s) V^T by one-sided Jacobi rotations (Hestenes): a (m x n, m >= n) is overwritten by
   U's columns scaled by s; v (n x n). The columns come out orthogonal to rounding. */
static void jacobi_svd(int m, int n, double *a, double *v, double *s) {
    int i, j, k, sweep;
    for (i = 0; i < n * n; ++i) v[i] = (i % (n + 1)) ? 0.0 : 1.0;
    for (sweep = 0; sweep < 60; ++sweep) {
        int rotated = 0;
        for (j = 0; j < n; ++j)
            for (k = j + 1; k < n; ++k) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, c, sn;
                for (i = 0; i < m; ++i) {
                    alpha += a[i * n + j] * a[i * n + j];
                    beta += a[i * n + k] * a[i * n + k];
                    gamma += a[i * n + j] * a[i * n + k];
                }
                if (gamma == 0.0 || fabs(gamma) <= 1e-16 * sqrt(alpha * beta)) continue;
                rotated = 1;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                sn = c * t;
                for (i = 0; i < m; ++i) {
                    double x = a[i * n + j], y = a[i * n + k];
                    a[i * n + j] = c * x - sn * y;
                    a[i * n + k] = sn * x + c * y;
                }
                for (i = 0; i < n; ++i) {
                    double x = v[i * n + j], y = v[i * n + k];
                    v[i * n + j] = c * x - sn * y;
                    v[i * n + k] = sn * x + c * y;
                }
            }
        if (!rotated) break;
    }
    for (j = 0; j < n; ++j) {
        double norm = 0.0;
        for (i = 0; i < m; ++i) norm += a[i * n + j] * a[i * n + j];
        s[j] = sqrt(norm);
    }
}

/* x = V diag(1/s) U^T b for the singular values above rcond times the largest; b: m x p, x: n x p. */
static int pseudo_solve(int m, int n, int p, const double *a, const double *b, double rcond, double *x) {
    double v[MAX_N * MAX_N], s[MAX_N], largest = 0.0, *u;
    int i, j, k, c;
    if (n > MAX_N || m < n) return 1;
    u = (double *)malloc(sizeof(double) * (size_t)m * n);
    if (!u) return 1;
    memcpy(u, a, sizeof(double) * (size_t)m * n);
    jacobi_svd(m, n, u, v, s);
    for (j = 0; j < n; ++j)
        if (s[j] > largest) largest = s[j];
    for (k = 0; k < n * p; ++k) x[k] = 0.0;
    for (j = 0; j < n; ++j) {
        if (!(s[j] > rcond * largest) || s[j] == 0.0) continue;
        for (c = 0; c < p; ++c) {
            double projection = 0.0; /* u_j^T b_c / s_j, u_j = column j of a U / s_j */
            for (i = 0; i < m; ++i) projection += u[i * n + j] * b[i * p + c];
            projection /= s[j] * s[j];
            for (k = 0; k < n; ++k) x[k * p + c] += v[k * n + j] * projection;
        }
    }
    free(u);
    return 0;
}

int linalg_least_squares(int m, int n, const double *a, const double *b, double rcond, double *x) {
    return pseudo_solve(m, n, 1, a, b, rcond, x);
}

int linalg_pseudo_inverse(int m, int n, const double *a, double *inverse) {
    double *identity = (double *)calloc((size_t)m * m, sizeof(double));
    int i, failed;
    if (!identity) return 1;
    for (i = 0; i < m; ++i) identity[i * m + i] = 1.0;
    failed = pseudo_solve(m, n, m, a, identity, 1e-15, inverse);
    free(identity);
    return failed;
}
