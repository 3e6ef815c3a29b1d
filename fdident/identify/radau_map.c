/* The fit's sample map: Radau IIA elements solved to convergence, with sensitivities.
 *
 * Appended by fdident.identify.radau to the CasADi-generated C of three SX functions of one
 * element, G(X; x_in, u, p, h) = X - x_in.[1;1] - h.(A (x) I).[f(X1); f(X2)], with the element
 * input u = (x_mid, v(t_1), v(t_2), dt) (velocity at the stage times; radau_map() builds it
 * from the sample's cubic Hermite interpolant):
 *   radau_g   (X, x_in, u, p, h) -> G                 (NS)
 *   radau_gj  (X, x_in, u, p, h) -> G, dG/dX          (NS, NS x NS column-major)
 *   radau_gp  (X, x_in, u, p, h) -> dG/dp_free        (NS x NF column-major)
 * and #defines NX (states), NS = 2 NX, NF (free parameters), NE (elements per sample), and
 * after dense_lu.c (lu_factor, lu_solve).
 *
 * Every element is solved by Newton's method with a backtracking line search on |G|^2 until
 * max|G| <= TOL_G. The first guess extrapolates the previous element's stage increments;
 * if Newton fails from it, it restarts from x_in, and then from the end of three
 * sub-elements of h/3 (recursively, MAX_DEPTH levels) that are only a guess: the root that is
 * returned always solves the element's own equations, so the map is the same function of
 * (x_in, p) whichever guess found it, and the implicit-function sensitivities belong to it:
 *   dX/dx_in = J^-1 [I; I],   dX/dp = -J^-1 dG/dp,   J = dG/dX at the root.
 * A sample whose element did not converge reports its residual (never hidden).
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define ND (NX + NF)
#define NU 5 /* sample inputs: x_mid, v_mean, v_start, v_end, dt */
static const double STAGE_C[2] = {1.0 / 3.0, 1.0};
#define TOL_G 1e-10     /* converged: max |G| [MPa, cm^3] */
#define MAX_NEWTON 100
#define MIN_ALPHA 1e-10
#define MAX_DEPTH 4

typedef struct {
  casadi_int *iw;
  casadi_real *w;
  const casadi_real *u, *p;
} Work;

static double max_abs(const double *a, int n) {
  double m = 0.0;
  for (int i = 0; i < n; ++i) {
    double v = fabs(a[i]);
    if (isnan(v)) return NAN;
    if (v > m) m = v;
  }
  return m;
}

static double sum_sq(const double *a, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += a[i] * a[i];
  return s;
}

static void eval_g(Work *wk, const double *X, const double *xin, double h, double *g) {
  const casadi_real *arg[5] = {X, xin, wk->u, wk->p, &h};
  casadi_real *res[1] = {g};
  radau_g(arg, res, wk->iw, wk->w, 0);
}

static void eval_gj(Work *wk, const double *X, const double *xin, double h, double *g,
                    double *J) {
  const casadi_real *arg[5] = {X, xin, wk->u, wk->p, &h};
  casadi_real *res[2] = {g, J};
  radau_gj(arg, res, wk->iw, wk->w, 0);
}

/* Newton with backtracking from the guess in X. Returns max|G| at the returned X. */
static double newton(Work *wk, double *X, const double *xin, double h, int *iterations) {
  double g[NS], J[NS * NS], dX[NS], trial[NS], gt[NS];
  int piv[NS];
  for (int it = 0; it < MAX_NEWTON; ++it) {
    eval_gj(wk, X, xin, h, g, J);
    double r = max_abs(g, NS);
    if (r <= TOL_G) return r;
    if (!(r < INFINITY) || !lu_factor(J, piv)) return INFINITY;
    memcpy(dX, g, sizeof dX);
    lu_solve(J, piv, dX);
    double f0 = sum_sq(g, NS), alpha = 1.0;
    for (;;) {
      for (int i = 0; i < NS; ++i) trial[i] = X[i] - alpha * dX[i];
      eval_g(wk, trial, xin, h, gt);
      double ft = sum_sq(gt, NS);
      if (ft <= (1.0 - 1e-4 * alpha) * f0) break;
      alpha *= 0.5;
      if (alpha < MIN_ALPHA) return r; /* no descent: give up from this guess */
    }
    memcpy(X, trial, sizeof trial);
    ++*iterations;
  }
  eval_g(wk, X, xin, h, g);
  return max_abs(g, NS);
}

/* The element from x_in over h, root in X (X holds a first guess on entry). */
static double solve_element(Work *wk, double *X, const double *xin, double h, int depth,
                            int *iterations, int *restarts) {
  double guess[NS];
  memcpy(guess, X, sizeof guess);
  double r = newton(wk, X, xin, h, iterations);
  if (r <= TOL_G) return r;
  ++*restarts;
  for (int s = 0; s < 2; ++s) memcpy(X + s * NX, xin, NX * sizeof(double));
  r = newton(wk, X, xin, h, iterations);
  if (r <= TOL_G || depth >= MAX_DEPTH) return r;
  /* Three sub-elements of h/3: their states at h/3 and h are the guess for (X1, X2). */
  double sub[NS], y[NX], y_third[NX];
  memcpy(y, xin, sizeof y);
  for (int k = 0; k < 3; ++k) {
    for (int s = 0; s < 2; ++s) memcpy(sub + s * NX, y, sizeof y);
    solve_element(wk, sub, y, h / 3.0, depth + 1, iterations, restarts);
    memcpy(y, sub + NX, sizeof y);
    if (k == 0) memcpy(y_third, y, sizeof y);
  }
  memcpy(X, y_third, sizeof y_third);
  memcpy(X + NX, y, sizeof y);
  r = newton(wk, X, xin, h, iterations);
  (void)guess;
  return r;
}

/* Sensitivities of the element's end state at its root X: Dx (NX x NX) and Dp (NX x NF),
 * column-major. */
static void element_derivatives(Work *wk, const double *X, const double *xin, double h,
                                double *Dx, double *Dp) {
  double g[NS], J[NS * NS], gp[NS * NF], col[NS];
  int piv[NS];
  eval_gj(wk, X, xin, h, g, J);
  {
    const casadi_real *arg[5] = {X, xin, wk->u, wk->p, &h};
    casadi_real *res[1] = {gp};
    radau_gp(arg, res, wk->iw, wk->w, 0);
  }
  if (!lu_factor(J, piv)) {
    for (int i = 0; i < NX * NX; ++i) Dx[i] = NAN;
    for (int i = 0; i < NX * NF; ++i) Dp[i] = NAN;
    return;
  }
  for (int j = 0; j < NX; ++j) {
    for (int i = 0; i < NS; ++i) col[i] = (i % NX == j) ? 1.0 : 0.0;
    lu_solve(J, piv, col);
    for (int i = 0; i < NX; ++i) Dx[i + NX * j] = col[NX + i];
  }
  for (int j = 0; j < NF; ++j) {
    for (int i = 0; i < NS; ++i) col[i] = -gp[i + NS * j];
    lu_solve(J, piv, col);
    for (int i = 0; i < NX; ++i) Dp[i + NX * j] = col[NX + i];
  }
}

/* The input of element e of a sample us = (x_mid, v_mean, v_start, v_end, dt): x_mid, the
 * velocity of the sample's cubic Hermite interpolant at the element's two stage times
 * (tau = (e + c_i) / NE of the sample), dt. */
static void element_input(double *ue, const double *us, int e) {
  ue[0] = us[0], ue[3] = us[4];
  for (int i = 0; i < 2; ++i) {
    double t = (e + STAGE_C[i]) / NE;
    ue[1 + i] = us[1] * 6.0 * t * (1.0 - t) + us[2] * (1.0 - 4.0 * t + 3.0 * t * t) +
                us[3] * (3.0 * t * t - 2.0 * t);
  }
}

/* Integrate n_runs chains: chain k starts at x0[k] and takes the samples first[k] to
 * first[k+1] - 1, with inputs u[3 sample ...]. Writes states (NX per sample), optionally sens
 * (NX x ND column-major per sample, d x / d [x0, p_free]) and the largest element residual per
 * sample. stats[0] += Newton iterations, stats[1] += restarts. Returns 0, or -1 if out of
 * memory. */
int radau_map(int n_runs, const long long *first, const double *x0, const double *u,
              const double *p, double *states, double *sens, double *residual, long long *stats) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w, n_iw = 0, n_w = 0;
  radau_g_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  n_iw = sz_iw > n_iw ? sz_iw : n_iw, n_w = sz_w > n_w ? sz_w : n_w;
  radau_gj_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  n_iw = sz_iw > n_iw ? sz_iw : n_iw, n_w = sz_w > n_w ? sz_w : n_w;
  radau_gp_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  n_iw = sz_iw > n_iw ? sz_iw : n_iw, n_w = sz_w > n_w ? sz_w : n_w;
  Work wk;
  wk.iw = (casadi_int *)malloc((n_iw + 1) * sizeof(casadi_int));
  wk.w = (casadi_real *)malloc((n_w + 1) * sizeof(casadi_real));
  if (!wk.iw || !wk.w) {
    free(wk.iw), free(wk.w);
    return -1;
  }
  wk.p = p;
  const double h = 1.0 / NE;
  int iterations = 0, restarts = 0;
  for (int k = 0; k < n_runs; ++k) {
    double x[NX], X[NS], inc[NS], S[NX * ND], Dx[NX * NX], Dp[NX * NF], T[NX * ND];
    memcpy(x, x0 + NX * k, sizeof x);
    memset(inc, 0, sizeof inc);
    memset(S, 0, sizeof S);
    for (int i = 0; i < NX; ++i) S[i + NX * i] = 1.0;
    for (long long sample = first[k]; sample < first[k + 1]; ++sample) {
      double ue[4];
      wk.u = ue;
      double worst = 0.0;
      for (int e = 0; e < NE; ++e) {
        element_input(ue, u + NU * sample, e);
        for (int i = 0; i < NS; ++i) X[i] = x[i % NX] + inc[i];
        double r = solve_element(&wk, X, x, h, 0, &iterations, &restarts);
        if (isnan(r) || r > worst) worst = isnan(worst) ? worst : r;
        if (sens) {
          element_derivatives(&wk, X, x, h, Dx, Dp);
          /* S <- Dx S, then S[:, NX:] += Dp */
          for (int j = 0; j < ND; ++j)
            for (int i = 0; i < NX; ++i) {
              double acc = 0.0;
              for (int l = 0; l < NX; ++l) acc += Dx[i + NX * l] * S[l + NX * j];
              T[i + NX * j] = acc + (j >= NX ? Dp[i + NX * (j - NX)] : 0.0);
            }
          memcpy(S, T, sizeof S);
        }
        for (int i = 0; i < NS; ++i) inc[i] = X[i] - x[i % NX];
        memcpy(x, X + NX, sizeof x);
      }
      memcpy(states + NX * sample, x, sizeof x);
      if (sens) memcpy(sens + (long long)NX * ND * sample, S, sizeof S);
      residual[sample] = worst;
    }
  }
  stats[0] += iterations;
  stats[1] += restarts;
  free(wk.iw), free(wk.w);
  return 0;
}
