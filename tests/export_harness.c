/* Test harness of an exported package (tests/test_export.py), compiled against its static
 * library with -DPKG_HEADER='"ospnn_<name>.h"' -DPKG=ospnn_<name> -DPKGU=OSPNN_<NAME>.
 *
 *   harness SAMPLE.csv MODE OUT.csv [q0 ...]
 *
 * Every sample is read before any step, so no stdio runs between the allocation counts. Modes:
 *   replay       one context (inside a struct with a canary after it): per sample t, tau, status,
 *                q_hat; checks the canary; counts allocations during the steps when the
 *                interposer (alloc_counter.c, LD_PRELOAD) is loaded, after a positive control
 *   null_tau     as replay with in.tau_applied = NULL (the step keeps the torque itself)
 *   reset_at     as replay after reset_at(q0) (q0 from the command line)
 *   interleaved  contexts A (defaults) and B (ctrl.kv[0] x 1.5): each alone, then stepped in turn
 *   nan          a NaN in q[2] at sample 50 (and in t at 60, in the last joint's dq at 70 where read)
 *   statuses     the limits, an uninitialised context, bad parameters
 *   singular     limits.max_condition = LIMIT (argv[4]) and sample K (argv[5]): prints the status
 * Prints "key value" lines on stdout; exit 0 when its own checks hold.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include PKG_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define API(x) CAT(PKG, CAT(_, x))
#define MAC(x) CAT(PKGU, CAT(_, x))
#define N MAC(N)
#define REAL API(real)
#define MAX_SAMPLES 4000
#define COLUMNS (1 + N + MAC(READS_DQ) * N + MAC(READS_TAU_APPLIED) * N + MAC(N_REF))

static API(in) ins[MAX_SAMPLES];
static REAL applied[MAX_SAMPLES][N];
static REAL taus[4][MAX_SAMPLES][N];
static int statuses[MAX_SAMPLES];
static REAL q_hats[MAX_SAMPLES][N];
static long count;

static struct {
  API(ctx) ctx;
  unsigned char canary[256];
} guarded;

static int read_samples(const char *path) {
  static char line[16384];
  FILE *f = fopen(path, "r");
  if (!f || !fgets(line, sizeof line, f)) return 0;
  while (count < MAX_SAMPLES && fgets(line, sizeof line, f)) {
    double x[COLUMNS];
    char *p = line, *end;
    int c = 0;
    for (int i = 0; i < COLUMNS; ++i) {
      x[i] = strtod(p, &end);
      if (end == p) return 0;
      p = end + (*end == ',');
    }
    memset(&ins[count], 0, sizeof ins[count]);
    ins[count].t = (REAL)x[c++];
    for (int j = 0; j < N; ++j) ins[count].q[j] = (REAL)x[c++];
    for (int j = 0; j < N; ++j) ins[count].dq[j] = MAC(READS_DQ) ? (REAL)x[c++] : 0;
    if (MAC(READS_TAU_APPLIED)) {
      for (int j = 0; j < N; ++j) applied[count][j] = (REAL)x[c++];
      ins[count].tau_applied = applied[count];
    }
#if MAC(EXTERNAL_REFERENCE)
    for (int j = 0; j < 3; ++j) ins[count].x_des[j] = (REAL)x[c++];
    for (int j = 0; j < 9; ++j) ins[count].R_des[j] = (REAL)x[c++];
    for (int j = 0; j < MAC(M); ++j) ins[count].xd_des[j] = (REAL)x[c++];
    for (int j = 0; j < MAC(M); ++j) ins[count].xdd_des[j] = (REAL)x[c++];
#endif
    count++;
  }
  fclose(f);
  return count > 0;
}

static long (*allocation_calls)(void);

static void write_rows(const char *path, int which) {
  FILE *f = fopen(path, "w");
  for (long k = 0; k < count; ++k) {
    fprintf(f, "%.17g", (double)ins[k].t);
    for (int j = 0; j < N; ++j) fprintf(f, ",%.17g", (double)taus[which][k][j]);
    fprintf(f, ",%d", statuses[k]);
    for (int j = 0; j < N; ++j) fprintf(f, ",%.17g", (double)q_hats[k][j]);
    fprintf(f, "\n");
  }
  fclose(f);
}

static int replay(API(ctx) * ctx, int which, int null_tau, int record) {
  API(out) out;
  for (long k = 0; k < count; ++k) {
    API(in) in = ins[k];
    if (null_tau) in.tau_applied = NULL;
    int status = API(step)(ctx, &in, &out);
    memcpy(taus[which][k], out.tau, sizeof out.tau);
    if (record) {
      statuses[k] = status;
      memcpy(q_hats[k], out.q_hat, sizeof out.q_hat);
    }
  }
  return 0;
}

static int expect(int ok, const char *what) {
  printf("%s %s\n", what, ok ? "ok" : "FAILED");
  return ok ? 0 : 1;
}

static int mode_replay(const char *out, int null_tau, int argc, char **argv) {
  long before = 0, after = 0, control = -1;
  int failures = 0;
  memset(guarded.canary, 0xA5, sizeof guarded.canary);
  if (API(init)(&guarded.ctx, NULL) != MAC(OK)) return 2;
  if (argc > 0) { /* reset_at(q0) */
    REAL q0[N];
    for (int j = 0; j < N && j < argc; ++j) q0[j] = (REAL)strtod(argv[j], NULL);
    if (API(reset_at)(&guarded.ctx, q0) != MAC(OK)) return 2;
  }
  if (allocation_calls) { /* positive control: the interposer sees a malloc and a free */
    long c0 = allocation_calls();
    volatile char *p = malloc(64);
    if (p) p[0] = 1;
    free((void *)p);
    control = allocation_calls() - c0;
    before = allocation_calls();
  }
  replay(&guarded.ctx, 0, null_tau, 1);
  if (allocation_calls) {
    after = allocation_calls();
    printf("allocation_control %ld\nallocations_during_steps %ld\n", control, after - before);
  } else {
    printf("allocations unavailable\n");
  }
  for (size_t i = 0; i < sizeof guarded.canary; ++i) failures += guarded.canary[i] != 0xA5;
  failures = expect(failures == 0, "canary");
  printf("context_bytes %lu\nsamples %ld\n", (unsigned long)sizeof guarded.ctx, count);
  write_rows(out, 0);
  return failures;
}

static int mode_interleaved(void) {
  static API(ctx) a, b, a2, b2;
  API(out) out;
  int failures = 0, index = API(param_index)("ctrl.kv");
  REAL kv;
  if (index < 0 || API(init)(&a, NULL) || API(init)(&b, NULL) || API(init)(&a2, NULL) || API(init)(&b2, NULL))
    return 2;
  API(get_param)(&b, index, &kv);
  API(set_param)(&b, index, kv * (REAL)1.5);
  API(set_param)(&b2, index, kv * (REAL)1.5);
  replay(&a, 0, 0, 0);
  replay(&b, 1, 0, 0);
  for (long k = 0; k < count; ++k) { /* in turn: A then B, every sample */
    API(step)(&a2, &ins[k], &out);
    memcpy(taus[2][k], out.tau, sizeof out.tau);
    API(step)(&b2, &ins[k], &out);
    memcpy(taus[3][k], out.tau, sizeof out.tau);
  }
  failures += expect(memcmp(taus[0], taus[2], sizeof(REAL) * N * count) == 0, "interleaved_A_equals_alone");
  failures += expect(memcmp(taus[1], taus[3], sizeof(REAL) * N * count) == 0, "interleaved_B_equals_alone");
  failures += expect(memcmp(taus[0], taus[1], sizeof(REAL) * N * count) != 0, "A_and_B_differ");
  return failures;
}

static int finite_all(const REAL *x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

static int mode_nan(void) {
  static API(ctx) ctx, twin;
  API(out) out, good;
  API(in) in;
  int failures = 0, status;
  if (count < 80 || API(init)(&ctx, NULL) || API(init)(&twin, NULL)) return 2;
  for (long k = 0; k < 50; ++k) {
    API(step)(&ctx, &ins[k], &good);
    API(step)(&twin, &ins[k], &out);
  }
  in = ins[50];
  in.q[2] = (REAL)NAN;
  status = API(step)(&ctx, &in, &out);
  failures += expect(status == MAC(BAD_INPUT) && out.joint == 2, "nan_q_status");
  failures += expect(finite_all(out.tau, N) && memcmp(out.tau, good.tau, sizeof out.tau) == 0, "nan_q_tau_held");
  /* the failed step changed nothing: the next sample gives what a context that never saw it gives */
  API(step)(&ctx, &ins[51], &out);
  API(step)(&twin, &ins[51], &good);
  failures += expect(memcmp(out.tau, good.tau, sizeof out.tau) == 0, "nan_state_untouched");
  in = ins[60];
  in.t = (REAL)INFINITY;
  status = API(step)(&ctx, &in, &out);
  failures += expect(status == MAC(BAD_INPUT) && finite_all(out.tau, N), "inf_t_status");
  if (MAC(READS_DQ)) {
    in = ins[70];
    in.dq[N - 1] = (REAL)NAN; /* the last joint: any arm has it */
    status = API(step)(&ctx, &in, &out);
    failures += expect(status == MAC(BAD_INPUT) && out.joint == N - 1 && finite_all(out.tau, N), "nan_dq_status");
  }
  return failures;
}

static int mode_statuses(void) {
  static API(ctx) ctx, zeroed;
  static REAL params[MAC(N_PARAMS)];
  API(out) out;
  int failures = 0, status;
  REAL value;
  /* an uninitialised context: refused, zero torque */
  memset(&zeroed, 0, sizeof zeroed);
  status = API(step)(&zeroed, &ins[0], &out);
  failures += expect(status == MAC(UNINITIALISED) && out.tau[0] == 0, "uninitialised");
  /* bad parameters */
  memcpy(params, API(default_params), sizeof params);
  params[0] = (REAL)NAN;
  failures += expect(API(init)(&ctx, params) == MAC(BAD_PARAM), "init_nan_param");
  failures += expect(API(init)(&ctx, NULL) == MAC(OK), "init_defaults");
  failures += expect(API(set_param)(&ctx, -1, 1) == MAC(BAD_PARAM) &&
                         API(set_param)(&ctx, MAC(N_PARAMS), 1) == MAC(BAD_PARAM) &&
                         API(set_param)(&ctx, 0, (REAL)INFINITY) == MAC(BAD_PARAM),
                     "set_param_refuses");
  failures += expect(API(param_index)("limits.max_condition") == MAC(PARAM_MAX_CONDITION) &&
                         API(param_index)("no.such") == -1,
                     "param_index");
  /* singular: every pose is beyond a condition limit of 1; the torque held at 0 */
  API(set_param)(&ctx, MAC(PARAM_MAX_CONDITION), (REAL)1.0);
  status = API(step)(&ctx, &ins[0], &out);
  failures += expect(status == MAC(SINGULAR) && out.tau[0] == 0, "singular");
  API(get_param)(&ctx, MAC(PARAM_MAX_CONDITION), &value);
  API(init)(&ctx, NULL);
  /* a good step, then a blow-up limit below its torque: TORQUE with the good torque held */
  API(step)(&ctx, &ins[0], &out);
  {
    API(out) held = out;
    API(set_param)(&ctx, MAC(PARAM_BLOWUP_TORQUE), (REAL)1e-9);
    status = API(step)(&ctx, &ins[1], &out);
    failures += expect(status == MAC(TORQUE) && out.joint >= 0 && memcmp(out.tau, held.tau, sizeof out.tau) == 0,
                       "torque_blowup");
  }
  /* the NN's weights: a norm limit of 0 is exceeded by the seeded V */
  API(init)(&ctx, NULL);
  API(set_param)(&ctx, MAC(PARAM_MAX_WEIGHT_NORM), 0);
  status = API(step)(&ctx, &ins[0], &out);
  printf("weights_status %d\n", status);
  /* reset restores the initial state: the first sample again gives the first torque */
  API(init)(&ctx, NULL);
  {
    API(out) first, again;
    API(step)(&ctx, &ins[0], &first);
    API(step)(&ctx, &ins[1], &out);
    API(reset)(&ctx);
    API(step)(&ctx, &ins[0], &again);
    failures += expect(memcmp(first.tau, again.tau, sizeof first.tau) == 0, "reset");
  }
  printf("status_text_singular %s\n", API(status_text)(MAC(SINGULAR)));
  return failures;
}

static int mode_singular(double limit, long k) {
  static API(ctx) ctx;
  API(out) out;
  if (k < 0 || k >= count || API(init)(&ctx, NULL) != MAC(OK)) return 2;
  API(set_param)(&ctx, MAC(PARAM_MAX_CONDITION), (REAL)limit);
  printf("status %d\n", API(step)(&ctx, &ins[k], &out));
  return 0;
}

int main(int argc, char **argv) {
  if (argc < 4 || !read_samples(argv[1])) {
    fprintf(stderr, "usage: harness SAMPLE.csv MODE OUT.csv [q0 ...]\n");
    return 2;
  }
  *(void **)&allocation_calls = dlsym(RTLD_DEFAULT, "ospnn_test_allocation_calls");
  if (!strcmp(argv[2], "replay")) return mode_replay(argv[3], 0, 0, NULL);
  if (!strcmp(argv[2], "null_tau")) return mode_replay(argv[3], 1, 0, NULL);
  if (!strcmp(argv[2], "reset_at")) return mode_replay(argv[3], 0, argc - 4, argv + 4);
  if (!strcmp(argv[2], "interleaved")) return mode_interleaved();
  if (!strcmp(argv[2], "nan")) return mode_nan();
  if (!strcmp(argv[2], "statuses")) return mode_statuses();
  if (!strcmp(argv[2], "singular") && argc == 6) return mode_singular(strtod(argv[4], NULL), atol(argv[5]));
  fprintf(stderr, "unknown mode %s\n", argv[2]);
  return 2;
}
