/* One Radau IIA element solved to convergence: the C solver of every compiled integrator in
 * fdident (the fit's sample map, fdident/identify/radau_map.c; the rig tests,
 * fdident/compiled.c; the quarter car, fdident/ride/radau_car.c).
 *
 * A driver #defines, before including this header,
 *   NX  states of the model, NSTAGES  stages (2 if not defined; 2 or 3),
 *   NS = NSTAGES NX  stage unknowns,
 * and reaches its element's equations, CasADi-generated C in their own translation unit,
 * through the pointers of an Element:
 *   g  (X, x_in, a2, a3, h, a5 ...) -> G                 (NS)
 *   gj (X, x_in, a2, a3, h, a5 ...) -> G, dG/dX          (NS, NS x NS column-major)
 * The solver sets the arguments 0 (stages X), 1 (x_in) and 4 (element length h); the driver
 * the others (element input, parameters, start time) in Element.arg.
 *
 * Converged means max_i |G_i| w_(i mod NX) <= tol: for the damper w = 1 and tol = TOLERANCE
 * (1e-10, MPa and cm^3: fdident.integrate.radau.TOLERANCE); the quarter car weighs each state
 * by 1 / (atol + rtol |y_in|) (fdident.ride.radau_car). solve_element returns that norm at the
 * X it leaves, so a caller always knows whether the element converged: it never clips.
 *
 * Every path to a root solves the same equations, so the returned X is the same function of
 * (x_in, p) whichever guess found it (the implicit-function sensitivities then belong to it):
 *   simplified_newton   the LU factors of an earlier element's Jacobian (hold_lu), contracting
 *                       at least KAPPA-fold per step;
 *   newton              full Newton with a backtracking (Armijo) line search on |G|^2;
 *   solve_element       simplified Newton if held factors fit, full Newton from the guess,
 *                       from x_in, then from the end of three sub-elements of h/3
 *                       (recursively, MAX_DEPTH levels; a shifted start time if `time`, and
 *                       the driver's element input set anew for each if `input`);
 *   predict_stages      the first guess of an error-controlled integrator: the previous
 *                       element's collocation polynomial extrapolated;
 *   transformed_solve   (3 stages) RADAU5's transformed simplified Newton (transformed_newton)
 *                       with I (x) A - h A_RK (x) B, (A, B) = el->jac at the end of the
 *                       element's guess, held for the elements after while Newton contracts
 *                       at least THETA_KEEP-fold per step; its factors (transformed_factor:
 *                       one real and one complex system of order NX, or NX - m with the m
 *                       rows of x' = v eliminated, SECOND_ORDER_ROWS) kept while h is
 *                       unchanged. Where it fails, again with (A, B) taken now, then
 *                       (retry_unsolved) not
 *                       converged, for the driver to retry shorter, or refreshing_newton;
 *   refreshing_newton   refreshing_steps (Newton steps that refresh dG/dX only when max|G|
 *                       falls by less than REFRESH per step, MAX_STEPS; also the sine tests'
 *                       held_newton, fdident/compiled.c), then solve_element from the guess.
 *
 * C99, no compiler extensions (built with -std=c99 -pedantic-errors -Wall -Werror in the
 * tests, fdident.integrate.build); static inline functions only, so each library has its own
 * copy and a driver that does not call one is not warned about it.
 */
#ifndef FDIDENT_RADAU_ELEMENT_H
#define FDIDENT_RADAU_ELEMENT_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef NSTAGES
#define NSTAGES 2
#endif
#ifndef SECOND_ORDER_ROWS
#define SECOND_ORDER_ROWS 0 /* see transformed_factor */
#endif
#if SECOND_ORDER_ROWS < 0 || 2 * SECOND_ORDER_ROWS > NX
#error "SECOND_ORDER_ROWS m must satisfy 0 <= 2 m <= NX"
#endif
#define NX_FACTORED (NX - SECOND_ORDER_ROWS) /* order of the transformed systems factored */
#if !defined(NX) || !defined(NS)
#error "define NX (states) and NS (NSTAGES NX stage unknowns) before including radau_element.h"
#endif
#if NS != NSTAGES * NX || (NSTAGES != 2 && NSTAGES != 3)
#error "NS must be NSTAGES NX, with 2 or 3 stages"
#endif

/* CasADi's types (as in its generated code). */
#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif

#if defined(_MSC_VER) && !defined(__cplusplus) && !defined(inline)
#define inline __inline /* MSVC's C before C11 */
#endif

/* The entry points of a library (what Python loads with ctypes). */
#if defined(_WIN32) || defined(__CYGWIN__)
#define FDIDENT_EXPORT __declspec(dllexport)
#else
#define FDIDENT_EXPORT
#endif

/* A CasADi-generated function and its work-size query. */
typedef int casadi_function(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                            casadi_real *w, int mem);
typedef int casadi_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,
                        casadi_int *sz_w);

#define MAX_ARGUMENTS 8
#define MAX_DEPTH 4     /* levels of sub-elements tried by solve_element */
#define MIN_ALPHA 1e-10 /* shortest line-search step before a guess is given up */
#define KAPPA 0.5       /* simplified Newton must shrink the residual this much per step */
#define MAX_SIMPLIFIED 10
#define REFRESH 0.25 /* refreshing_newton: new dG/dX when the residual falls less per step */
#define MAX_STEPS 8

typedef struct {
  casadi_function *g, *gj;              /* the element's G and (G, dG/dX) */
  const casadi_real *arg[MAX_ARGUMENTS]; /* arguments 2, 3, 5.. set by the driver */
  casadi_int *iw;
  casadi_real *w;
  double weight[NX];   /* per-state weight of the residual norm */
  double tol;          /* converged: weighted max|G| <= tol */
  int max_newton;      /* full Newton iterations per guess */
  double *time;        /* start-time argument of the functions (shifted for sub-elements), or
                          NULL if they take none */
  void (*input)(void *context, const double *x_in, double h); /* or NULL: a driver whose
                          element input depends on the element's start x_in (and *time) sets
                          it anew for each sub-element solve_element takes, and for the
                          element again after them */
  void *context;       /* the driver's, for input */
  int hold_lu;         /* keep the last Jacobian's factors for simplified Newton */
  int lu_valid;        /* factors held, for elements of length h_lu */
  double h_lu;
  double lu[NS * NS];
  int piv[NS];
  long long newton, simplified, jacobians, restarts, factorisations; /* counts */
#if NSTAGES == 3
  casadi_function *jac; /* (X, x_in) -> A, B (NX x NX each) for transformed_newton, or NULL */
  double M3[NX * NX], J3[NX * NX]; /* the held A, B (if j_valid); j_fresh: taken now */
  int j_valid, j_fresh, j_keep;
  double E1[NX * NX], E2r[NX * NX], E2i[NX * NX]; /* LU of its systems (h_e; NX_FACTORED) */
  int p1[NX], p2[NX], e_valid;
  double h_e;
  /* With SECOND_ORDER_ROWS = m > 0: the position columns of the systems divided by their
   * shifts (NX_FACTORED x m: real; complex), the inverse shifts h / L11, h / (L22 + i L32). */
  double P1[NX * (SECOND_ORDER_ROWS + 1)], P2r[NX * (SECOND_ORDER_ROWS + 1)],
      P2i[NX * (SECOND_ORDER_ROWS + 1)];
  double q1, q2r, q2i;
  long long transformed, fallbacks; /* transformed Newton steps; elements it left */
  int retry_unsolved; /* transformed_solve: an element it does not solve returns INFINITY
                         (the driver retries it shorter) instead of refreshing_newton's root */
#endif
} Element;

/* An Element for g and gj, with work space for the largest of the n functions in works[]
 * (g's and gj's among them), unit weights, tolerance tol. Returns 0, or -1 without memory. */
static inline int element_init(Element *el, casadi_function *g, casadi_function *gj,
                        casadi_work *const *works, int n, double tol, int max_newton) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w, n_iw = 0, n_w = 0;
  memset(el, 0, sizeof *el);
  for (int i = 0; i < n; ++i) {
    works[i](&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_iw > n_iw) n_iw = sz_iw;
    if (sz_w > n_w) n_w = sz_w;
  }
  el->g = g, el->gj = gj, el->tol = tol, el->max_newton = max_newton;
  for (int i = 0; i < NX; ++i) el->weight[i] = 1.0;
  el->iw = (casadi_int *)malloc((size_t)(n_iw + 1) * sizeof(casadi_int));
  el->w = (casadi_real *)malloc((size_t)(n_w + 1) * sizeof(casadi_real));
  if (el->iw && el->w) return 0;
  free(el->iw), free(el->w);
  el->iw = NULL, el->w = NULL;
  return -1;
}

static inline void element_free(Element *el) {
  free(el->iw), free(el->w);
  el->iw = NULL, el->w = NULL;
}

/* Call f (an element function) at stages X from x_in over h; its outputs go to res. */
static inline void element_call(Element *el, casadi_function *f, const double *X, const double *xin,
                         double h, casadi_real **res) {
  el->arg[0] = X, el->arg[1] = xin, el->arg[4] = &h;
  f(el->arg, res, el->iw, el->w, 0);
}

static inline void element_g(Element *el, const double *X, const double *xin, double h, double *g) {
  casadi_real *res[1];
  res[0] = g;
  element_call(el, el->g, X, xin, h, res);
}

static inline void element_gj(Element *el, const double *X, const double *xin, double h, double *g,
                       double *J) {
  casadi_real *res[2];
  res[0] = g, res[1] = J;
  element_call(el, el->gj, X, xin, h, res);
  ++el->jacobians;
}

/* Weighted max norm of stage residuals (NS values); NaN if any is NaN. */
static inline double element_norm(const Element *el, const double *a) {
  double m = 0.0;
  for (int i = 0; i < NS; ++i) {
    double v = fabs(a[i]) * el->weight[i % NX];
    if (isnan(v)) return NAN;
    if (v > m) m = v;
  }
  return m;
}

static inline double element_sum_sq(const Element *el, const double *a) {
  double s = 0.0;
  for (int i = 0; i < NS; ++i) {
    double v = a[i] * el->weight[i % NX];
    s += v * v;
  }
  return s;
}

/* Dense LU with partial pivoting of the column-major n x n matrix A (in place); 0 if
 * singular or not finite. With ``inverse`` the diagonal holds the inverses of the pivots,
 * so that the solve multiplies where it would divide (its chain of n divisions was the
 * largest single item of the quarter car's transformed Newton): the same factors to
 * rounding. Called with a constant ``inverse`` through the four names below. */
static inline int lu_factor_pivots(double *A, int *piv, int n, int inverse) {
  for (int k = 0; k < n; ++k) {
    int r = k;
    double big = fabs(A[k + n * k]);
    for (int i = k + 1; i < n; ++i)
      if (fabs(A[i + n * k]) > big) big = fabs(A[i + n * k]), r = i;
    if (!(big > 0.0) || !(big < INFINITY)) return 0;
    piv[k] = r;
    if (r != k)
      for (int j = 0; j < n; ++j) {
        double t = A[k + n * j];
        A[k + n * j] = A[r + n * j];
        A[r + n * j] = t;
      }
    if (inverse) {
      double q = 1.0 / A[k + n * k];
      A[k + n * k] = q;
      for (int i = k + 1; i < n; ++i) A[i + n * k] *= q;
    } else {
      for (int i = k + 1; i < n; ++i) A[i + n * k] /= A[k + n * k];
    }
    for (int j = k + 1; j < n; ++j) {
      double a = A[k + n * j];
      if (a != 0.0)
        for (int i = k + 1; i < n; ++i) A[i + n * j] -= A[i + n * k] * a;
    }
  }
  return 1;
}

/* Solve A x = b in place for one right-hand side, A from lu_factor_pivots (the same
 * ``inverse``). */
static inline void lu_solve_pivots(const double *A, const int *piv, double *b, int n,
                                   int inverse) {
  for (int k = 0; k < n; ++k) {
    double t = b[k];
    b[k] = b[piv[k]];
    b[piv[k]] = t;
  }
  for (int j = 0; j < n; ++j)
    for (int i = j + 1; i < n; ++i) b[i] -= A[i + n * j] * b[j];
  for (int j = n - 1; j >= 0; --j) {
    if (inverse)
      b[j] *= A[j + n * j];
    else
      b[j] /= A[j + n * j];
    for (int i = 0; i < j; ++i) b[i] -= A[i + n * j] * b[j];
  }
}

static inline int lu_factor_n(double *A, int *piv, int n) {
  return lu_factor_pivots(A, piv, n, 0);
}
static inline void lu_solve_n(const double *A, const int *piv, double *b, int n) {
  lu_solve_pivots(A, piv, b, n, 0);
}
/* Pivots stored inverted: the transformed Newton and the sine tests' held factors
 * (fdident/compiled.c). */
static inline int rlu_factor_n(double *A, int *piv, int n) {
  return lu_factor_pivots(A, piv, n, 1);
}
static inline void rlu_solve_n(const double *A, const int *piv, double *b, int n) {
  lu_solve_pivots(A, piv, b, n, 1);
}

/* The same for the NS x NS stage Jacobian: a driver may #define STAGE_LU_FACTOR(A, piv,
 * inverse) and STAGE_LU_SOLVE(A, piv, b, inverse) as versions of these two for n = NS that
 * do the same operations (fdident.compiled.unrolled_lu: their loops written out). */
#ifndef STAGE_LU_FACTOR
#define STAGE_LU_FACTOR(A, piv, inverse) lu_factor_pivots(A, piv, NS, inverse)
#define STAGE_LU_SOLVE(A, piv, b, inverse) lu_solve_pivots(A, piv, b, NS, inverse)
#endif
static inline int lu_factor(double *A, int *piv) { return STAGE_LU_FACTOR(A, piv, 0); }
static inline void lu_solve(const double *A, const int *piv, double *b) {
  STAGE_LU_SOLVE(A, piv, b, 0);
}

#if NSTAGES == 3
/* Dense LU with partial pivoting of the complex column-major n x n matrix Ar + i Ai (in
 * place, the diagonal holding the inverses of the pivots; pivots by |re| + |im|); 0 if
 * singular. A quarter of the real 2n x 2n work. */
static inline int clu_factor_n(double *Ar, double *Ai, int *piv, int n) {
  for (int k = 0; k < n; ++k) {
    int r = k;
    double big = fabs(Ar[k + n * k]) + fabs(Ai[k + n * k]);
    for (int i = k + 1; i < n; ++i) {
      double v = fabs(Ar[i + n * k]) + fabs(Ai[i + n * k]);
      if (v > big) big = v, r = i;
    }
    if (!(big > 0.0) || !(big < INFINITY)) return 0;
    piv[k] = r;
    if (r != k)
      for (int j = 0; j < n; ++j) {
        double t = Ar[k + n * j];
        Ar[k + n * j] = Ar[r + n * j], Ar[r + n * j] = t;
        t = Ai[k + n * j];
        Ai[k + n * j] = Ai[r + n * j], Ai[r + n * j] = t;
      }
    double pr = Ar[k + n * k], pi = Ai[k + n * k], d = pr * pr + pi * pi;
    double qr = pr / d, qi = -pi / d; /* 1 / pivot, kept in its place */
    Ar[k + n * k] = qr, Ai[k + n * k] = qi;
    for (int i = k + 1; i < n; ++i) {
      double ar = Ar[i + n * k], ai = Ai[i + n * k];
      Ar[i + n * k] = ar * qr - ai * qi, Ai[i + n * k] = ar * qi + ai * qr;
    }
    for (int j = k + 1; j < n; ++j) {
      double ur = Ar[k + n * j], ui = Ai[k + n * j];
      if (ur != 0.0 || ui != 0.0)
        for (int i = k + 1; i < n; ++i) {
          double lr = Ar[i + n * k], li = Ai[i + n * k];
          Ar[i + n * j] -= lr * ur - li * ui, Ai[i + n * j] -= lr * ui + li * ur;
        }
    }
  }
  return 1;
}

/* Solve (Ar + i Ai) x = br + i bi in place, the matrix from clu_factor_n. */
static inline void clu_solve_n(const double *Ar, const double *Ai, const int *piv, double *br,
                               double *bi, int n) {
  for (int k = 0; k < n; ++k) {
    double t = br[k];
    br[k] = br[piv[k]], br[piv[k]] = t;
    t = bi[k];
    bi[k] = bi[piv[k]], bi[piv[k]] = t;
  }
  for (int j = 0; j < n; ++j)
    for (int i = j + 1; i < n; ++i) {
      double lr = Ar[i + n * j], li = Ai[i + n * j];
      br[i] -= lr * br[j] - li * bi[j], bi[i] -= lr * bi[j] + li * br[j];
    }
  for (int j = n - 1; j >= 0; --j) {
    double qr = Ar[j + n * j], qi = Ai[j + n * j]; /* 1 / pivot */
    double xr = br[j] * qr - bi[j] * qi, xi = br[j] * qi + bi[j] * qr;
    br[j] = xr, bi[j] = xi;
    for (int i = 0; i < j; ++i) {
      double ur = Ar[i + n * j], ui = Ai[i + n * j];
      br[i] -= ur * xr - ui * xi, bi[i] -= ur * xi + ui * xr;
    }
  }
}
#endif

/* Simplified Newton with the held LU factors. Returns the norm if converged, else INFINITY
 * (X is then left where it stopped: the caller restarts from its guess). */
static inline double simplified_newton(Element *el, double *X, const double *xin, double h) {
  double g[NS], previous = INFINITY;
  for (int it = 0; it <= MAX_SIMPLIFIED; ++it) {
    element_g(el, X, xin, h, g);
    double r = element_norm(el, g);
    if (r <= el->tol) return r;
    if (!(r < KAPPA * previous) || it == MAX_SIMPLIFIED) return INFINITY;
    previous = r;
    lu_solve(el->lu, el->piv, g);
    for (int i = 0; i < NS; ++i) X[i] -= g[i];
    ++el->simplified;
  }
  return INFINITY;
}

/* Full Newton with backtracking from the guess in X. Returns the norm at the returned X. */
static inline double newton(Element *el, double *X, const double *xin, double h) {
  double g[NS], J[NS * NS], dX[NS], trial[NS], gt[NS];
  int piv[NS];
  for (int it = 0; it < el->max_newton; ++it) {
    element_gj(el, X, xin, h, g, J);
    double r = element_norm(el, g);
    if (r <= el->tol) return r;
    ++el->factorisations;
    if (!(r < INFINITY) || !lu_factor(J, piv)) return INFINITY;
    if (el->hold_lu) {
      memcpy(el->lu, J, sizeof J);
      memcpy(el->piv, piv, sizeof piv);
      el->lu_valid = 1, el->h_lu = h;
    }
    memcpy(dX, g, sizeof dX);
    lu_solve(J, piv, dX);
    double f0 = element_sum_sq(el, g), alpha = 1.0;
    for (;;) {
      for (int i = 0; i < NS; ++i) trial[i] = X[i] - alpha * dX[i];
      element_g(el, trial, xin, h, gt);
      if (element_sum_sq(el, gt) <= (1.0 - 1e-4 * alpha) * f0) break;
      alpha *= 0.5;
      if (alpha < MIN_ALPHA) return r; /* no descent: give up from this guess */
    }
    memcpy(X, trial, sizeof trial);
    ++el->newton;
    r = element_norm(el, gt);
    if (r <= el->tol) return r;
  }
  element_g(el, X, xin, h, g);
  return element_norm(el, g);
}

/* The element from x_in over h, root in X (X holds a first guess on entry). Returns the norm
 * at the returned X: converged if <= tol. */
static inline double solve_element(Element *el, double *X, const double *xin, double h, int depth) {
  double guess[NS], r;
  if (el->hold_lu && el->lu_valid && fabs(h / el->h_lu - 1.0) < 0.5) {
    memcpy(guess, X, sizeof guess);
    r = simplified_newton(el, X, xin, h);
    if (r <= el->tol) return r;
    memcpy(X, guess, sizeof guess);
  }
  r = newton(el, X, xin, h);
  if (r <= el->tol) return r;
  ++el->restarts;
  for (int s = 0; s < NSTAGES; ++s) memcpy(X + s * NX, xin, NX * sizeof(double));
  r = newton(el, X, xin, h);
  if (r <= el->tol || depth >= MAX_DEPTH) return r;
  {
    /* Three sub-elements of h/3: their end states are the guess for the stages (2 stages,
     * c = 1/3, 1: the states at h/3 and h; 3 stages: at h/3, 2h/3 and h). */
    double sub[NS], y[NX], ends[3][NX], start = el->time ? *el->time : 0.0;
    memcpy(y, xin, sizeof y);
    for (int k = 0; k < 3; ++k) {
      for (int s = 0; s < NSTAGES; ++s) memcpy(sub + s * NX, y, sizeof y);
      if (el->time) *el->time = start + k * h / 3.0;
      if (el->input) el->input(el->context, y, h / 3.0);
      solve_element(el, sub, y, h / 3.0, depth + 1);
      memcpy(y, sub + (NSTAGES - 1) * NX, sizeof y);
      memcpy(ends[k], y, sizeof y);
    }
    if (el->time) *el->time = start;
    if (el->input) el->input(el->context, xin, h);
    for (int s = 0; s < NSTAGES; ++s)
      memcpy(X + s * NX, ends[NSTAGES == 2 ? 2 * s : s], sizeof y);
  }
  return newton(el, X, xin, h);
}

#if NSTAGES == 3
#define MAX_TRANSFORMED 7
#ifndef KAPPA_TRANSFORMED
#define KAPPA_TRANSFORMED 0.5
#endif
#ifndef THETA_KEEP
#define THETA_KEEP 0.1 /* keep A, B for the next element if every step shrank the residual
                          at least this much */
#endif

static inline double refreshing_newton(Element *el, double *X, const double *xin, double h);

/* A and B of the stage Jacobian I (x) A - h A_RK (x) B from el->jac at the stages X (the
 * quarter car: A = M(x_in)^-1 M(X_3), B = M(x_in)^-1 dF/dy(X_3)), held for the elements after;
 * the factors of their systems are then out of date. */
static inline void transformed_jacobian(Element *el, const double *X, const double *y,
                                        double h) {
  casadi_real *res[2];
  res[0] = el->M3, res[1] = el->J3;
  element_call(el, el->jac, X, y, h, res);
  ++el->jacobians;
  el->j_valid = 1, el->e_valid = 0;
}

/* The factors of RADAU5's transformed systems for the held A, B and the element length h
 * (Hairer & Wanner IV.8, with a mass matrix): with A_RK^-1 = T L T^-1, L block diagonal
 * (L22 = L33, L23 = -L32), one real NX x NX system E1 = L11/h A - B and one complex one,
 * E2 = (L22 + i L32)/h A - B. Sets e_valid (0 if singular).
 *
 * With SECOND_ORDER_ROWS = m > 0 (#defined by the driver where it holds: the quarter car's
 * two displacements, whose rows are those of z' = v), the first m rows of A are those of the
 * identity and the first m rows of B those of the identity shifted by m: row i < m of
 * E = s A - B (s the shift L11/h or (L22 + i L32)/h) reads s x_i - x_(i+m) = w_i. Then
 * x_i = (w_i + x_(i+m)) / s is eliminated (RADAU5's M1 = M2 = m, Hairer & Wanner's second
 * order systems): the NX_FACTORED = NX - m rows after them, with the position columns
 * E_(.,i) / s = A_(.,i) - B_(.,i) / s (P1, P2) added to the columns i + m, are the systems
 * factored. The
 * same solutions to rounding, from systems of order NX_FACTORED (6 instead of 8 for the car). */
static inline void transformed_factor(Element *el, double h) {
  double *E1 = el->E1;
  const int m = SECOND_ORDER_ROWS;
  for (int j = 0; j < NX_FACTORED; ++j)
    for (int i = 0; i < NX_FACTORED; ++i) {
      int k = (i + m) + NX * (j + m);
      double d = el->M3[k] / h, a = el->J3[k];
      E1[i + NX_FACTORED * j] = RADAU_L11 * d - a;
      el->E2r[i + NX_FACTORED * j] = RADAU_L22 * d - a;
      el->E2i[i + NX_FACTORED * j] = RADAU_L32 * d;
    }
#if SECOND_ORDER_ROWS > 0
  {
    double s2 = RADAU_L22 * RADAU_L22 + RADAU_L32 * RADAU_L32;
    el->q1 = h / RADAU_L11, el->q2r = h * RADAU_L22 / s2, el->q2i = -h * RADAU_L32 / s2;
    for (int c = 0; c < m; ++c)
      for (int i = 0; i < NX_FACTORED; ++i) {
        double a = el->M3[(i + m) + NX * c], b = el->J3[(i + m) + NX * c];
        double p1 = a - b * el->q1, p2r = a - b * el->q2r, p2i = -b * el->q2i;
        int k = i + NX_FACTORED * c;
        el->P1[k] = p1, el->P2r[k] = p2r, el->P2i[k] = p2i;
        E1[k] += p1, el->E2r[k] += p2r, el->E2i[k] += p2i;
      }
  }
#endif
  el->factorisations += 2;
  el->e_valid = rlu_factor_n(E1, el->p1, NX_FACTORED) &&
                clu_factor_n(el->E2r, el->E2i, el->p2, NX_FACTORED);
  el->h_e = h;
}

/* Solve E1 x = w in place (w: NX values), E1 from transformed_factor. */
static inline void transformed_real_solve(const Element *el, double *w) {
#if SECOND_ORDER_ROWS > 0
  const int m = SECOND_ORDER_ROWS;
  for (int c = 0; c < m; ++c)
    for (int i = 0; i < NX_FACTORED; ++i) w[m + i] -= el->P1[i + NX_FACTORED * c] * w[c];
  rlu_solve_n(el->E1, el->p1, w + m, NX_FACTORED);
  for (int c = 0; c < m; ++c) w[c] = (w[c] + w[c + m]) * el->q1;
#else
  rlu_solve_n(el->E1, el->p1, w, NX);
#endif
}

/* Solve E2 (xr + i xi) = wr + i wi in place, E2 from transformed_factor. */
static inline void transformed_complex_solve(const Element *el, double *wr, double *wi) {
#if SECOND_ORDER_ROWS > 0
  const int m = SECOND_ORDER_ROWS;
  for (int c = 0; c < m; ++c)
    for (int i = 0; i < NX_FACTORED; ++i) {
      double pr = el->P2r[i + NX_FACTORED * c], pi = el->P2i[i + NX_FACTORED * c];
      wr[m + i] -= pr * wr[c] - pi * wi[c], wi[m + i] -= pr * wi[c] + pi * wr[c];
    }
  clu_solve_n(el->E2r, el->E2i, el->p2, wr + m, wi + m, NX_FACTORED);
  for (int c = 0; c < m; ++c) {
    double ar = wr[c] + wr[c + m], ai = wi[c] + wi[c + m];
    wr[c] = ar * el->q2r - ai * el->q2i, wi[c] = ar * el->q2i + ai * el->q2r;
  }
#else
  clu_solve_n(el->E2r, el->E2i, el->p2, wr, wi, NX);
#endif
}

/* Simplified Newton on the stages with the factored I (x) A - h A_RK (x) B
 * (transformed_factor), each step required to shrink the weighted residual
 * KAPPA_TRANSFORMED-fold. Returns the norm at X if
 * converged (X the root; *rate the largest ratio of successive residuals, 0 after no step),
 * else INFINITY (X then undefined: the caller starts again from its guess). */
static inline double transformed_newton(Element *el, double *X, const double *y, double h,
                                        double *rate) {
  double g[NS], previous = INFINITY, inverse_h = 1.0 / h;
  *rate = 0.0;
  for (int it = 0; it <= MAX_TRANSFORMED; ++it) {
    element_g(el, X, y, h, g);
    double r = element_norm(el, g);
    if (it > 0 && r / previous > *rate) *rate = r / previous;
    if (r <= el->tol) return r;
    if (!(r < KAPPA_TRANSFORMED * previous) || it == MAX_TRANSFORMED) return INFINITY;
    previous = r;
    double w1[NX], w2[NX], w3[NX];
    for (int i = 0; i < NX; ++i) {
      double v1 = RADAU_TI11 * g[i] + RADAU_TI12 * g[NX + i] + RADAU_TI13 * g[2 * NX + i];
      double v2 = RADAU_TI21 * g[i] + RADAU_TI22 * g[NX + i] + RADAU_TI23 * g[2 * NX + i];
      double v3 = RADAU_TI31 * g[i] + RADAU_TI32 * g[NX + i] + RADAU_TI33 * g[2 * NX + i];
      w1[i] = RADAU_L11 * v1 * inverse_h;
      w2[i] = (RADAU_L22 * v2 + RADAU_L23 * v3) * inverse_h;
      w3[i] = (RADAU_L32 * v2 + RADAU_L33 * v3) * inverse_h;
    }
    transformed_real_solve(el, w1);
    transformed_complex_solve(el, w2, w3); /* w2 + i w3 */
    for (int i = 0; i < NX; ++i) {
      double a = w1[i], b = w2[i], c = w3[i];
      X[i] -= RADAU_T11 * a + RADAU_T12 * b + RADAU_T13 * c;
      X[NX + i] -= RADAU_T21 * a + RADAU_T22 * b + RADAU_T23 * c;
      X[2 * NX + i] -= RADAU_T31 * a + RADAU_T32 * b + RADAU_T33 * c;
    }
    ++el->transformed;
  }
  return INFINITY;
}

/* The element from x_in over h, stages in X (a guess on entry), RADAU5's way: the transformed
 * Newton with the A, B held from an earlier element while that converged fast (no step
 * shrank the residual less than THETA_KEEP-fold), its factors kept while h is unchanged; if
 * it does not converge, again with A, B taken at this guess (j_fresh). If that fails too:
 * with retry_unsolved set, INFINITY (not converged; X is the guess again), as RADAU5 does,
 * for the driver to retry a shorter element; else refreshing_newton (full Newton, dG/dX
 * refreshed only where it contracts slowly, then solve_element) from the same guess. Every
 * path meets the same residual test. Returns the norm at X. */
static inline double transformed_solve(Element *el, double *X, const double *xin, double h) {
  double guess[NS], rate = 0.0;
  memcpy(guess, X, sizeof guess);
  el->j_fresh = 0;
  if (!el->j_valid || !el->j_keep) transformed_jacobian(el, X, xin, h), el->j_fresh = 1;
  for (;;) {
    if (!el->e_valid || !(fabs(h - el->h_e) <= 1e-12 * h)) transformed_factor(el, h);
    double r = el->e_valid ? transformed_newton(el, X, xin, h, &rate) : INFINITY;
    if (r <= el->tol) {
      el->j_keep = rate <= THETA_KEEP;
      return r;
    }
    if (el->j_fresh) break;
    memcpy(X, guess, sizeof guess);
    transformed_jacobian(el, X, xin, h), el->j_fresh = 1;
  }
  ++el->fallbacks;
  el->j_keep = 0;
  memcpy(X, guess, sizeof guess);
  if (el->retry_unsolved) return INFINITY;
  return refreshing_newton(el, X, xin, h);
}

/* RADAU5's filter of an estimate e = M(x_in)^-1 (h F(x_in) + sum d_i dQ_i) with the
 * element's real system E1 = L11/h A - B (L11 = 1/gamma0): e := E1^-1 e / h, that is
 * (M(X_3) - gamma0 h dF/dy(X_3))^-1 gamma0 (h F(x_in) + sum d_i dQ_i) for the car. */
static inline void filter_estimate(const Element *el, double *e, double h) {
  transformed_real_solve(el, e);
  for (int i = 0; i < NX; ++i) e[i] /= h;
}
#endif

/* Newton steps from X that refresh dG/dX only when the norm falls by less than REFRESH per
 * step (at most MAX_STEPS), its factors in J and piv (pivots stored inverted if ``inverse``,
 * lu_factor_pivots); *factored: whether the last factorisation succeeded. Returns the norm at
 * the last X, converged or not. */
static inline double refreshing_steps(Element *el, double *X, const double *xin, double h,
                                      double *J, int *piv, int inverse, int *factored) {
  double g[NS];
  element_gj(el, X, xin, h, g, J);
  double r = element_norm(el, g), r_previous = INFINITY;
  *factored = 0;
  for (int it = 0; it < MAX_STEPS && r > el->tol && r < INFINITY; ++it) {
    int refresh = it == 0 || r > REFRESH * r_previous;
    if (it > 0 && refresh) element_gj(el, X, xin, h, g, J);
    if (refresh) {
      ++el->factorisations;
      *factored = STAGE_LU_FACTOR(J, piv, inverse);
      if (!*factored) break;
    }
    r_previous = r;
    STAGE_LU_SOLVE(J, piv, g, inverse);
    for (int i = 0; i < NS; ++i) X[i] -= g[i];
    ++el->newton;
    element_g(el, X, xin, h, g);
    r = element_norm(el, g);
  }
  return r;
}

/* refreshing_steps from the guess in X, its factors dropped after. If they do not converge,
 * solve_element starts again from the guess: the root returned meets the same test whichever
 * path found it. */
static inline double refreshing_newton(Element *el, double *X, const double *xin, double h) {
  double guess[NS], J[NS * NS];
  int piv[NS], factored;
  memcpy(guess, X, sizeof guess);
  double r = refreshing_steps(el, X, xin, h, J, piv, 0, &factored);
  if (r <= el->tol) return r;
  memcpy(X, guess, sizeof guess);
  return solve_element(el, X, xin, h, 0);
}

#if NSTAGES == 3
/* The collocation polynomial of a 3-stage element from x_in with stage increments inc
 * (X_i - x_in at the nodes STAGE_C1 .. STAGE_C3, #defined by the driver) at the fraction
 * theta of its length (theta > 1: extrapolated), into y. */
static inline void collocation_state(double *y, const double *xin, const double *inc,
                                     double theta) {
  const double c[3] = {STAGE_C1, STAGE_C2, STAGE_C3};
  double l[3];
  for (int j = 0; j < 3; ++j) { /* Lagrange basis of the nodes (0, c1, c2, c3) */
    l[j] = theta / c[j];
    for (int m = 0; m < 3; ++m)
      if (m != j) l[j] *= (theta - c[m]) / (c[j] - c[m]);
  }
  for (int i = 0; i < NX; ++i)
    y[i] = xin[i] + l[0] * inc[i] + l[1] * inc[NX + i] + l[2] * inc[2 * NX + i];
}
#endif

/* First guess for the stages of an element of length `step` from y: the previous element's
 * collocation polynomial (through 0 at its start and its stage increments inc at the nodes
 * c), of length h_last, extrapolated to this element's stage times (3 stages: the nodes
 * STAGE_C1 .. STAGE_C3 #defined by the driver). */
static inline void predict_stages(double *X, const double *y, const double *inc, double step,
                           double h_last) {
#if NSTAGES == 2
  for (int k = 0; k < 2; ++k) {
    double t = 1.0 + (step / h_last) * (k == 0 ? 1.0 / 3.0 : 1.0);
    double l1 = -4.5 * t * (t - 1.0), l2 = 1.5 * t * (t - 1.0 / 3.0) - 1.0;
    for (int i = 0; i < NX; ++i) X[k * NX + i] = y[i] + l1 * inc[i] + l2 * inc[NX + i];
  }
#else
  const double c[3] = {STAGE_C1, STAGE_C2, STAGE_C3};
  double x_last[NX]; /* the previous element's start: y - its last increment */
  for (int i = 0; i < NX; ++i) x_last[i] = y[i] - inc[2 * NX + i];
  for (int k = 0; k < 3; ++k) collocation_state(X + k * NX, x_last, inc, 1.0 + (step / h_last) * c[k]);
#endif
}

#endif /* FDIDENT_RADAU_ELEMENT_H */
