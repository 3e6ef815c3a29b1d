/* Zero-phase filtering by cascaded second-order sections (fdident.rig.butterworth).
 *
 * The recursion of scipy.signal.sosfilt (transposed direct form II, each section
 * normalised to a0 = 1), operation for operation, run forwards and then backwards over
 * the same array: scipy.signal.sosfiltfilt once its padding is in place. Built with
 * -ffp-contract=off, so that no product and sum is fused into one rounding.
 *
 * sos:   n_sections rows of b0 b1 b2 a0 a1 a2 (a0 = 1, not read)
 * zi:    n_sections rows of the two states of a unit step's steady state
 * x:     n samples, filtered in place
 */

static void pass(const double *sos, int n_sections, double *z, double *x, long n, long step)
{
    long i;
    int s;
    for (i = 0; i < n; ++i) {
        double *sample = x + i * step;
        double x_cur = *sample;
        for (s = 0; s < n_sections; ++s) {
            const double *c = sos + 6 * s;
            double *zs = z + 2 * s;
            double x_new = c[0] * x_cur + zs[0];
            zs[0] = c[1] * x_cur - c[4] * x_new + zs[1];
            zs[1] = c[2] * x_cur - c[5] * x_new;
            x_cur = x_new;
        }
        *sample = x_cur;
    }
}

/* Forwards from the state zi * x[0], then backwards from zi * (last output). Returns 0, or
 * -1 if there are more than 32 sections (the states live on the stack). */
int sosfiltfilt(const double *sos, int n_sections, const double *zi, double *x, long n)
{
    double z[64];
    double start;
    int j;
    if (n_sections > 32)
        return -1;
    if (n < 1)
        return 0;
    start = x[0];
    for (j = 0; j < 2 * n_sections; ++j)
        z[j] = zi[j] * start;
    pass(sos, n_sections, z, x, n, 1);
    start = x[n - 1];
    for (j = 0; j < 2 * n_sections; ++j)
        z[j] = zi[j] * start;
    pass(sos, n_sections, z, x + (n - 1), n, -1);
    return 0;
}
