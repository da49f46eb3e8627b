/* Host-only cost driver (not firmware): runs pneugen_step over a deterministic signal so that
 * valgrind's callgrind can count the instructions of every generated function per call.
 *
 * usage: cost_driver N FS   (N samples at FS Hz: tones at 1, 3 and 6 Hz then a 0.5-10 Hz chirp,
 * 3 mm amplitude, plus a small deterministic dither). Prints the last estimate. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "pneugen.h"

int main(int argc, char **argv) {
  long n, k;
  double fs, t, y, phase = 0.0, f;
  unsigned long lcg = 12345u;
  pneugen_out_t o = {0};
  if (argc != 3) {
    fprintf(stderr, "usage: cost_driver N FS\n");
    return 2;
  }
  n = atol(argv[1]);
  fs = atof(argv[2]);
  if (n <= 0 || !(fs > 0.0)) {
    fprintf(stderr, "cost_driver: N and FS must be positive\n");
    return 2;
  }
  pneugen_init(PNEUGEN_P_GAUGE_NOMINAL, PNEUGEN_HEIGHT_NOMINAL, 0);
  for (k = 0; k < n; ++k) {
    t = (double)k / fs;
    if (t < 10.0) f = 1.0;
    else if (t < 20.0) f = 3.0;
    else if (t < 30.0) f = 6.0;
    else f = 0.5 + 9.5 * fmod(t - 30.0, 200.0) / 200.0;
    phase += 2.0 * M_PI * f / fs;
    lcg = lcg * 1103515245u + 12345u;
    y = 3e-3 * sin(phase) + 2e-6 * ((double)((lcg >> 16) & 0x7fff) / 32767.0 - 0.5);
    /* the spring pressure follows the height (about 40 kPa per 10 mm, Table 1) */
    pneugen_step((casadi_real)y, (casadi_real)y,
                 (casadi_real)(PNEUGEN_P_GAUGE_NOMINAL - 4e6 * y), &o);
  }
  printf("%.6f %d %d\n", (double)o.f_hat, o.valid, o.pipe);
  return 0;
}
