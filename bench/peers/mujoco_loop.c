// The peer of mpcfolio's MuJoCo data generation: a plain C loop over the same model, initial
// states and controls. Writes the visited states and prints the stepping rate.
//   mujoco_loop MODEL.xml SUBSTEPS TRAJS STEPS INIT.bin CONTROLS.bin OUT.bin
// INIT: TRAJS x (nq+nv) f64; CONTROLS: TRAJS x STEPS x nu f64; OUT: TRAJS x STEPS x (nq+nv) f64.
#include <mujoco/mujoco.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double *read_all(const char *path, size_t count) {
  double *buf = malloc(count * sizeof(double));
  FILE *f = fopen(path, "rb");
  if (!f || fread(buf, sizeof(double), count, f) != count) {
    fprintf(stderr, "cannot read %zu values from %s\n", count, path);
    exit(2);
  }
  fclose(f);
  return buf;
}

int main(int argc, char **argv) {
  if (argc != 8) {
    fprintf(stderr, "usage: %s MODEL SUBSTEPS TRAJS STEPS INIT CONTROLS OUT\n", argv[0]);
    return 2;
  }
  char err[1000] = "";
  mjModel *m = mj_loadXML(argv[1], NULL, err, sizeof err);
  if (!m) {
    fprintf(stderr, "%s: %s\n", argv[1], err);
    return 2;
  }
  int substeps = atoi(argv[2]), trajs = atoi(argv[3]), steps = atoi(argv[4]);
  int n = m->nq + m->nv, nu = m->nu;
  double *init = read_all(argv[5], (size_t)trajs * n);
  double *controls = read_all(argv[6], (size_t)trajs * steps * nu);
  double *out = malloc((size_t)trajs * steps * n * sizeof(double));
  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (int i = 0; i < trajs; i++) {
    // A fresh mjData per trajectory, as mpcfolio's generator opens one session per trajectory.
    mjData *d = mj_makeData(m);
    double *x0 = init + (size_t)i * n;
    mju_copy(d->qpos, x0, m->nq);
    mju_copy(d->qvel, x0 + m->nq, m->nv);
    double *row = out + (size_t)i * steps * n;
    memcpy(row, x0, n * sizeof(double));
    for (int t = 0; t + 1 < steps; t++) {
      mju_copy(d->ctrl, controls + ((size_t)i * steps + t) * nu, nu);
      for (int k = 0; k < substeps; k++) mj_step(m, d);
      double *next = row + (size_t)(t + 1) * n;
      mju_copy(next, d->qpos, m->nq);
      mju_copy(next + m->nq, d->qvel, m->nv);
    }
    mj_deleteData(d);
  }
  clock_gettime(CLOCK_MONOTONIC, &t1);
  double secs = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
  FILE *f = fopen(argv[7], "wb");
  fwrite(out, sizeof(double), (size_t)trajs * steps * n, f);
  fclose(f);
  long env_steps = (long)trajs * (steps - 1);
  printf("{\"env_steps\": %ld, \"seconds\": %.6f, \"env_steps_per_second\": %.1f, "
         "\"mujoco_steps_per_second\": %.1f}\n",
         env_steps, secs, env_steps / secs, env_steps * (double)substeps / secs);
  mj_deleteModel(m);
  return 0;
}
