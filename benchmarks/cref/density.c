/*
 * Plain-C reference of slabsph's density sweep (slabsph/physics/hydro.py: density_h_kernel).
 *
 * Same M4 cubic spline (1D normalisation 2/(3h), support 2h, slabsph/kernels.py), same
 * gather over the z-sorted extended array (walk left and right from i while
 * q = |z_i - z_j| / h < 2), same Halley iteration of rho_i = sum_j m_j W(z_ij, h_i) with
 * h_i = eta m_i / rho_i (one walk per iteration gives rho, d rho/dh, d2 rho/dh2, the div v
 * sum and its h-derivative; step limited to a factor of 2; stop at the first h whose
 * correction is below tol h, take it and carry the sums to first order), same grad-h
 * factor and div v. The floating-point
 * operations are written in the same order as the Numba code so that the results agree
 * to round-off (the benchmark checks 1e-12 relative).
 *
 * Serial on purpose: it is the single-core yardstick for the Numba kernel.
 * Build: cc -O3 -march=native -shared -fPIC density.c -o libdensity.so -lm
 */
#include <math.h>
#include <stdint.h>

#define SUPPORT 2.0
#define NORM_1D (2.0 / 3.0)

/* Unnormalised w(q), w'(q), w''(q) for 0 <= q < 2 (kernels.py: m4_shape2). */
static inline void m4_shape2(double q, double *w, double *dw, double *d2w)
{
    if (q < 1.0) {
        *w = 1.0 - q * q * (1.5 - 0.75 * q);
        *dw = q * (2.25 * q - 3.0);
        *d2w = 4.5 * q - 3.0;
    } else {
        double t = 2.0 - q;
        *w = 0.25 * t * t * t;
        *dw = -0.75 * t * t;
        *d2w = 1.5 * t;
    }
}

/* The sums of one walk (hydro.py: _density_sums). */
static inline void density_sums(int64_t i, const double *z, const double *m, const double *v,
                                int64_t n, double hinv, double *s_w, double *s_h,
                                double *s_hh, double *s_v, double *s_vh)
{
    double zi = z[i], vi = v[i];
    double sw = m[i], sh = m[i], shh = 2.0 * m[i], sv = 0.0, svh = 0.0;
    for (int64_t j = i - 1; j >= 0; --j) {
        double q = (zi - z[j]) * hinv;
        if (!(q < SUPPORT))
            break;
        double w, dw, d2w;
        m4_shape2(q, &w, &dw, &d2w);
        double mj = m[j];
        sw += mj * w;
        sh += mj * (w + q * dw);
        shh += mj * (2.0 * w + q * (4.0 * dw + q * d2w));
        double mv = mj * (vi - v[j]);
        sv += mv * dw;
        svh += mv * (2.0 * dw + q * d2w);
    }
    for (int64_t j = i + 1; j < n; ++j) {
        double q = (z[j] - zi) * hinv;
        if (!(q < SUPPORT))
            break;
        double w, dw, d2w;
        m4_shape2(q, &w, &dw, &d2w);
        double mj = m[j];
        sw += mj * w;
        sh += mj * (w + q * dw);
        shh += mj * (2.0 * w + q * (4.0 * dw + q * d2w));
        double mv = mj * (vi - v[j]);
        sv -= mv * dw;
        svh -= mv * (2.0 * dw + q * d2w);
    }
    *s_w = sw;
    *s_h = sh;
    *s_hh = shh;
    *s_v = sv;
    *s_vh = svh;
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
    for (int64_t i = first; i < last; ++i) {
        int64_t k = i - first;
        double hi = h[k], mi = m[i];
        int64_t it = 0;
        int converged = 0;
        double rho_s = 0.0, drho_dh = 0.0, d2rho = 0.0, s_v = 0.0, s_vh = 0.0, step = 0.0;
        double hinv = 1.0 / hi;
        while (it < max_iter) {
            double s_w, s_h, s_hh;
            hinv = 1.0 / hi;
            density_sums(i, z, m, v, n, hinv, &s_w, &s_h, &s_hh, &s_v, &s_vh);
            rho_s = NORM_1D * hinv * s_w;
            drho_dh = -NORM_1D * hinv * hinv * s_h;
            d2rho = NORM_1D * hinv * hinv * hinv * s_hh;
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
            if (fabs(step) < tol * hi) {
                converged = 1;
                break;
            }
            hi = hnew;
        }
        if (!converged) {
            failures += 1;
            step = 0.0;
        }
        double rho_new = rho_s + drho_dh * step;
        double om = 1.0 + (hi + step) / rho_new * (drho_dh + d2rho * step);
        double s_div = NORM_1D * hinv * hinv * (s_v - hinv * s_vh * step);
        h[k] = hi + step;
        rho[k] = rho_new;
        omega[k] = om;
        n_iter[k] = converged ? it : -1;
        divv[k] = -s_div / (om * rho_new);
    }
    return failures;
}
