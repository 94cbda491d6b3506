// The C side of the MuJoCo wrapper. MuJoCo reports fatal errors through `mju_user_error`, which
// must not return; we leave the failed call with longjmp to a setjmp armed here, so no Rust
// frame ever sits between the two and no Rust panic ever crosses C. Warnings are recorded per
// thread instead of MuJoCo's default (stdout and MUJOCO_LOG.TXT).

#include <mujoco/mujoco.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MPCF_MSG 1000

static _Thread_local jmp_buf *armed = NULL;
static _Thread_local char last_error[MPCF_MSG];
static _Thread_local char last_warning[MPCF_MSG];

static void on_error(const char *msg) {
  snprintf(last_error, MPCF_MSG, "%s", msg);
  if (armed) {
    longjmp(*armed, 1);
  }
  // An error outside a guarded call has no way back; the tuner runs trials in worker
  // processes, so this ends one trial, not the run.
  fprintf(stderr, "mpcfolio: fatal MuJoCo error outside a guarded call: %s\n", msg);
  abort();
}

static void on_warning(const char *msg) { snprintf(last_warning, MPCF_MSG, "%s", msg); }

void mpcf_install_handlers(void) {
  mju_user_error = on_error;
  mju_user_warning = on_warning;
}

const char *mpcf_last_error(void) { return last_error; }
const char *mpcf_last_warning(void) { return last_warning; }

// Loads `xml` as the file `name` through a virtual file system, so a model can come from memory.
// Returns NULL with MuJoCo's message in `err` on failure.
mjModel *mpcf_load_xml_string(const char *name, const char *xml, int len, char *err, int err_sz) {
  mjVFS *vfs = malloc(sizeof(mjVFS));
  if (!vfs) {
    snprintf(err, err_sz, "out of memory for the virtual file system");
    return NULL;
  }
  mj_defaultVFS(vfs);
  if (mj_makeEmptyFileVFS(vfs, name, len) != 0) {
    snprintf(err, err_sz, "cannot create virtual file %s", name);
    free(vfs);
    return NULL;
  }
  int i = mj_findFileVFS(vfs, name);
  memcpy(vfs->filedata[i], xml, len);
  mjModel *m = NULL;
  jmp_buf here;
  jmp_buf *outer = armed;
  armed = &here;
  if (setjmp(here) == 0) {
    m = mj_loadXML(name, vfs, err, err_sz);
  } else {
    snprintf(err, err_sz, "%s", last_error);
    m = NULL;
  }
  armed = outer;
  mj_deleteVFS(vfs);
  free(vfs);
  return m;
}

mjModel *mpcf_load_xml_file(const char *path, char *err, int err_sz) {
  mjModel *m = NULL;
  jmp_buf here;
  jmp_buf *outer = armed;
  armed = &here;
  if (setjmp(here) == 0) {
    m = mj_loadXML(path, NULL, err, err_sz);
  } else {
    snprintf(err, err_sz, "%s", last_error);
    m = NULL;
  }
  armed = outer;
  return m;
}

// Runs BODY with the error handler armed; evaluates to 0, or 1 after a MuJoCo error (message in
// mpcf_last_error; the data must then be reset before further use).
#define GUARDED(BODY)                                                                        \
  do {                                                                                       \
    jmp_buf here;                                                                            \
    jmp_buf *outer = armed;                                                                  \
    armed = &here;                                                                           \
    int failed = 0;                                                                          \
    if (setjmp(here) == 0) {                                                                 \
      BODY;                                                                                  \
    } else {                                                                                 \
      failed = 1;                                                                            \
    }                                                                                        \
    armed = outer;                                                                           \
    return failed;                                                                           \
  } while (0)

// `substeps` calls of mj_step.
int mpcf_step(const mjModel *m, mjData *d, int substeps) {
  GUARDED(for (int k = 0; k < substeps; k++) mj_step(m, d));
}

// Position-dependent quantities (body and site poses, centres of mass) of d's qpos.
int mpcf_kinematics(const mjModel *m, mjData *d) {
  GUARDED(mj_kinematics(m, d); mj_comPos(m, d));
}

// mj_forward under the guard.
int mpcf_forward(const mjModel *m, mjData *d) { GUARDED(mj_forward(m, d)); }
