#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static inline double _ukd_ipow(double x, int k) {
    /* numba's static power of a float by a literal integer: square-and-multiply, 1/r for k < 0 */
    int e = k < 0 ? -k : k;
    double r = 1.0, a = x;
    while (e != 0) {
        if (e & 1) r = r * a;
        e >>= 1;
        if (e != 0) a = a * a;
    }
    return k < 0 ? 1.0 / r : r;
}

static inline double _ukd_max2(double a, double b) { return b > a ? b : a; }
static inline double _ukd_min2(double a, double b) { return b < a ? b : a; }

/* K+ v for symmetric PSD K (m x m, row major, copied) by cyclic Jacobi: the text of
   ukdyn.fast.codegen's _sym_pinv_apply, operation for operation */
static void _ukd_pinv(int m, const double *K, const double *v, double rtol, double *x) {
    double sa[16 * 16], sV[16 * 16];
    double *a = sa, *V = sV;
    int i, j, k, sweep;
    if (m > 16) {  /* large fallbacks (a long chain's K) on the heap */
        a = (double *)malloc(sizeof(double) * (size_t)m * (size_t)m);
        V = (double *)malloc(sizeof(double) * (size_t)m * (size_t)m);
        if (a == NULL || V == NULL) { free(a); free(V); for (i = 0; i < m; i++) x[i] = NAN; return; }
    }
    for (i = 0; i < m * m; i++) a[i] = K[i];
    for (i = 0; i < m; i++) { for (j = 0; j < m; j++) V[i * m + j] = 0.0; V[i * m + i] = 1.0; }
    for (sweep = 0; sweep < 60; sweep++) {
        double off = 0.0, diag = 0.0;
        for (i = 0; i < m; i++) {
            diag += a[i * m + i] * a[i * m + i];
            for (j = i + 1; j < m; j++) off += a[i * m + j] * a[i * m + j];
        }
        if (off <= 1e-36 * diag || off == 0.0) break;
        for (i = 0; i < m - 1; i++) {
            for (j = i + 1; j < m; j++) {
                if (a[i * m + j] != 0.0) {
                    double theta = (a[j * m + j] - a[i * m + i]) / (2.0 * a[i * m + j]);
                    double tt = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                    double c = 1.0 / sqrt(tt * tt + 1.0);
                    double sn = tt * c;
                    for (k = 0; k < m; k++) {
                        double aki = a[k * m + i], akj = a[k * m + j];
                        a[k * m + i] = c * aki - sn * akj;
                        a[k * m + j] = sn * aki + c * akj;
                    }
                    for (k = 0; k < m; k++) {
                        double aik = a[i * m + k], ajk = a[j * m + k];
                        a[i * m + k] = c * aik - sn * ajk;
                        a[j * m + k] = sn * aik + c * ajk;
                    }
                    for (k = 0; k < m; k++) {
                        double vki = V[k * m + i], vkj = V[k * m + j];
                        V[k * m + i] = c * vki - sn * vkj;
                        V[k * m + j] = sn * vki + c * vkj;
                    }
                }
            }
        }
    }
    double wmax = 0.0;
    for (i = 0; i < m; i++) if (a[i * m + i] > wmax) wmax = a[i * m + i];
    for (i = 0; i < m; i++) x[i] = 0.0;
    if (wmax > 0.0) {
        for (k = 0; k < m; k++) {
            if (a[k * m + k] > rtol * wmax) {
                double c = 0.0;
                for (i = 0; i < m; i++) c += V[i * m + k] * v[i];
                c = c / a[k * m + k];
                for (i = 0; i < m; i++) x[i] += c * V[i * m + k];
            }
        }
    }
    if (m > 16) { free(a); free(V); }
}
