/* The quarter car's integrator: Radau IIA elements solved to convergence, with error control.
 *
 * Compiled by fdident.ride.radau_car with the CasADi-generated C (own translation unit) of
 *   car_g   (X, y_in, road, p, h, tau0) -> G                   (NS)
 *   car_gj  (X, y_in, road, p, h, tau0) -> G, dG/dX            (NS, NS x NS column-major)
 *   car_err (X, y_in, road, p, h, tau0) -> embedded error      (NX)
 *   car_out (y, x0, p)                  -> outputs             (NO)
 * and with 3 stages
 *   car_jac (X, y_in, road, p, h, tau0) -> A, B  (NX x NX: M(y_in)^-1 M(X_3), M(y_in)^-1 dF/dy(X_3))
 *   car_raw (X, y_in, road, p, h, tau0) -> RADAU5's estimate before its filter (NX)
 * with G the stage equations of one element of length h that starts tau0 seconds into a
 * sample interval (road = its cubic Hermite coefficients), and #defines NX (states), NSTAGES
 * (2: order 3; 3: order 5), NS = NSTAGES NX, NO (outputs), NEWTON_FRACTION and the nodes
 * STAGE_C1 .. STAGE_C<NSTAGES>. Each sample interval is split into equal elements no longer
 * than the length fdident's step-size controller asks for (step_control.h: Gustafsson's
 * predictive controller; no growth right after a rejected element), so that element lengths,
 * and with them the held LU factors, stay the same from element to element.
 *
 * The elements are solved by the element solver of every Radau integrator in fdident
 * (radau_element.h): with 3 stages RADAU5's transformed simplified Newton with held matrices
 * (transformed_solve), with 2 the LU factors of the last exact Jacobian held for simplified
 * Newton; the residual is measured in the error control's units: an element is converged when
 *   max_i |G_i| / (atol + rtol |y_in,i|) <= NEWTON_FRACTION,
 * so the Newton error is at most NEWTON_FRACTION of the error each element may make (0.03
 * with the 3-stage default rtol 6e-5: |G_i| <= 1.8e-8 + 1.8e-6 |y_in,i|, state units m, m/s,
 * MPa, cm^3). A sample whose element did not converge reports its residual (in those units),
 * and the caller refuses the run. */

#include "radau_element.h"
#include "step_control.h"

#define MAX_NEWTON 50
#if NSTAGES == 2
#define ESTIMATE_ORDER 3 /* the embedded order-2 estimate is O(h^3) */
#else
#define ESTIMATE_ORDER 4 /* RADAU5's embedded order-3 estimate is O(h^4) */
#endif

casadi_function car_g, car_gj, car_err, car_out;
casadi_work car_g_work, car_gj_work, car_err_work, car_out_work;

typedef struct {
  Element el;
  double tau0; /* start of the element within its sample interval [s] */
  double rtol, atol;
} Car;

#if NSTAGES == 3
casadi_function car_jac, car_raw, car_raw2;
casadi_work car_jac_work, car_raw_work, car_raw2_work;
#endif

/* The element from y over h, stages in X (a guess on entry): with 3 stages the transformed
 * simplified Newton first, else (or if it fails) the shared element solver. Returns the
 * residual norm at X. */
static double car_element(Car *wk, double *X, const double *y, double h) {
#if NSTAGES == 3
  return transformed_solve(&wk->el, X, y, h);
#else
  return solve_element(&wk->el, X, y, h, 0);
#endif
}

/* Largest ratio of the error e to its tolerance over the element from yin to X. */
static double weighted(const Car *wk, const double *e, const double *X, const double *yin) {
  double worst = 0.0;
  for (int i = 0; i < NX; ++i) {
    double size = fmax(fabs(yin[i]), fabs(X[(NSTAGES - 1) * NX + i]));
    double ratio = fabs(e[i]) / (wk->atol + wk->rtol * size);
    if (isnan(ratio)) return NAN;
    if (ratio > worst) worst = ratio;
  }
  return worst;
}

/* Weighted error norm of the embedded estimate over the element just solved (<= 1: accept).
 * With 3 stages, after a rejected element (`again`) an estimate above 1 is taken again with
 * F at y_in + err (RADAU5's second estimate for the first and rejected steps). */
static double error_norm(Car *wk, const double *X, const double *yin, double h, int again) {
  double e[NX];
  casadi_real *res[1];
  res[0] = e;
#if NSTAGES == 3
  if (wk->el.e_valid) { /* err = E1^-1 M^-1 (h F(y_in) + sum d_i dQ_i) / h */
    element_call(&wk->el, car_raw, X, yin, h, res);
    filter_estimate(&wk->el, e, h);
    double worst = weighted(wk, e, X, yin);
    if (!(worst > 1.0) || !again) return worst;
    double first[NX];
    memcpy(first, e, sizeof first);
    wk->el.arg[6] = first;
    element_call(&wk->el, car_raw2, X, yin, h, res);
    filter_estimate(&wk->el, e, h);
    return weighted(wk, e, X, yin);
  }
#else
  (void)again;
#endif
  element_call(&wk->el, car_err, X, yin, h, res);
  return weighted(wk, e, X, yin);
}

/* Drive the car through n_samples sample intervals of dt seconds. road_coefficients holds 4
 * Hermite coefficients per interval (elevation c0 + c1 tau + c2 tau^2 + c3 tau^3, tau in
 * [0, dt] seconds), road the n_samples + 1 elevations at the sample times. Elements are at
 * most max_step long and adapt to the embedded error estimate (rtol, atol); each ends on the
 * sample times. Writes states (NX per sample time, y0 first), outputs (NO per sample time),
 * the largest element residual per interval, and stats: Newton iterations, simplified
 * iterations, Jacobians, restarts, accepted and rejected elements, and elements accepted
 * above tolerance at the shortest length (1e-6 dt); with 3 stages transformed-Newton steps
 * and the elements it left to solve_element; LU factorisations. Returns 0; k > 0 if
 * interval k - 1 did not converge (the run stops there); -1 without memory. */
FDIDENT_EXPORT int car_radau(int n_samples, double dt, double max_step, double rtol, double atol,
              const double *y0, const double *road_coefficients, const double *road,
              const double *p, double *states, double *outputs, double *residual,
              long long *stats) {
#if NSTAGES == 3
  casadi_work *const works[7] = {car_g_work, car_gj_work, car_err_work, car_out_work,
                                 car_jac_work, car_raw_work, car_raw2_work};
  const int n_works = 7;
#else
  casadi_work *const works[4] = {car_g_work, car_gj_work, car_err_work, car_out_work};
  const int n_works = 4;
#endif
  Car *wk = (Car *)calloc(1, sizeof(Car));
  if (!wk) return -1;
  if (element_init(&wk->el, car_g, car_gj, works, n_works, NEWTON_FRACTION, MAX_NEWTON) != 0) {
    free(wk);
    return -1;
  }
  wk->el.arg[3] = p, wk->el.arg[5] = &wk->tau0;
  wk->el.time = &wk->tau0, wk->el.hold_lu = 1;
#if NSTAGES == 3
  wk->el.jac = car_jac;
#endif
  wk->rtol = rtol, wk->atol = atol;
  const double h_min = 1e-6 * dt;
  double y[NX], X[NS], inc[NS], h = fmin(max_step, dt), h_last = h;
  StepControl control;
  step_control_init(&control, ESTIMATE_ORDER, h);
  long long accepted = 0, rejected = 0, forced = 0;
  int retried = 0; /* the element now tried follows a rejected one */
  memcpy(y, y0, sizeof y);
  memcpy(states, y, sizeof y);
  memset(inc, 0, sizeof inc);
  int status = 0;
  for (int s = 0; s < n_samples && !status; ++s) {
    wk->el.arg[2] = road_coefficients + 4 * (long long)s;
    double worst = 0.0, tau = 0.0;
    while (tau < dt) {
      double left = dt - tau, step = left;
      if (h < left * (1.0 - 1e-9)) { /* equal pieces of the rest, none longer than h */
        double pieces = ceil(left / h * (1.0 - 1e-9));
        step = pieces > 1.0 ? left / pieces : left;
      }
      wk->tau0 = tau;
      for (int i = 0; i < NX; ++i) wk->el.weight[i] = 1.0 / (atol + rtol * fabs(y[i]));
      predict_stages(X, y, inc, step, h_last);
#if NSTAGES == 3
      /* An element the transformed Newton does not solve is retried a quarter as long
       * (step_rejected), as RADAU5 does; only at the shortest length full Newton. */
      wk->el.retry_unsolved = step > h_min;
#endif
      double r = car_element(wk, X, y, step);
      double err = r <= NEWTON_FRACTION ? error_norm(wk, X, y, step, retried) : INFINITY;
      if (!(err <= 1.0) && step > h_min) { /* too long (or not converged): shorten, retry */
        ++rejected;
        h = step_rejected(&control, step, err);
        retried = 1;
        continue;
      }
      if (isnan(r) || r > worst) worst = r;
      if (!(r <= NEWTON_FRACTION)) break;
      ++accepted;
      if (err > 1.0) ++forced; /* at the shortest element and still above tolerance */
      for (int i = 0; i < NS; ++i) inc[i] = X[i] - y[i % NX];
      memcpy(y, X + (NSTAGES - 1) * NX, sizeof y);
      tau = step == left ? dt : tau + step;
      h_last = step;
      h = step_next(h, step, step_accepted(&control, step, err));
      if (retried) h = fmin(h, step); /* no growth right after a rejection (as RADAU5) */
      retried = 0;
      h = fmin(fmax(h, h_min), max_step);
    }
    memcpy(states + NX * (long long)(s + 1), y, sizeof y);
    residual[s] = worst;
    if (!(worst <= NEWTON_FRACTION)) status = s + 1; /* not converged: the caller names the time */
  }
  for (long long s = 0; s <= (status ? 0 : n_samples); ++s) {
    const casadi_real *arg[3] = {states + NX * s, road + s, p};
    casadi_real *res[1] = {outputs + NO * s};
    car_out(arg, res, wk->el.iw, wk->el.w, 0);
  }
  stats[0] += wk->el.newton, stats[1] += wk->el.simplified;
  stats[2] += wk->el.jacobians, stats[3] += wk->el.restarts;
  stats[4] += accepted, stats[5] += rejected, stats[6] += forced;
#if NSTAGES == 3
  stats[7] += wk->el.transformed, stats[8] += wk->el.fallbacks;
#endif
  stats[9] += wk->el.factorisations;
  element_free(&wk->el);
  free(wk);
  return status;
}
