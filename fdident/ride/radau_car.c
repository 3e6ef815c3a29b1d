/* The quarter car's fixed-step integrator: Radau IIA elements solved to convergence.
 *
 * Appended by fdident.ride.radau_car to the CasADi-generated C of three SX functions:
 *   car_g   (X, y_in, road, p, h, tau0) -> G                   (NS)
 *   car_gj  (X, y_in, road, p, h, tau0) -> G, dG/dX            (NS, NS x NS column-major)
 *   car_out (y, x0, p)                  -> outputs             (NO)
 * with G the stage equations of one element of length h that starts tau0 seconds into a
 * sample interval (road = its cubic Hermite coefficients), and #defines NX (states),
 * NS = 2 NX, NO (outputs).
 *
 * An element is converged when max|G| <= TOL_G (state units: m, m/s, MPa, cm^3). Newton's
 * method first runs simplified, with the LU factors of the last Jacobian, and must contract
 * the residual at least KAPPA-fold per iteration; otherwise full Newton with a backtracking
 * line search starts from the first guess, then from y_in, then from the end of three
 * sub-elements of h/3 (recursively). Every guess leads to the root of the same equations, so
 * the returned state is the same function of y_in whichever guess found it. A sample whose
 * element did not converge reports its residual, and the caller refuses the run.
 * lu_factor and lu_solve come from fdident/identify/dense_lu.c, put before this file.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define TOL_G 1e-2 /* converged: max |G_i| w_i, w_i = 1 / (atol + rtol |y_i|) */
#define KAPPA 0.5   /* simplified Newton must shrink max|G| by this factor per iteration */
#define MAX_SIMPLIFIED 10
#define MAX_NEWTON 50
#define MIN_ALPHA 1e-10
#define MAX_DEPTH 4

typedef struct {
  casadi_int *iw;
  casadi_real *w;
  const casadi_real *road, *p;
  double tau0;
  /* LU factors of the last Jacobian, for simplified Newton (valid for element length h_lu) */
  double lu[NS * NS];
  int piv[NS];
  int lu_valid;
  double h_lu, rtol, atol;
  double weight[NX]; /* 1 / (atol + rtol |y_in|) of the element being solved */
  long long newton, simplified, jacobians, restarts;
} Work;

/* Weighted max norm of stage residuals (NS values): the tolerance of each state as unit. */
static double max_abs(const Work *wk, const double *a) {
  double m = 0.0;
  for (int i = 0; i < NS; ++i) {
    double v = fabs(a[i]) * wk->weight[i % NX];
    if (isnan(v)) return NAN;
    if (v > m) m = v;
  }
  return m;
}

static double sum_sq(const Work *wk, const double *a) {
  double s = 0.0;
  for (int i = 0; i < NS; ++i) s += (a[i] * wk->weight[i % NX]) * (a[i] * wk->weight[i % NX]);
  return s;
}

static void eval_g(Work *wk, const double *X, const double *yin, double h, double *g) {
  const casadi_real *arg[6] = {X, yin, wk->road, wk->p, &h, &wk->tau0};
  casadi_real *res[1] = {g};
  car_g(arg, res, wk->iw, wk->w, 0);
}

static void eval_gj(Work *wk, const double *X, const double *yin, double h, double *g,
                    double *J) {
  const casadi_real *arg[6] = {X, yin, wk->road, wk->p, &h, &wk->tau0};
  casadi_real *res[2] = {g, J};
  car_gj(arg, res, wk->iw, wk->w, 0);
  ++wk->jacobians;
}

/* Simplified Newton with the held LU factors. Returns max|G| if converged, else INFINITY. */
static double simplified_newton(Work *wk, double *X, const double *yin, double h) {
  double g[NS], previous = INFINITY;
  for (int it = 0; it <= MAX_SIMPLIFIED; ++it) {
    eval_g(wk, X, yin, h, g);
    double r = max_abs(wk, g);
    if (r <= TOL_G) return r;
    if (!(r < KAPPA * previous) || it == MAX_SIMPLIFIED) return INFINITY;
    previous = r;
    lu_solve(wk->lu, wk->piv, g);
    for (int i = 0; i < NS; ++i) X[i] -= g[i];
    ++wk->simplified;
  }
  return INFINITY;
}

/* Full Newton with backtracking from the guess in X; keeps the last LU for later elements.
 * Returns max|G| at the returned X. */
static double newton(Work *wk, double *X, const double *yin, double h) {
  double g[NS], J[NS * NS], dX[NS], trial[NS], gt[NS];
  int piv[NS];
  for (int it = 0; it < MAX_NEWTON; ++it) {
    eval_gj(wk, X, yin, h, g, J);
    double r = max_abs(wk, g);
    if (r <= TOL_G) return r;
    if (!(r < INFINITY) || !lu_factor(J, piv)) return INFINITY;
    memcpy(wk->lu, J, sizeof J);
    memcpy(wk->piv, piv, sizeof piv);
    wk->lu_valid = 1, wk->h_lu = h;
    memcpy(dX, g, sizeof dX);
    lu_solve(J, piv, dX);
    double f0 = sum_sq(wk, g), alpha = 1.0;
    for (;;) {
      for (int i = 0; i < NS; ++i) trial[i] = X[i] - alpha * dX[i];
      eval_g(wk, trial, yin, h, gt);
      double ft = sum_sq(wk, gt);
      if (ft <= (1.0 - 1e-4 * alpha) * f0) break;
      alpha *= 0.5;
      if (alpha < MIN_ALPHA) return r; /* no descent: give up from this guess */
    }
    memcpy(X, trial, sizeof trial);
    ++wk->newton;
    if (max_abs(wk, gt) <= TOL_G) return max_abs(wk, gt);
  }
  eval_g(wk, X, yin, h, g);
  return max_abs(wk, g);
}

/* The element from y_in over h, root in X (X holds a first guess on entry). */
static double solve_element(Work *wk, double *X, const double *yin, double h, int depth) {
  double guess[NS];
  memcpy(guess, X, sizeof guess);
  if (wk->lu_valid && fabs(h / wk->h_lu - 1.0) < 0.5) {
    double r = simplified_newton(wk, X, yin, h);
    if (r <= TOL_G) return r;
    memcpy(X, guess, sizeof guess);
  }
  double r = newton(wk, X, yin, h);
  if (r <= TOL_G) return r;
  ++wk->restarts;
  for (int s = 0; s < 2; ++s) memcpy(X + s * NX, yin, NX * sizeof(double));
  r = newton(wk, X, yin, h);
  if (r <= TOL_G || depth >= MAX_DEPTH) return r;
  /* Three sub-elements of h/3: their states at h/3 and h are the guess for (X1, X2). */
  double sub[NS], y[NX], y_third[NX], tau0 = wk->tau0;
  memcpy(y, yin, sizeof y);
  for (int k = 0; k < 3; ++k) {
    for (int s = 0; s < 2; ++s) memcpy(sub + s * NX, y, sizeof y);
    wk->tau0 = tau0 + k * h / 3.0;
    solve_element(wk, sub, y, h / 3.0, depth + 1);
    memcpy(y, sub + NX, sizeof y);
    if (k == 0) memcpy(y_third, y, sizeof y);
  }
  wk->tau0 = tau0;
  memcpy(X, y_third, sizeof y_third);
  memcpy(X + NX, y, sizeof y);
  return newton(wk, X, yin, h);
}

/* Weighted error norm of the embedded estimate over the element just solved (<= 1: accept). */
static double error_norm(Work *wk, const double *X, const double *yin, double h) {
  double e[NX];
  const casadi_real *arg[6] = {X, yin, wk->road, wk->p, &h, &wk->tau0};
  casadi_real *res[1] = {e};
  car_err(arg, res, wk->iw, wk->w, 0);
  double worst = 0.0;
  for (int i = 0; i < NX; ++i) {
    double size = fmax(fabs(yin[i]), fabs(X[NX + i]));
    double ratio = fabs(e[i]) / (wk->atol + wk->rtol * size);
    if (isnan(ratio)) return NAN;
    if (ratio > worst) worst = ratio;
  }
  return worst;
}

/* Drive the car through n_samples sample intervals of dt seconds. road_coefficients holds 4
 * Hermite coefficients per interval (elevation c0 + c1 tau + c2 tau^2 + c3 tau^3, tau in
 * [0, dt] seconds), road the n_samples + 1 elevations at the sample times. Elements are at
 * most max_step long and adapt to the embedded error estimate (rtol, atol); each ends on the
 * sample times. Writes states (NX per sample time, y0 first), outputs (NO per sample time),
 * the largest element residual per interval, and stats: Newton iterations, simplified
 * iterations, Jacobians, restarts, accepted and rejected elements, and elements accepted
 * above tolerance at the shortest length (1e-6 dt). Returns 0; k > 0 if
 * interval k - 1 did not converge (the run stops there); -1 without memory. */
int car_radau(int n_samples, double dt, double max_step, double rtol, double atol,
              const double *y0, const double *road_coefficients, const double *road,
              const double *p, double *states, double *outputs, double *residual,
              long long *stats) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w, n_iw = 0, n_w = 0;
  car_g_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  n_iw = sz_iw > n_iw ? sz_iw : n_iw, n_w = sz_w > n_w ? sz_w : n_w;
  car_gj_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  n_iw = sz_iw > n_iw ? sz_iw : n_iw, n_w = sz_w > n_w ? sz_w : n_w;
  car_err_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  n_iw = sz_iw > n_iw ? sz_iw : n_iw, n_w = sz_w > n_w ? sz_w : n_w;
  car_out_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  n_iw = sz_iw > n_iw ? sz_iw : n_iw, n_w = sz_w > n_w ? sz_w : n_w;
  Work *wk = (Work *)calloc(1, sizeof(Work));
  if (!wk) return -1;
  wk->iw = (casadi_int *)malloc((n_iw + 1) * sizeof(casadi_int));
  wk->w = (casadi_real *)malloc((n_w + 1) * sizeof(casadi_real));
  if (!wk->iw || !wk->w) {
    free(wk->iw), free(wk->w), free(wk);
    return -1;
  }
  wk->p = p, wk->rtol = rtol, wk->atol = atol;
  const double h_min = 1e-6 * dt;
  double y[NX], X[NS], inc[NS], h = fmin(max_step, dt), h_last = h;
  double h_accepted = h, err_last = 0.0; /* last accepted element and its error norm */
  long long accepted = 0, rejected = 0, forced = 0;
  memcpy(y, y0, sizeof y);
  memcpy(states, y, sizeof y);
  memset(inc, 0, sizeof inc);
  int status = 0;
  for (int s = 0; s < n_samples && !status; ++s) {
    wk->road = road_coefficients + 4 * (long long)s;
    double worst = 0.0, tau = 0.0;
    while (tau < dt) {
      double left = dt - tau, step = h;
      if (h >= left * (1.0 - 1e-9)) step = left;   /* finish the interval */
      else if (h > 0.5 * left) step = 0.5 * left; /* two equal pieces, not a sliver */
      wk->tau0 = tau;
      for (int i = 0; i < NX; ++i) wk->weight[i] = 1.0 / (atol + rtol * fabs(y[i]));
      /* First guess: the previous element's collocation polynomial through y_prev, Y1, Y2
       * (nodes 0, 1/3, 1 of its length), extrapolated to this element's stage times. */
      for (int k = 0; k < 2; ++k) {
        double t = 1.0 + (step / h_last) * (k == 0 ? 1.0 / 3.0 : 1.0);
        double l1 = -4.5 * t * (t - 1.0), l2 = 1.5 * t * (t - 1.0 / 3.0) - 1.0;
        for (int i = 0; i < NX; ++i) X[k * NX + i] = y[i] + l1 * inc[i] + l2 * inc[NX + i];
      }
      double r = solve_element(wk, X, y, step, 0);
      double err = r <= TOL_G ? error_norm(wk, X, y, step) : INFINITY;
      if (!(err <= 1.0) && step > h_min) { /* too long (or not converged): shorten, retry */
        ++rejected;
        h = step * (err < INFINITY ? fmax(0.2, 0.9 * pow(err, -1.0 / 3.0)) : 0.25);
        continue;
      }
      if (isnan(r) || r > worst) worst = r;
      if (!(r <= TOL_G)) break;
      ++accepted;
      if (err > 1.0) ++forced; /* at the shortest element and still above tolerance */
      for (int i = 0; i < NS; ++i) inc[i] = X[i] - y[i % NX];
      memcpy(y, X + NX, sizeof y);
      tau = step == left ? dt : tau + step;
      h_last = step;
      /* Gustafsson's predictive controller (Hairer & Wanner IV.8, Eq. 8.25): the smaller of
       * the standard factor and the one that extrapolates the error's trend. */
      double grow = err > 0 ? 0.9 * pow(err, -1.0 / 3.0) : 4.0;
      if (err > 0 && err_last > 0)
        grow = fmin(grow, grow * (step / h_accepted) * cbrt(err_last / err));
      grow = fmin(4.0, fmax(0.2, grow));
      h_accepted = step, err_last = fmax(err, 1e-2);
      if (grow < 1.0 || grow > 1.2) h = step * grow; /* else keep h (and the LU) */
      h = fmin(fmax(h, h_min), max_step);
    }
    memcpy(states + NX * (long long)(s + 1), y, sizeof y);
    residual[s] = worst;
    if (!(worst <= TOL_G)) status = s + 1; /* not converged: the caller names the time */
  }
  for (long long s = 0; s <= (status ? 0 : n_samples); ++s) {
    const casadi_real *arg[3] = {states + NX * s, road + s, p};
    casadi_real *res[1] = {outputs + NO * s};
    car_out(arg, res, wk->iw, wk->w, 0);
  }
  stats[0] += wk->newton, stats[1] += wk->simplified;
  stats[2] += wk->jacobians, stats[3] += wk->restarts;
  stats[4] += accepted, stats[5] += rejected, stats[6] += forced;
  free(wk->iw), free(wk->w), free(wk);
  return status;
}
