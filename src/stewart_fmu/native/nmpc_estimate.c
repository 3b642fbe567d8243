/* The NMPC's estimator and terminal weight in C (nmpc_estimate.h), step for step as
 * control/kalman.py and control/riccati.py do it with numpy (nmpc_linalg.h for numpy.linalg).
 */
#include "nmpc_estimate.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nmpc_linalg.h"

#define Z KALMAN_SIZE
#define MAX_N LINALG_MAX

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
    double weighted[Z * 12], swapped[Z * Z];
    int i, j, singular = 0;
    /* F P F^T summed as (F P) F^T is, each entry's terms in the same order: F (F P)^T, transposed.
       Three fifths of F are zeros ([A B 0; 0 I hI; 0 0 I]), left out: two fifths of the work. */
    linalg_multiply_skipping_zeros(Z, Z, Z, f, covariance, product);
    linalg_transpose(Z, Z, product, swapped);
    linalg_multiply_skipping_zeros(Z, Z, Z, f, swapped, product);
    linalg_transpose(Z, Z, product, prior);
    for (i = 0; i < Z * Z; ++i) prior[i] += process[i];
    for (i = 0; i < rows; ++i) {
        for (j = 0; j < rows; ++j) innovation[i * rows + j] = prior[i * Z + j] + noise[i * 12 + j];
        for (j = 0; j < Z; ++j) prior_rows[i * Z + j] = prior[i * Z + j];
    }
    if (linalg_solve(rows, Z, innovation, prior_rows, solved)) { /* gain = prior[:, rows] pinv(innovation) */
        double inverse[12 * 12];
        singular = 1;
        linalg_symmetric_pseudo_inverse(rows, innovation, inverse);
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
    linalg_multiply(Z, rows, rows, gain, innovation, weighted);
    linalg_multiply_by_transposed(Z, rows, Z, weighted, gain, product);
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
    if (linalg_solve(m, n, r, bt, solved)) return 1; /* g = B R^-1 B^T */
    linalg_multiply(n, m, n, b, solved, g_k);
    for (iteration = 0; iteration < max_iterations; ++iteration) {
        double change = 0.0, size = 0.0;
        int finite = 1;
        linalg_multiply(n, n, n, g_k, h_k, w);
        for (i = 0; i < n; ++i) w[i * n + i] += 1.0;
        if (linalg_solve(n, n, w, a_k, v1) || linalg_solve(n, n, w, g_k, v2)) return 1;
        linalg_multiply_transposed(n, n, n, v1, h_k, t1); /* h_next = h + v1^T h a */
        linalg_multiply(n, n, n, t1, a_k, t2);
        for (i = 0; i < n * n; ++i) h_next[i] = h_k[i] + t2[i];
        linalg_multiply(n, n, n, a_k, v2, t1); /* g = g + a v2 a^T */
        linalg_multiply_by_transposed(n, n, n, t1, a_k, t2);
        for (i = 0; i < n * n; ++i) g_k[i] += t2[i];
        linalg_multiply(n, n, n, a_k, v1, t1); /* a = a v1 */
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
