/* Rig tests in C: sine tests to periodic steady state, and measured inputs with pre-roll.
 *
 * Compiled by fdident.compiled with the CasADi-generated C (own translation unit) of
 *   radau_g, radau_gj  one Radau IIA element G(X; x_in, u, p, h), where u is, for a sine test
 *                      (SINE_INPUT defined; fdident.integrate.elements.sine_element), the
 *                      frequency [Hz] and the sine's displacement [m] and velocity [m/s] at the
 *                      element's start and stage times (sine_input, once per element, from
 *                      sin and cos tabulated once per output grid: sine_phases), or the fit's
 *                      element input, made from a sample's inputs by element_input
 *                      (sample_input.h; fdident.integrate.elements.sample_element),
 *   rig_force (state, x, v, p) -> force [N] (Eq. 21),
 *   rig_outputs (state, x, v, p) -> the model's NY outputs (DamperModel.outputs),
 * with #defines NX, NSTAGES, NS = NSTAGES NX, NY (outputs), N_ELEMENT_INPUTS (size of u), NE
 * (elements per output or sample interval), TOLERANCE, STAGE_C1 .. STAGE_C<NSTAGES>.
 *
 * Every element is converged to max|G| <= TOLERANCE by the fit's solver (radau_element.h).
 * 2 stages (measured inputs; sine tests, the default): NE equal elements per interval, a
 * sine test's first guess by a quadratic predictor (the previous element's collocation
 * polynomial, extrapolated to the new stage times), a record's by the last increments, solved
 * by held_newton: simplified Newton with the factors of an earlier element's dG/dX first, and
 * a guess corrected by the same element's guess error in the cycle before (step's memory; a
 * record's in its pre-roll and first cycle), then refreshing_newton's steps.
 * 3 stages (sine tests, if chosen: SimulationSettings.sine_stages): also
 *   radau_err (X, x_in, u, p, h) -> RADAU5's embedded error estimate (NX)
 * and error-controlled elements (step_control.h) solved by refreshing_newton (the
 * transformed Newton of the quarter car was no faster here: 4 states).
 */

#include "radau_element.h"
#ifndef SINE_INPUT
#include "sample_input.h"
#endif
#if NSTAGES == 3
#include "step_control.h"
#endif

#define MAX_NEWTON 100

casadi_function radau_g, radau_gj, rig_force, rig_outputs;
casadi_work radau_g_work, radau_gj_work, rig_force_work, rig_outputs_work;
#ifdef SINE_INPUT
casadi_function radau_in;
casadi_work radau_in_work;
#endif
#if NSTAGES == 3
casadi_function radau_err;
casadi_work radau_err_work;
#endif

/* A sine test x = a sin 2 pi tau, v = 2 pi f a cos 2 pi tau, and its element input (used with
 * SINE_INPUT only). */
typedef struct {
  double amplitude, frequency;
  double u[N_ELEMENT_INPUTS]; /* the element's input (Element.arg[2]) */
  double tau;                 /* the element's start [cycles] (Element.time) */
  Element *el;
} Sine;

#ifdef SINE_INPUT
#define TWO_PI 6.283185307179586
#define N_TIMES (NSTAGES + 1) /* an element's start and its stage times */
#if N_ELEMENT_INPUTS < 1 + 2 * N_TIMES + NX
#error "a sine element's input: its frequency, x and v at its start and stage times, then radau_in's"
#endif

/* sin and cos of the element's phases 2 pi tau0, 2 pi (tau0 + c_i h) into sc (2 N_TIMES), in
 * the order of operations of fdident.integrate.elements.sine_input. */
static void element_phases(double *sc, double tau0, double h) {
#if NSTAGES == 2
  const double c[NSTAGES] = {STAGE_C1, STAGE_C2};
#else
  const double c[NSTAGES] = {STAGE_C1, STAGE_C2, STAGE_C3};
#endif
  double phase = TWO_PI * tau0;
  sc[0] = sin(phase), sc[1] = cos(phase);
  for (int i = 0; i < NSTAGES; ++i) {
    phase = TWO_PI * (tau0 + c[i] * h);
    sc[2 + 2 * i] = sin(phase), sc[3 + 2 * i] = cos(phase);
  }
}

/* The element input of the element from x_in, from its phases' sin and cos (element_phases):
 * the sine's part, then radau_in's (the storage at the start, and its Jacobian's entries that
 * are not constant), which reads the sine's displacement at the start. */
static void sine_input(Sine *sine, const double *sc, const double *x_in) {
  const double a = sine->amplitude, speed = TWO_PI * sine->frequency * a;
  sine->u[0] = sine->frequency;
  for (int k = 0; k < N_TIMES; ++k) sine->u[1 + 2 * k] = a * sc[2 * k];
  for (int k = 0; k < N_TIMES; ++k) sine->u[2 + 2 * k] = speed * sc[2 * k + 1];
  const casadi_real *arg[3];
  casadi_real *res[1];
  arg[0] = x_in, arg[1] = sine->u, arg[2] = sine->el->arg[3];
  res[0] = sine->u + 1 + 2 * N_TIMES;
  radau_in(arg, res, sine->el->iw, sine->el->w, 0);
}

/* Element.input: the input of a sub-element solve_element takes (from x_in at sine->tau). */
static void sub_element_input(void *context, const double *x_in, double h) {
  Sine *sine = (Sine *)context;
  double sc[2 * N_TIMES];
  element_phases(sc, sine->tau, h);
  sine_input(sine, sc, x_in);
}

/* The phases of the elements of one cycle of `points` output intervals of NE elements each
 * (element e from tau0 = e h, h = 1 / (points NE)), 2 N_TIMES per element, as sine_runs
 * takes them (the same for every run on that grid). */
FDIDENT_EXPORT void sine_phases(int points, double *table) {
  const double h = 1.0 / ((double)points * NE);
  for (int i = 1; i <= points; ++i)
    for (int e = 0; e < NE; ++e) {
      int element = (i - 1) * NE + e;
      element_phases(table + (size_t)2 * N_TIMES * element, ((double)(i - 1) * NE + e) * h, h);
    }
}
#endif

#if NSTAGES == 3 && !defined(SINE_INPUT)
#error "measured inputs are integrated with 2-stage elements (the fit's sample map)"
#endif

#if NSTAGES == 2
#ifndef HELD_RATE
#define HELD_RATE 0.01 /* (tuned on the Tab. 3 plan: 0.001 and 0.03 within 5 % of it, 0.1 and
                          0.0001 more; 0.001 before the stage LU was written out) */
#endif
/* A sine test's or a measured record's element (all of length h): simplified Newton with the
 * LU factors of the last dG/dX taken (el->lu, held for elements of this length; each step
 * must shrink max|G| KAPPA-fold; where one shrank it less than 1 / HELD_RATE-fold, the next
 * element takes dG/dX anew),
 * then, where that does not converge, Newton steps from the same guess that take dG/dX anew
 * only where max|G| falls by less than REFRESH per step (as refreshing_newton), their factors
 * held for the elements after; after MAX_STEPS, solve_element from the guess. Most elements
 * need no new dG/dX (the input changes little from element to element), and a guess already
 * converged none at all. Every path ends on the same residual test. */
static double held_newton(Element *el, double *X, const double *xin, double h) {
  double guess[NS], g[NS];
  memcpy(guess, X, sizeof guess);
  if (el->lu_valid && el->h_lu == h) {
    double previous = INFINITY, rate = 0.0;
    for (int it = 0; it <= MAX_SIMPLIFIED; ++it) {
      element_g(el, X, xin, h, g);
      double r = element_norm(el, g);
      if (it > 0 && r / previous > rate) rate = r / previous;
      if (r <= el->tol) {
        if (rate > HELD_RATE) el->lu_valid = 0; /* slow: the next element takes dG/dX anew */
        return r;
      }
      if (!(r < KAPPA * previous) || it == MAX_SIMPLIFIED) break;
      previous = r;
      STAGE_LU_SOLVE(el->lu, el->piv, g, 1);
      for (int i = 0; i < NS; ++i) X[i] -= g[i];
      ++el->simplified;
    }
    memcpy(X, guess, sizeof guess);
  }
  /* the factors of these steps held for the elements after */
  double r = refreshing_steps(el, X, xin, h, el->lu, el->piv, 1, &el->lu_valid);
  el->h_lu = h;
  if (r <= el->tol) return r;
  el->lu_valid = 0;
  memcpy(X, guess, sizeof guess);
  return solve_element(el, X, xin, h, 0);
}

/* One element from x (replaced by its end state). inc holds the previous element's stage
 * increments X_i - x_in (zero at a start); its quadratic through (0, 1/3, 1), evaluated at
 * 4/3 and 2, is the first guess (a measured record's: the last increments). An element
 * also has a memory (NULL if none): the root minus that guess at the same element of the
 * cycle before (NaN first: none yet), added to the guess; a sine test's elements have one, a
 * record's have one in its pre-roll and in its first cycle (the pre-roll's inputs again).
 * Near periodic steady state the guess's error repeats from cycle to cycle, so the guess is
 * then mostly converged already. Solved by held_newton. Returns the element's residual. */
static double step(Element *el, double *x, double *inc, double h, double *memory) {
  double X[NS], guess[NS];
  for (int j = 0; j < NX; ++j) {
#ifdef SINE_INPUT
    X[j] = x[j] + inc[NX + j] - 2.0 * inc[j];
    X[NX + j] = x[j] + 4.0 * inc[NX + j] - 9.0 * inc[j];
#else /* the input jumps from sample to sample: the last increments are the better guess */
    X[j] = x[j] + inc[j];
    X[NX + j] = x[j] + inc[NX + j];
#endif
  }
  memcpy(guess, X, sizeof guess);
  if (memory && !isnan(memory[0]))
    for (int j = 0; j < NS; ++j) X[j] += memory[j];
  double r = held_newton(el, X, x, h);
  if (memory) {
    for (int j = 0; j < NS; ++j) memory[j] = X[j] - guess[j];
    if (!(r <= TOLERANCE)) memory[0] = NAN;
  }
  for (int j = 0; j < NS; ++j) inc[j] = X[j] - x[j % NX];
  memcpy(x, X + NX, NX * sizeof(double));
  return r;
}

/* An element of length h from tau0 (for a sine test, sine is not NULL: its input is set from
 * the element's phases, tabulated in `phases` or, if NULL, computed here) that, if it does
 * not converge, is replaced by two of half the length,
 * recursively up to MAX_REFINE times: where the step is too long for a root to exist (a valve
 * law's fold), the discretisation is refined there instead of failing (at worst 31 elements
 * are tried, each with solve_element's restarts). stats[2] counts the elements refined.
 * Returns the largest residual of the elements finally taken. */
#define MAX_REFINE 4
static double refined_step(Element *el, double *x, double *inc, double tau0, double h,
                           Sine *sine, const double *phases, int depth, long long *refined,
                           double *memory) {
  double x_in[NX];
  memcpy(x_in, x, sizeof x_in);
#ifdef SINE_INPUT
  double sc[2 * N_TIMES];
  if (!phases) element_phases(sc, tau0, h), phases = sc;
  sine->tau = tau0;
  sine_input(sine, phases, x);
#else
  (void)sine, (void)phases;
#endif
  double r = step(el, x, inc, h, memory);
  if (r <= TOLERANCE || depth >= MAX_REFINE) return r;
  ++*refined;
  memcpy(x, x_in, sizeof x_in);
  memset(inc, 0, NS * sizeof(double)); /* the predictor assumes equal elements */
  double a = refined_step(el, x, inc, tau0, 0.5 * h, sine, NULL, depth + 1, refined, NULL);
  double b = refined_step(el, x, inc, tau0 + 0.5 * h, 0.5 * h, sine, NULL, depth + 1, refined,
                          NULL);
  memset(inc, 0, NS * sizeof(double));
  return (a > b || isnan(a)) ? a : b;
}

#endif

static double force_at(Element *el, const double *state, double x, double v) {
  double force;
  const casadi_real *arg[4];
  casadi_real *res[1];
  arg[0] = state, arg[1] = &x, arg[2] = &v, arg[3] = el->arg[3];
  res[0] = &force;
  rig_force(arg, res, el->iw, el->w, 0);
  return force;
}

/* The element of these rig tests, parameters p. Returns 0, or -1 without memory. */
static int rig_element(Element *el, const double *p) {
  casadi_work *works[6];
  int n = 0;
  works[n++] = radau_g_work, works[n++] = radau_gj_work;
  works[n++] = rig_force_work, works[n++] = rig_outputs_work;
#if NSTAGES == 3
  works[n++] = radau_err_work;
#endif
#ifdef SINE_INPUT
  works[n++] = radau_in_work;
#endif
  if (element_init(el, radau_g, radau_gj, works, n, TOLERANCE, MAX_NEWTON) != 0) return -1;
  el->arg[3] = p;
  return 0;
}

static void count(const Element *el, long long refined, long long *stats) {
  stats[0] += el->newton;
  stats[1] += el->restarts;
  stats[2] += refined;
}

/* Settled: both peaks changed by less than `steady` [N]; *change gets the larger change. */
static int settled(const double *peaks, const double *previous, double steady, double *change) {
  double a = fabs(peaks[0] - previous[0]), b = fabs(peaks[1] - previous[1]);
  *change = a > b ? a : b;
  return a < steady && b < steady;
}

/* The model's NY outputs (rig_outputs) at n points: states (NX per point), x [m], v [m/s];
 * y gets NY per point. Returns 0, or -1 if out of memory. */
FDIDENT_EXPORT int outputs_at(int n, const double *states, const double *x, const double *v,
                              const double *p, double *y) {
  Element wk;
  if (rig_element(&wk, p) != 0) return -1;
  for (int i = 0; i < n; ++i) {
    const casadi_real *arg[4] = {states + NX * i, x + i, v + i, p};
    casadi_real *res[1] = {y + NY * i};
    rig_outputs(arg, res, wk.iw, wk.w, 0);
  }
  element_free(&wk);
  return 0;
}

#ifdef SINE_INPUT
/* n_runs sine tests; run k has amplitude amp[k] [m] and frequency freq[k] [Hz] and starts at
 * x0[NX k]. Cycles of `points` output intervals of NE elements each are repeated until both
 * force peaks on the output grid change by less than `steady` [N] from one cycle to the next
 * (as Simulator.run_sine with CVODES), or max_cycles. Writes per run the states of the last
 * cycle on its grid (out[(points + 1) NX k ...], start included), the cycles simulated, the
 * last peak change [N] and the largest element residual. stats[0] += Newton steps, stats[1]
 * += restarts, stats[2] += refined (2 stages) or rejected (3 stages) elements; with 3 stages
 * also stats[3] += simplified-Newton steps, stats[4] += accepted elements. With 2 stages the
 * elements are NE equal ones per output interval; with 3 stages they are error-controlled
 * (rtol, atol on the scaled states), at most one output interval long. `phases`: with 2
 * stages, the table sine_phases(points) (or NULL: each element's phases computed as it is
 * taken; the same numbers); not used with 3 stages. Returns 0, or -1 if out of memory. */
#if NSTAGES == 3
/* The 3-stage element from x over h (x replaced by its end state if accepted), from the
 * stage guess in X. Returns its weighted error norm (RADAU5's estimate, weights
 * 1 / (atol + rtol max(|x_in|, |x_out|))), INFINITY if it did not converge; *r gets its
 * residual. */
static double controlled_element(Element *el, double *X, double *x, double h, double rtol,
                                 double atol, double *r) {
  double e[NX];
  casadi_real *res[1];
  *r = refreshing_newton(el, X, x, h);
  if (!(*r <= TOLERANCE)) return INFINITY;
  res[0] = e;
  element_call(el, radau_err, X, x, h, res);
  double worst = 0.0;
  for (int i = 0; i < NX; ++i) {
    double size = fmax(fabs(x[i]), fabs(X[2 * NX + i]));
    double ratio = fabs(e[i]) / (atol + rtol * size);
    if (!(ratio <= worst)) worst = ratio; /* NaN sticks */
  }
  return worst;
}

/* One cycle of a sine test from x (replaced by its end state) in error-controlled 3-stage
 * elements of at most h_max cycles (*h: the next length, kept from cycle to cycle; inc,
 * *h_last: the last element's stage increments and length, for the guess). An element is
 * accepted at an error norm <= 1, else retried shorter (step_control.h), down to 1e-6 of an
 * output interval, where one that still does not converge ends the cycle. The states at the
 * points + 1 output points i / points go to grid (NX each): an element's end state where it
 * ends on the point, else its collocation polynomial (dense output). Returns the largest
 * residual of the elements taken; counts[0] += accepted, counts[1] += rejected. */
static double controlled_cycle(Element *el, StepControl *control, double *x, double *inc,
                               double *h, double *h_last, int points, double h_max,
                               Sine *sine, double rtol, double atol, double *grid,
                               long long *counts) {
  const double h_min = 1e-6 / points;
  double tau = 0.0, worst = 0.0, X[NS], sc[2 * N_TIMES];
  int next = 1; /* the next output point to fill */
  memcpy(grid, x, NX * sizeof(double));
  while (tau < 1.0) {
    double left = 1.0 - tau, step = *h;
    if (*h >= left * (1.0 - 1e-9)) step = left;   /* finish the cycle */
    else if (*h > 0.5 * left) step = 0.5 * left; /* two equal pieces, not a sliver */
    element_phases(sc, tau, step);
    sine->tau = tau;
    sine_input(sine, sc, x);
    predict_stages(X, x, inc, step, *h_last);
    double r, err = controlled_element(el, X, x, step, rtol, atol, &r);
    if (!(err <= 1.0) && step > h_min) { /* too long (or not converged): shorten, retry */
      ++counts[1];
      *h = step_rejected(control, step, err);
      continue;
    }
    if (!(r <= worst)) worst = r;
    if (!(r <= TOLERANCE)) return worst; /* not converged at the shortest length */
    ++counts[0];
    for (int i = 0; i < NS; ++i) inc[i] = X[i] - x[i % NX];
    double end = step == left ? 1.0 : tau + step;
    for (; next <= points && (double)next / points <= end + 1e-9 / points; ++next) {
      double theta = ((double)next / points - tau) / step;
      if (next == points || fabs(theta - 1.0) < 1e-9) memcpy(grid + NX * next, X + 2 * NX, NX * sizeof(double));
      else collocation_state(grid + NX * next, x, inc, theta);
    }
    memcpy(x, X + 2 * NX, NX * sizeof(double));
    tau = end;
    *h_last = step;
    *h = fmin(fmax(step_next(*h, step, step_accepted(control, step, err)), h_min), h_max);
  }
  return worst;
}
#endif

FDIDENT_EXPORT int sine_runs(int n_runs, const double *amp, const double *freq, const double *x0,
              const double *p, int points, int max_cycles, double steady, double rtol,
              double atol, double max_element, const double *phases, double *out, int *cycles,
              double *change, double *residual, long long *stats) {
  Element wk;
  if (rig_element(&wk, p) != 0) return -1;
  const double h = 1.0 / ((double)points * NE); /* element length [cycles] */
  const double two_pi = 6.283185307179586;
  long long refined = 0;
#if NSTAGES == 3
  long long counts[2] = {0, 0}; /* accepted, rejected elements */
  wk.hold_lu = 0; /* refreshing_newton takes a new dG/dX per element */
  (void)phases;
#else
  (void)rtol, (void)atol, (void)max_element;
  double *memory = (double *)malloc(sizeof(double) * NS * (size_t)points * NE);
  if (!memory) {
    element_free(&wk);
    return -1;
  }
#endif
  for (int k = 0; k < n_runs; ++k) {
    double *grid = out + (size_t)(points + 1) * NX * k;
    double x[NX], inc[NS];
    Sine sine;
    sine.amplitude = amp[k], sine.frequency = freq[k], sine.tau = 0.0, sine.el = &wk;
    wk.time = &sine.tau, wk.input = sub_element_input, wk.context = &sine;
    double previous[2] = {0.0, 0.0}, worst = 0.0;
#if NSTAGES == 3
    double h_next = fmin(h, max_element), h_last = h_next;
    StepControl control;
    step_control_init(&control, 4, h); /* RADAU5's estimate is O(h^4) */
#endif
    wk.lu_valid = 0; /* each run from its own factors: results independent of the order */
#if NSTAGES == 2
    for (int e = 0; e < points * NE; ++e) memory[(size_t)NS * e] = NAN; /* no cycle before */
#endif
    wk.arg[2] = sine.u;
    memcpy(x, x0 + NX * k, sizeof x);
    memset(inc, 0, sizeof inc);
    change[k] = INFINITY;
    int cycle = 0;
    while (cycle < max_cycles) {
      ++cycle;
      double peaks[2] = {-INFINITY, INFINITY};
      memcpy(grid, x, sizeof x);
      for (int i = 0; i <= points; ++i) {
#if NSTAGES == 3
        if (i == 0) {
          double r = controlled_cycle(&wk, &control, x, inc, &h_next, &h_last, points,
                                      max_element, &sine, rtol, atol, grid, counts);
          if (!(r <= worst)) worst = r;
          if (!(worst <= TOLERANCE)) break;
        }
        memcpy(x, grid + NX * i, sizeof x); /* the end of the cycle at i = points */
#else
        for (int e = 0; i > 0 && e < NE && worst <= TOLERANCE; ++e) {
          const int element = (i - 1) * NE + e;
          double r = refined_step(&wk, x, inc, ((double)(i - 1) * NE + e) * h, h, &sine,
                                  phases ? phases + (size_t)2 * N_TIMES * element : NULL, 0,
                                  &refined, memory + (size_t)NS * element);
          if (!(r <= worst)) worst = r; /* a NaN residual sticks */
        }
#endif
        if (!(worst <= TOLERANCE)) break; /* not converged: the run stops and reports it */
        memcpy(grid + NX * i, x, sizeof x);
        double phase = two_pi * (double)i / points;
        double force = force_at(&wk, x, amp[k] * sin(phase),
                                two_pi * freq[k] * amp[k] * cos(phase));
        if (force > peaks[0]) peaks[0] = force;
        if (force < peaks[1]) peaks[1] = force;
      }
      if (cycle > 1 && settled(peaks, previous, steady, &change[k])) break;
      if (!(worst <= TOLERANCE)) break; /* not converged: stop and report it */
      previous[0] = peaks[0], previous[1] = peaks[1];
    }
    cycles[k] = cycle;
    residual[k] = worst;
  }
#if NSTAGES == 3
  refined = counts[1];
  stats[4] += counts[0];
#endif
  stats[3] += wk.simplified;
#if NSTAGES == 2
  free(memory);
#endif
  count(&wk, refined, stats);
  element_free(&wk);
  return 0;
}
#else
/* The samples s0 .. s1 - 1 from x. The states after each are written to out (NX per sample,
 * if out is not NULL), the residual of each to residual (if not NULL), and the force peaks
 * after each (at its x_mid and v) to peaks. Stops at the first sample that does not converge
 * and returns its residual (else the largest). */
static double samples(Element *wk, double *x, double *inc, const double *u, int s0, int s1,
                      double *out, double *residual, double *peaks, long long *refined,
                      double *memory, int n_memory) {
  double ue[N_ELEMENT_INPUTS], worst = 0.0;
  wk->arg[2] = ue;
  peaks[0] = -INFINITY, peaks[1] = INFINITY;
  for (int s = s0; s < s1; ++s) {
    double sample_worst = 0.0;
    for (int e = 0; e < NE && sample_worst <= TOLERANCE; ++e) {
      element_input(ue, u + NU * s, e);
      double *m = memory && s < n_memory ? memory + (size_t)NS * (s * NE + e) : NULL;
      double r = refined_step(wk, x, inc, 0.0, 1.0 / NE, NULL, NULL, 0, refined, m);
      if (!(r <= sample_worst)) sample_worst = r;
    }
    if (out) memcpy(out + NX * s, x, NX * sizeof(double));
    if (residual) residual[s] = sample_worst;
    if (!(sample_worst <= worst)) worst = sample_worst;
    if (!(sample_worst <= TOLERANCE)) return worst; /* reported; the rest is not computed */
    double force = force_at(wk, x, ue[0], u[NU * s + 3]);
    if (force > peaks[0]) peaks[0] = force;
    if (force < peaks[1]) peaks[1] = force;
  }
  return worst;
}

/* One measured record of n_samples sample inputs u[NU s ...] (radau.INPUTS), from x0. If
 * n_cycle > 0, its first n_cycle samples are first repeated from x0 until both force peaks
 * (after each sample, at its x_mid and v) change by less than `steady` [N] from one repetition
 * to the next, or max_cycles (the periodic pre-roll of Simulator.run_measured). Writes the
 * record's start state (start, NX), the states after each sample (NX per sample) and the
 * residual of each, the pre-roll repetitions, their last peak change [N] (INFINITY if they did
 * not settle, 0 without pre-roll) and their largest residual. The first sample that does not
 * converge ends the run (its residual is reported; the samples after it are left unset).
 * stats as sine_runs. Returns 0, or -1 if out of memory. */
FDIDENT_EXPORT int measured_run(int n_samples, int n_cycle, const double *x0, const double *u,
                                const double *p, int max_cycles, double steady, double *start,
                                double *states, double *residual, int *cycles, double *change,
                                double *preroll_residual, long long *stats) {
  Element wk;
  if (rig_element(&wk, p) != 0) return -1;
  double *memory = NULL;
  if (n_cycle > 0) {
    memory = (double *)malloc(sizeof(double) * NS * (size_t)n_cycle * NE);
    if (!memory) {
      element_free(&wk);
      return -1;
    }
    for (int e = 0; e < n_cycle * NE; ++e) memory[(size_t)NS * e] = NAN; /* none yet */
  }
  long long refined = 0;
  double x[NX], inc[NS], peaks[2], previous[2] = {0.0, 0.0};
  memcpy(x, x0, sizeof x);
  memset(inc, 0, sizeof inc);
  *cycles = 0;
  *change = n_cycle > 0 ? INFINITY : 0.0;
  *preroll_residual = 0.0;
  while (n_cycle > 0 && *cycles < max_cycles) {
    ++*cycles;
    *preroll_residual = samples(&wk, x, inc, u, 0, n_cycle, NULL, NULL, peaks, &refined,
                                memory, n_cycle);
    if (!(*preroll_residual <= TOLERANCE)) break;
    if (*cycles > 1 && settled(peaks, previous, steady, change)) break;
    previous[0] = peaks[0], previous[1] = peaks[1];
  }
  memcpy(start, x, sizeof x);
  for (int s = 0; s < n_samples; ++s) residual[s] = NAN;
  if (*preroll_residual <= TOLERANCE)
    samples(&wk, x, inc, u, 0, n_samples, states, residual, peaks, &refined, memory, n_cycle);
  stats[3] += wk.simplified;
  count(&wk, refined, stats);
  free(memory);
  element_free(&wk);
  return 0;
}
#endif
