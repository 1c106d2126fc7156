/*
 * Plain-C reference of slabsph's density sweep (slabsph/physics/hydro.py: density_h_kernel).
 *
 * Same M4 cubic spline (1D normalisation 2/(3h), support 2h, slabsph/kernels.py), same
 * gather over the z-sorted extended array (walk left and right from i while
 * q = |z_i - z_j| / h < 2), same Halley iteration of rho_i = sum_j m_j W(z_ij, h_i) with
 * h_i = eta m_i / rho_i: one walk per iteration sums the kernel moments (w, q w', q^2 w'',
 * q^3 w''' and, weighted with m_j v_ij, w', q w'', q^2 w'''), whose fixed combinations give
 * rho and its first three h-derivatives and the div v sum and its first two; the step is
 * limited to a factor of 2; the iteration stops at the first h whose correction is below
 * (tol/8)^(1/3) h, takes it, and carries rho, d rho/dh and the div v sum to the corrected
 * h by their Taylor series to second order; same grad-h factor and div v. The
 * floating-point operations are written in the same order as the Numba code so that the
 * results agree to round-off (the benchmark checks 1e-12 relative).
 *
 * Serial on purpose: it is the single-core yardstick for the Numba kernel.
 * Build: cc -O3 -march=native -shared -fPIC density.c -o libdensity.so -lm
 */
#include <math.h>
#include <stdint.h>

#define SUPPORT 2.0
#define NORM_1D (2.0 / 3.0)

/* Unnormalised w, w', w'', w''' for 0 <= q < 2 (kernels.py: m4_shape3). */
static inline void m4_shape3(double q, double *w, double *dw, double *d2w, double *d3w)
{
    if (q < 1.0) {
        *w = 1.0 - q * q * (1.5 - 0.75 * q);
        *dw = q * (2.25 * q - 3.0);
        *d2w = 4.5 * q - 3.0;
        *d3w = 4.5;
    } else {
        double t = 2.0 - q;
        *w = 0.25 * t * t * t;
        *dw = -0.75 * t * t;
        *d2w = 1.5 * t;
        *d3w = -1.5;
    }
}

/* The moment sums of one walk, combined into the h-derivative sums
 * (hydro.py: _density_sums; kernels.py: m4_h_moments, h_terms_from_moments). */
static inline void density_sums(int64_t i, const double *z, const double *m, const double *v,
                                int64_t n, double hinv, double s[7])
{
    double zi = z[i], vi = v[i];
    double a0 = m[i], a1 = 0.0, a2 = 0.0, a3 = 0.0, b0 = 0.0, b1 = 0.0, b2 = 0.0;
    for (int64_t j = i - 1; j >= 0; --j) {
        double q = (zi - z[j]) * hinv;
        if (!(q < SUPPORT))
            break;
        double w, dw, d2w, d3w;
        m4_shape3(q, &w, &dw, &d2w, &d3w);
        double qd2w = q * d2w, qqd3w = q * q * d3w;
        double mj = m[j];
        a0 += mj * w;
        a1 += mj * (q * dw);
        a2 += mj * (q * qd2w);
        a3 += mj * (q * qqd3w);
        double mv = mj * (vi - v[j]);
        b0 += mv * dw;
        b1 += mv * qd2w;
        b2 += mv * qqd3w;
    }
    for (int64_t j = i + 1; j < n; ++j) {
        double q = (z[j] - zi) * hinv;
        if (!(q < SUPPORT))
            break;
        double w, dw, d2w, d3w;
        m4_shape3(q, &w, &dw, &d2w, &d3w);
        double qd2w = q * d2w, qqd3w = q * q * d3w;
        double mj = m[j];
        a0 += mj * w;
        a1 += mj * (q * dw);
        a2 += mj * (q * qd2w);
        a3 += mj * (q * qqd3w);
        double mv = mj * (vi - v[j]);
        b0 -= mv * dw;
        b1 -= mv * qd2w;
        b2 -= mv * qqd3w;
    }
    s[0] = a0;
    s[1] = a0 + a1;
    s[2] = 2.0 * a0 + 4.0 * a1 + a2;
    s[3] = 6.0 * a0 + 18.0 * a1 + 9.0 * a2 + a3;
    s[4] = b0;
    s[5] = 2.0 * b0 + b1;
    s[6] = 6.0 * (b0 + b1) + b2;
}

/*
 * Arguments as density_h_kernel(z, m, v, first, last, eta, tol, max_iter, h, rho, omega,
 * divv, n_iter), plus n = length of the extended arrays z, m, v; the outputs (and h) are
 * indexed by real particle, i - first. Returns the number of particles whose iteration
 * failed (n_iter = -1).
 */
int64_t density_h_sweep(const double *z, const double *m, const double *v, int64_t n,
                        int64_t first, int64_t last, double eta, double tol, int64_t max_iter,
                        double *h, double *rho, double *omega, double *divv, int64_t *n_iter)
{
    int64_t failures = 0;
    double accept = 0.5 * pow(tol, 1.0 / 3.0);
    for (int64_t i = first; i < last; ++i) {
        int64_t k = i - first;
        double hi = h[k], mi = m[i];
        int64_t it = 0;
        int converged = 0;
        double s[7] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, step = 0.0;
        double hinv = 1.0 / hi;
        while (it < max_iter) {
            hinv = 1.0 / hi;
            density_sums(i, z, m, v, n, hinv, s);
            double rho_s = NORM_1D * hinv * s[0];
            double drho_dh = -NORM_1D * hinv * hinv * s[1];
            double d2rho = NORM_1D * hinv * hinv * hinv * s[2];
            it += 1;
            double target = eta * mi * hinv;
            double f = rho_s - target;
            double f1 = drho_dh + target * hinv;
            double f2 = d2rho - 2.0 * target * hinv * hinv;
            double denominator = 2.0 * f1 * f1 - f * f2;
            double hnew;
            if (f1 > 0.0 && denominator > 0.0)
                hnew = hi - 2.0 * f * f1 / denominator;
            else if (f1 > 0.0)
                hnew = hi - f / f1;
            else
                hnew = 0.5 * hi * (1.0 + target / rho_s);
            if (hnew > 2.0 * hi)
                hnew = 2.0 * hi;
            else if (hnew < 0.5 * hi)
                hnew = 0.5 * hi;
            step = hnew - hi;
            if (fabs(step) < accept * hi) {
                converged = 1;
                break;
            }
            hi = hnew;
        }
        if (!converged) {
            failures += 1;
            step = 0.0;
        }
        double x = step * hinv;
        double c1 = NORM_1D * hinv;
        double rho_new = c1 * (s[0] - x * (s[1] - 0.5 * x * s[2]));
        double drho_new = -c1 * hinv * (s[1] - x * (s[2] - 0.5 * x * s[3]));
        double s_div = c1 * hinv * (s[4] - x * (s[5] - 0.5 * x * s[6]));
        double h_new = hi + step;
        double om_rho = rho_new + h_new * drho_new;
        double inv = 1.0 / (om_rho * rho_new);
        h[k] = h_new;
        rho[k] = rho_new;
        omega[k] = om_rho * om_rho * inv;
        n_iter[k] = converged ? it : -1;
        divv[k] = -s_div * rho_new * inv;
    }
    return failures;
}
