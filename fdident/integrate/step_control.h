/* The element-length controller of fdident's error-controlled Radau integrators (the quarter
 * car, fdident/ride/radau_car.c; the sine tests, fdident/compiled.c; the Co-Simulation FMU,
 * fdident/export/c/fmu_core.h).
 *
 * An element's embedded error estimate, weighted by 1 / (atol + rtol |y|), has the norm err
 * (accept at err <= 1). It behaves as C h^q with q = ESTIMATE_ORDER, the order of the
 * estimate plus one: 3 for the 2-stage Radau IIA (order 3, its embedded order-2 estimate), 4
 * for the 3-stage (order 5, Hairer & Wanner's embedded order-3 estimate of RADAU5).
 *
 *   step_rejected    the length to retry a rejected element with: 0.9 err^(-1/q), at least
 *                    0.2 of it (0.25 of it if the element did not converge, err = INFINITY);
 *   step_accepted    after an accepted element, the factor of Gustafsson's predictive
 *                    controller (Hairer & Wanner IV.8, Eq. 8.25): the smaller of the
 *                    standard factor 0.9 err^(-1/q) and the one that extrapolates the error's
 *                    trend, (h / h_acc) (err_acc / err)^(1/q), within [0.2, 4];
 *   step_next        the next length from that factor: kept (with the LU factors held for
 *                    simplified Newton) while the factor is in [1, 1.2].
 *
 * C99, static inline only (each library has its own copy).
 */
#ifndef FDIDENT_STEP_CONTROL_H
#define FDIDENT_STEP_CONTROL_H

#include <math.h>

typedef struct {
  int order;         /* ESTIMATE_ORDER q: the estimate is O(h^q) */
  double h_accepted; /* the last accepted element's length */
  double err_last;   /* its error norm (at least 1e-2), 0 before the first */
} StepControl;

static inline void step_control_init(StepControl *c, int order, double h) {
  c->order = order, c->h_accepted = h, c->err_last = 0.0;
}

/* x^(1/q): cbrt for q = 3, two square roots for q = 4. */
static inline double step_root(const StepControl *c, double x) {
  return c->order == 3 ? cbrt(x) : sqrt(sqrt(x));
}

/* x^(-1/q). */
static inline double step_inverse_root(const StepControl *c, double x) {
  return c->order == 3 ? pow(x, -1.0 / 3.0) : 1.0 / sqrt(sqrt(x));
}

/* The length to retry an element of length `step` whose error norm was err > 1 (INFINITY:
 * not converged). */
static inline double step_rejected(const StepControl *c, double step, double err) {
  return step * (err < INFINITY ? fmax(0.2, 0.9 * step_inverse_root(c, err)) : 0.25);
}

/* The growth factor after an accepted element of length `step` with error norm err. */
static inline double step_accepted(StepControl *c, double step, double err) {
  double grow = err > 0 ? 0.9 * step_inverse_root(c, err) : 4.0;
  if (err > 0 && c->err_last > 0)
    grow = fmin(grow, grow * (step / c->h_accepted) * step_root(c, c->err_last / err));
  grow = fmin(4.0, fmax(0.2, grow));
  c->h_accepted = step, c->err_last = fmax(err, 1e-2);
  return grow;
}

/* The next length after `step` grew by `grow`, from the current length h. */
static inline double step_next(double h, double step, double grow) {
  return (grow < 1.0 || grow > 1.2) ? step * grow : h;
}

#endif /* FDIDENT_STEP_CONTROL_H */
