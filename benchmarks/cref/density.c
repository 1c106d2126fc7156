/*
 * Plain-C reference of slabsph's density sweep (slabsph/physics/hydro.py: density_h_kernel).
 *
 * Same M4 cubic spline (1D normalisation 2/(3h), support 2h, kernels.py), same gather over
 * the z-sorted extended array (walk left and right from i while |z_i - z_j| < 2 h), same
 * Newton iteration of rho_i = sum_j m_j W(z_ij, h_i) with h_i = eta m_i / rho_i (step
 * limited to a factor of 2, stop when |dh| < tol h), same grad-h factor and div v. The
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

static inline double w_m4(double r, double h)
{
    double q = r / h, w;
    if (q < 1.0) {
        w = 1.0 - 1.5 * q * q + 0.75 * q * q * q;
    } else if (q < 2.0) {
        double t = 2.0 - q;
        w = 0.25 * t * t * t;
    } else {
        return 0.0;
    }
    return NORM_1D / h * w;
}

static inline double dwdr_m4(double r, double h)
{
    double q = r / h, dw;
    if (q < 1.0) {
        dw = -3.0 * q + 2.25 * q * q;
    } else if (q < 2.0) {
        double t = 2.0 - q;
        dw = -0.75 * t * t;
    } else {
        return 0.0;
    }
    return NORM_1D / (h * h) * dw;
}

static inline double dwdh_m4(double r, double h)
{
    double q = r / h, w, dw;
    if (q < 1.0) {
        w = 1.0 - 1.5 * q * q + 0.75 * q * q * q;
        dw = -3.0 * q + 2.25 * q * q;
    } else if (q < 2.0) {
        double t = 2.0 - q;
        w = 0.25 * t * t * t;
        dw = -0.75 * t * t;
    } else {
        return 0.0;
    }
    return -NORM_1D / (h * h) * (w + q * dw);
}

/* rho_i and d rho_i / dh at smoothing length h (hydro.py: _density_sum). */
static inline void density_sum(int64_t i, const double *z, const double *m, int64_t n, double h,
                               double *rho_out, double *drho_out)
{
    double zi = z[i];
    double radius = SUPPORT * h;
    double rho = m[i] * w_m4(0.0, h);
    double drho = m[i] * dwdh_m4(0.0, h);
    int64_t j = i - 1;
    while (j >= 0 && zi - z[j] < radius) {
        double r = zi - z[j];
        rho += m[j] * w_m4(r, h);
        drho += m[j] * dwdh_m4(r, h);
        j -= 1;
    }
    j = i + 1;
    while (j < n && z[j] - zi < radius) {
        double r = z[j] - zi;
        rho += m[j] * w_m4(r, h);
        drho += m[j] * dwdh_m4(r, h);
        j += 1;
    }
    *rho_out = rho;
    *drho_out = drho;
}

/*
 * Arguments as density_h_kernel(z, m, v, h, first, last, eta, tol, max_iter, rho, omega,
 * divv, n_iter), plus n = length of the extended arrays. Returns the number of particles
 * whose iteration failed (n_iter = -1).
 */
int64_t density_h_sweep(const double *z, const double *m, const double *v, double *h,
                        int64_t n, int64_t first, int64_t last, double eta, double tol,
                        int64_t max_iter, double *rho, double *omega, double *divv,
                        int64_t *n_iter)
{
    int64_t failures = 0;
    for (int64_t i = first; i < last; ++i) {
        double hi = h[i];
        double mi = m[i];
        int64_t it = 0;
        int converged = 0;
        double rho_s, drho_dh;
        while (it < max_iter) {
            density_sum(i, z, m, n, hi, &rho_s, &drho_dh);
            double f = rho_s - eta * mi / hi;
            double fprime = drho_dh + eta * mi / (hi * hi);
            double hnew = fprime > 0.0 ? hi - f / fprime
                                       : 0.5 * hi * (1.0 + eta * mi / (hi * rho_s));
            if (hnew > 2.0 * hi)
                hnew = 2.0 * hi;
            else if (hnew < 0.5 * hi)
                hnew = 0.5 * hi;
            it += 1;
            if (fabs(hnew - hi) < tol * hi) {
                hi = hnew;
                converged = 1;
                break;
            }
            hi = hnew;
        }
        density_sum(i, z, m, n, hi, &rho_s, &drho_dh);
        h[i] = hi;
        rho[i] = rho_s;
        double om = 1.0 + hi / rho_s * drho_dh;
        omega[i] = om;
        n_iter[i] = converged ? it : -1;
        failures += !converged;

        double acc = 0.0;
        double zi = z[i];
        double radius = SUPPORT * hi;
        int64_t j = i - 1;
        while (j >= 0 && zi - z[j] < radius) {
            acc += m[j] * (v[i] - v[j]) * dwdr_m4(zi - z[j], hi);
            j -= 1;
        }
        j = i + 1;
        while (j < n && z[j] - zi < radius) {
            acc -= m[j] * (v[i] - v[j]) * dwdr_m4(z[j] - zi, hi);
            j += 1;
        }
        divv[i] = -acc / (om * rho_s);
    }
    return failures;
}
