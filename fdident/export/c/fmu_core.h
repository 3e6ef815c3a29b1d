/* The damper of an fdident FMU, shared by its FMI 2.0 and FMI 3.0 interfaces (fmi2.c, fmi3.c).
 *
 * fdident_model.h (written by fdident.export.fmu) #defines NX (states), NS = 2 NX, NP
 * (parameters), NY (outputs), the error control of Co-Simulation (RTOL, ATOL, NEWTON_FRACTION)
 * and the parameters' start values; fdident_model.c holds the CasADi-generated functions
 *   fdident_fmu_rhs (s, x, v, p) -> ds/dt                        (NX)
 *   fdident_fmu_out (s, x, v, p) -> outputs                      (NY)
 *   fdident_fmu_g   (X, s_in, u, p, h, tau0) -> G                (NS)
 *   fdident_fmu_gj  (X, s_in, u, p, h, tau0) -> G, dG/dX         (NS, NS x NS)
 *   fdident_fmu_err (X, s_in, u, p, h, tau0) -> embedded error   (NX)
 * of the states s, the rise of the model's states above their rest state (zero at rest,
 * whatever the parameters), with u = (x0, x1, v0, v1, L, H) the step's inputs: displacement
 * and velocity at the start and end of the interval L they are interpolated over, and H.
 *
 * Model Exchange: the importer integrates ds/dt. Co-Simulation: core_step integrates over a
 * communication step H with Radau IIA elements (2 stages, order 3, L-stable), each solved to
 * convergence by fdident's element solver (radau_element.h) and its length chosen from the
 * embedded error estimate (weighted by 1 / (ATOL + RTOL |s|), accepted at <= 1) by
 * fdident's step-size controller (step_control.h, shared with the quarter car). The inputs over the step from t_k to t_k + H are the cubic Hermite
 * interpolant of the displacement through the last two communication points, (x, v) at
 * t_k - L and at t_k (L the last step), at the same fraction tau / H of it, and the velocity is its derivative: the FMU runs
 * one communication step behind its inputs, and the velocity it integrates is smooth and
 * consistent with the displacement (a staircase velocity would excite the FD valve's pilot
 * as a high-frequency input does; extrapolating into the step overshoots at every peak). On
 * the first step (no earlier point) the velocity is held and the displacement follows it.
 * An element that does not converge at the shortest
 * length (1e-6 H) ends the step with an error and a message: never a silent result.
 */
#ifndef FDIDENT_FMU_CORE_H
#define FDIDENT_FMU_CORE_H

#include <stdio.h>

#include "fdident_model.h"
#include "radau_element.h"
#include "step_control.h"

#define MAX_NEWTON 50

/* The generated functions carry a suffix of the model (FMU_RHS = fdident_fmu_rhs_<suffix>, as
 * fdident_model.h #defines them), so that two different dampers loaded into one process
 * never call each other's functions, however the host loads them. */
extern casadi_function FMU_RHS, FMU_OUT, FMU_G, FMU_GJ, FMU_ERR;
extern casadi_work FMU_RHS_WORK, FMU_OUT_WORK, FMU_G_WORK, FMU_GJ_WORK, FMU_ERR_WORK;

/* Value references (the model descriptions use the same numbers). */
#define VR_TIME 0
#define VR_DISPLACEMENT 1
#define VR_VELOCITY 2
#define VR_OUTPUT 3                 /* NY outputs */
#define VR_STATE (VR_OUTPUT + NY)   /* NX states */
#define VR_DERIVATIVE (VR_STATE + NX) /* NX state derivatives */
#define VR_PARAMETER 100            /* NP parameters */

typedef struct {
  double time, x, v;
  double s[NX];     /* states: rise above the rest state */
  double p[NP];     /* parameters */
  double h;         /* next element length of Co-Simulation [s] (0: not yet chosen) */
  double tau0;      /* start of the current element within the step [s] */
  double u[6];      /* the step's inputs: x0, x1, v0, v1, L, H */
  double v_last, h_last, x_last; /* velocity and length of the last step (h_last 0: none yet) */
  Element el;
  long long accepted, rejected;
  char message[256];
} Core;

static int core_init(Core *c) {
  casadi_work *const works[5] = {FMU_RHS_WORK, FMU_OUT_WORK, FMU_G_WORK, FMU_GJ_WORK,
                                 FMU_ERR_WORK};
  memset(c, 0, sizeof *c);
  if (element_init(&c->el, FMU_G, FMU_GJ, works, 5, NEWTON_FRACTION,
                   MAX_NEWTON) != 0)
    return -1;
  memcpy(c->p, PARAMETER_START, sizeof c->p);
  c->el.arg[2] = c->u, c->el.arg[3] = c->p, c->el.arg[5] = &c->tau0;
  c->el.time = &c->tau0, c->el.hold_lu = 1;
  return 0;
}

static void core_reset(Core *c) {
  c->time = c->x = c->v = 0.0;
  memset(c->s, 0, sizeof c->s);
  memcpy(c->p, PARAMETER_START, sizeof c->p);
  c->h = 0.0, c->el.lu_valid = 0;
  c->v_last = c->h_last = 0.0;
  c->accepted = c->rejected = 0;
}

static void core_free(Core *c) { element_free(&c->el); }

static void core_call(Core *c, casadi_function *f, double *res0) {
  const casadi_real *arg[4];
  casadi_real *res[1];
  arg[0] = c->s, arg[1] = &c->x, arg[2] = &c->v, arg[3] = c->p;
  res[0] = res0;
  f(arg, res, c->el.iw, c->el.w, 0);
}

static void core_outputs(Core *c, double *y) { core_call(c, FMU_OUT, y); }
static void core_derivatives(Core *c, double *ds) { core_call(c, FMU_RHS, ds); }

/* The value of reference vr into *value; 0, or -1 if there is no such variable. */
static int core_get(Core *c, unsigned vr, double *value) {
  if (vr == VR_TIME) *value = c->time;
  else if (vr == VR_DISPLACEMENT) *value = c->x;
  else if (vr == VR_VELOCITY) *value = c->v;
  else if (vr >= VR_OUTPUT && vr < VR_OUTPUT + NY) {
    double y[NY];
    core_outputs(c, y);
    *value = y[vr - VR_OUTPUT];
  } else if (vr >= VR_STATE && vr < VR_STATE + NX) *value = c->s[vr - VR_STATE];
  else if (vr >= VR_DERIVATIVE && vr < VR_DERIVATIVE + NX) {
    double ds[NX];
    core_derivatives(c, ds);
    *value = ds[vr - VR_DERIVATIVE];
  } else if (vr >= VR_PARAMETER && vr < VR_PARAMETER + NP) *value = c->p[vr - VR_PARAMETER];
  else return -1;
  return 0;
}

/* Set an input, a parameter or (initialization, Model Exchange) a state; -1 otherwise. */
static int core_set(Core *c, unsigned vr, double value, int states_too) {
  if (vr == VR_DISPLACEMENT) c->x = value;
  else if (vr == VR_VELOCITY) c->v = value;
  else if (vr >= VR_PARAMETER && vr < VR_PARAMETER + NP) c->p[vr - VR_PARAMETER] = value;
  else if (states_too && vr >= VR_STATE && vr < VR_STATE + NX) c->s[vr - VR_STATE] = value;
  else return -1;
  return 0;
}

static double core_error_norm(Core *c, const double *X, const double *s_in, double h) {
  double e[NX];
  casadi_real *res[1];
  res[0] = e;
  element_call(&c->el, FMU_ERR, X, s_in, h, res);
  double worst = 0.0;
  for (int i = 0; i < NX; ++i) {
    double size = fmax(fabs(s_in[i]), fabs(X[NX + i]));
    double ratio = fabs(e[i]) / (ATOL + RTOL * size);
    if (isnan(ratio)) return NAN;
    if (ratio > worst) worst = ratio;
  }
  return worst;
}

/* Integrate the states over a communication step of H seconds (the inputs held as the module
 * comment says). Returns 0, or -1 with c->message set if an element did not converge (the
 * states are then those at the start of the step). */
static int core_step(Core *c, double H) {
  const double h_min = 1e-6 * H;
  double y[NX], X[NS], inc[NS], tau = 0.0;
  double h = c->h > 0.0 ? fmin(c->h, H) : fmin(H, 1e-4), h_last = h;
  StepControl control;
  step_control_init(&control, 3, h); /* the 2-stage element's order-2 estimate: O(h^3) */
  if (!(H > 0.0)) {
    snprintf(c->message, sizeof c->message, "communication step %g s is not positive", H);
    return -1;
  }
  if (c->h_last > 0.0) c->u[0] = c->x_last, c->u[2] = c->v_last, c->u[4] = c->h_last;
  else c->u[0] = c->x - c->v * H, c->u[2] = c->v, c->u[4] = H; /* first: the velocity held */
  c->u[1] = c->x, c->u[3] = c->v, c->u[5] = H;
  memcpy(y, c->s, sizeof y);
  memset(inc, 0, sizeof inc);
  while (tau < H) {
    double left = H - tau, step = h;
    if (h >= left * (1.0 - 1e-9)) step = left;
    else if (h > 0.5 * left) step = 0.5 * left;
    c->tau0 = tau;
    for (int i = 0; i < NX; ++i) c->el.weight[i] = 1.0 / (ATOL + RTOL * fabs(y[i]));
    for (int k = 0; k < 2; ++k) { /* guess: the last element's collocation polynomial */
      double t = 1.0 + (step / h_last) * (k == 0 ? 1.0 / 3.0 : 1.0);
      double l1 = -4.5 * t * (t - 1.0), l2 = 1.5 * t * (t - 1.0 / 3.0) - 1.0;
      for (int i = 0; i < NX; ++i) X[k * NX + i] = y[i] + l1 * inc[i] + l2 * inc[NX + i];
    }
    double r = solve_element(&c->el, X, y, step, 0);
    double err = r <= NEWTON_FRACTION ? core_error_norm(c, X, y, step) : INFINITY;
    if (!(err <= 1.0) && step > h_min) { /* too long (or not converged): shorten, retry */
      ++c->rejected;
      h = step_rejected(&control, step, err);
      memset(inc, 0, sizeof inc);
      h_last = h;
      continue;
    }
    if (!(r <= NEWTON_FRACTION) || !(err <= 1.0)) {
      snprintf(c->message, sizeof c->message,
               "the Radau element at t = %.9g s (length %.3g s) did not converge: residual "
               "%.3g, error %.3g (limits %g and 1)",
               c->time + tau, step, r, err, NEWTON_FRACTION);
      return -1;
    }
    ++c->accepted;
    for (int i = 0; i < NS; ++i) inc[i] = X[i] - y[i % NX];
    memcpy(y, X + NX, sizeof y);
    tau = step == left ? H : tau + step;
    h_last = step;
    h = fmax(step_next(h, step, step_accepted(&control, step, err)), h_min);
  }
  memcpy(c->s, y, sizeof y);
  c->time += H;
  c->h = h;
  c->v_last = c->v, c->h_last = H, c->x_last = c->x;
  return 0;
}

#endif /* FDIDENT_FMU_CORE_H */
