/* The NMPC's estimator and terminal weight in C (nmpc_estimate.h), step for step as
 * control/kalman.py and control/riccati.py do it with numpy: LU with partial pivoting where
 * numpy solves (LAPACK's gesv), a symmetric eigendecomposition where it takes a pseudo-inverse.
 */
#include "nmpc_estimate.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define Z KALMAN_SIZE
#define MAX_N 24 /* the largest matrix solved here (the filter's) */

/* c (n x p) = a (n x k) b (k x p), row-major; c may not alias a or b. */
static void multiply(int n, int k, int p, const double *a, const double *b, double *c) {
    int i, j, l;
    for (i = 0; i < n; ++i)
        for (j = 0; j < p; ++j) {
            double sum = 0.0;
            for (l = 0; l < k; ++l) sum += a[i * k + l] * b[l * p + j];
            c[i * p + j] = sum;
        }
}

/* c (n x p) = a^T b with a (k x n), b (k x p). */
static void multiply_transposed(int n, int k, int p, const double *a, const double *b, double *c) {
    int i, j, l;
    for (i = 0; i < n; ++i)
        for (j = 0; j < p; ++j) {
            double sum = 0.0;
            for (l = 0; l < k; ++l) sum += a[l * n + i] * b[l * p + j];
            c[i * p + j] = sum;
        }
}

/* c (n x p) = a b^T with a (n x k), b (p x k). */
static void multiply_by_transposed(int n, int k, int p, const double *a, const double *b, double *c) {
    int i, j, l;
    for (i = 0; i < n; ++i)
        for (j = 0; j < p; ++j) {
            double sum = 0.0;
            for (l = 0; l < k; ++l) sum += a[i * k + l] * b[j * k + l];
            c[i * p + j] = sum;
        }
}

/* x (n x p) = a^-1 b by LU with partial pivoting (a: n x n, kept); 1 when a is singular. */
static int solve(int n, int p, const double *a, const double *b, double *x) {
    double lu[MAX_N * MAX_N];
    int pivot[MAX_N], i, j, k;
    if (n > MAX_N) return 1;
    memcpy(lu, a, sizeof(double) * (size_t)n * n);
    memcpy(x, b, sizeof(double) * (size_t)n * p);
    for (k = 0; k < n; ++k) {
        int best = k;
        for (i = k + 1; i < n; ++i)
            if (fabs(lu[i * n + k]) > fabs(lu[best * n + k])) best = i;
        pivot[k] = best;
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
    (void)pivot;
    return 0;
}

/* The pseudo-inverse (n x n) of a symmetric matrix, by cyclic Jacobi rotations: eigenvalues below
   1e-15 of the largest count as zero (numpy's pinv with hermitian=True). */
static void symmetric_pseudo_inverse(int n, const double *a, double *inverse) {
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

void kalman_transition(const double *a, const double *b, double h, double *f) {
    int i, j;
    memset(f, 0, sizeof(double) * Z * Z);
    for (i = 0; i < Z; ++i) f[i * Z + i] = 1.0;
    for (i = 0; i < 12; ++i) {
        for (j = 0; j < 12; ++j) f[i * Z + j] = a[i * 12 + j];
        for (j = 0; j < 6; ++j) f[i * Z + 12 + j] = b[i * 6 + j];
    }
    for (i = 0; i < 6; ++i) f[(12 + i) * Z + 18 + i] = h;
}

int kalman_prepare_update(const double *covariance, const double *f, const double *process, const double *noise,
                          int rows, double *gain, double *after) {
    double product[Z * Z], prior[Z * Z], innovation[12 * 12], prior_rows[12 * Z], solved[12 * Z];
    double weighted[Z * 12];
    int i, j, singular = 0;
    multiply(Z, Z, Z, f, covariance, product);
    multiply_by_transposed(Z, Z, Z, product, f, prior);
    for (i = 0; i < Z * Z; ++i) prior[i] += process[i];
    for (i = 0; i < rows; ++i) {
        for (j = 0; j < rows; ++j) innovation[i * rows + j] = prior[i * Z + j] + noise[i * 12 + j];
        for (j = 0; j < Z; ++j) prior_rows[i * Z + j] = prior[i * Z + j];
    }
    if (solve(rows, Z, innovation, prior_rows, solved)) { /* gain = prior[:, rows] pinv(innovation) */
        double inverse[12 * 12];
        singular = 1;
        symmetric_pseudo_inverse(rows, innovation, inverse);
        for (i = 0; i < Z; ++i)
            for (j = 0; j < rows; ++j) {
                double sum = 0.0;
                int k;
                for (k = 0; k < rows; ++k) sum += prior[i * Z + k] * inverse[k * rows + j];
                gain[i * rows + j] = sum;
            }
    } else {
        for (i = 0; i < Z; ++i)
            for (j = 0; j < rows; ++j) gain[i * rows + j] = solved[j * Z + i];
    }
    /* after = prior - K S K^T, symmetrised */
    multiply(Z, rows, rows, gain, innovation, weighted);
    multiply_by_transposed(Z, rows, Z, weighted, gain, product);
    for (i = 0; i < Z * Z; ++i) product[i] = prior[i] - product[i];
    for (i = 0; i < Z; ++i)
        for (j = 0; j < Z; ++j) after[i * Z + j] = 0.5 * (product[i * Z + j] + product[j * Z + i]);
    return singular;
}

void kalman_update(const double *prior, const double *gain, int rows, const double *measured, double *estimate) {
    double innovation[12];
    int i, j;
    for (j = 0; j < rows; ++j) innovation[j] = measured[j] - prior[j];
    for (i = 0; i < Z; ++i) {
        double sum = 0.0;
        for (j = 0; j < rows; ++j) sum += gain[i * rows + j] * innovation[j];
        estimate[i] = prior[i] + sum;
    }
}

int riccati_solve(int n, int m, const double *a, const double *b, const double *q, const double *r,
                  int max_iterations, double *p) {
    double a_k[MAX_N * MAX_N], g_k[MAX_N * MAX_N], h_k[MAX_N * MAX_N], w[MAX_N * MAX_N], v1[MAX_N * MAX_N];
    double v2[MAX_N * MAX_N], t1[MAX_N * MAX_N], t2[MAX_N * MAX_N], h_next[MAX_N * MAX_N];
    double bt[MAX_N * MAX_N], solved[MAX_N * MAX_N];
    int i, j, iteration;
    if (n > MAX_N || m > MAX_N) return 1;
    memcpy(a_k, a, sizeof(double) * (size_t)n * n);
    memcpy(h_k, q, sizeof(double) * (size_t)n * n);
    for (i = 0; i < m; ++i)
        for (j = 0; j < n; ++j) bt[i * n + j] = b[j * m + i];
    if (solve(m, n, r, bt, solved)) return 1; /* g = B R^-1 B^T */
    multiply(n, m, n, b, solved, g_k);
    for (iteration = 0; iteration < max_iterations; ++iteration) {
        double change = 0.0, size = 0.0;
        int finite = 1;
        multiply(n, n, n, g_k, h_k, w);
        for (i = 0; i < n; ++i) w[i * n + i] += 1.0;
        if (solve(n, n, w, a_k, v1) || solve(n, n, w, g_k, v2)) return 1;
        multiply_transposed(n, n, n, v1, h_k, t1); /* h_next = h + v1^T h a */
        multiply(n, n, n, t1, a_k, t2);
        for (i = 0; i < n * n; ++i) h_next[i] = h_k[i] + t2[i];
        multiply(n, n, n, a_k, v2, t1); /* g = g + a v2 a^T */
        multiply_by_transposed(n, n, n, t1, a_k, t2);
        for (i = 0; i < n * n; ++i) g_k[i] += t2[i];
        multiply(n, n, n, a_k, v1, t1); /* a = a v1 */
        memcpy(a_k, t1, sizeof(double) * (size_t)n * n);
        for (i = 0; i < n * n; ++i) {
            if (!isfinite(h_next[i])) finite = 0;
            if (fabs(h_next[i] - h_k[i]) > change) change = fabs(h_next[i] - h_k[i]);
            if (fabs(h_next[i]) > size) size = fabs(h_next[i]);
        }
        if (!finite) return 1;
        memcpy(h_k, h_next, sizeof(double) * (size_t)n * n);
        if (change <= 1e-14 * (size > 1.0 ? size : 1.0)) {
            for (i = 0; i < n; ++i)
                for (j = 0; j < n; ++j) p[i * n + j] = 0.5 * (h_k[i * n + j] + h_k[j * n + i]);
            return 0;
        }
    }
    return 1;
}
