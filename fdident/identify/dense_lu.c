/* Dense LU with partial pivoting of column-major NS x NS matrices (NS #defined by the driver
 * this is prepended to: the fit's sample map, the compiled simulation, the quarter car). */

#include <math.h>

/* LU with partial pivoting of the column-major NS x NS matrix A (in place). 0 if singular. */
static int lu_factor(double *A, int *piv) {
  for (int k = 0; k < NS; ++k) {
    int r = k;
    double big = fabs(A[k + NS * k]);
    for (int i = k + 1; i < NS; ++i)
      if (fabs(A[i + NS * k]) > big) big = fabs(A[i + NS * k]), r = i;
    if (!(big > 0.0)) return 0;
    piv[k] = r;
    if (r != k)
      for (int j = 0; j < NS; ++j) {
        double t = A[k + NS * j];
        A[k + NS * j] = A[r + NS * j];
        A[r + NS * j] = t;
      }
    for (int i = k + 1; i < NS; ++i) A[i + NS * k] /= A[k + NS * k];
    for (int j = k + 1; j < NS; ++j) {
      double a = A[k + NS * j];
      if (a != 0.0)
        for (int i = k + 1; i < NS; ++i) A[i + NS * j] -= A[i + NS * k] * a;
    }
  }
  return 1;
}

/* Solve A x = b in place for one right-hand side, A from lu_factor. */
static void lu_solve(const double *A, const int *piv, double *b) {
  for (int k = 0; k < NS; ++k) {
    double t = b[k];
    b[k] = b[piv[k]];
    b[piv[k]] = t;
  }
  for (int j = 0; j < NS; ++j)
    for (int i = j + 1; i < NS; ++i) b[i] -= A[i + NS * j] * b[j];
  for (int j = NS - 1; j >= 0; --j) {
    b[j] /= A[j + NS * j];
    for (int i = 0; i < j; ++i) b[i] -= A[i + NS * j] * b[j];
  }
}
