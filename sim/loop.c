/* The closed loop, entirely in C: controller sampled at a fixed rate with zero-order hold,
 * plant integrated by `substeps` RK4 steps per period, controller state (integral, NN weights)
 * advanced at the control rate, logging every `decimation` periods, divergence detection.
 *
 * Sensing (section 4.2): each sample the true joint positions get optional white noise, are
 * quantised to the encoder resolution, and go with the applied torque to the velocity
 * estimator; the controller sees only the estimator's output. The torque it computes is
 * applied `delay` periods later (computation delay), then saturated.
 *
 * It drives the CasADi-generated Functions of ospnn_generated.c, each with its parameter
 * vector (gains, trajectory, design numbers, dynamic parameters; laid out by Python) last:
 *   est(q_meas, dq_true, tau, s_est, p_est) -> (q_hat, dq_hat, s_est_next)
 *   ctrl(q, dq, t, s, p_ctrl) -> (tau, s_next, diag)
 *   plant_step(q, dq, tau, p_plant) -> (q_next, dq_next)
 *   observe(q, t, p_observe) -> (x, xd, e)
 * Log row: t, q, dq, dq_hat, x, xd, e, tau (applied), diag, at the offsets of ospnn_loop.h;
 * when s_log is not NULL the controller state at the same instants goes there.
 *
 * ospnn_params, ospnn_result, the OSPNN_* statuses and the log layout come from ospnn_loop.h,
 * which ospnn.sim.interface generates from the definition Python also builds its ctypes
 * structures from; ospnn_interface*() report what this file was compiled with, for Python to
 * compare at load time.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "ospnn_generated.h"
#include "ospnn_loop.h"

/* What this library was compiled with, for the load-time check of ospnn.sim.interface. */
int ospnn_interface(int64_t *params_size, int64_t *result_size, int64_t *layout_hash) {
  *params_size = (int64_t)sizeof(ospnn_params);
  *result_size = (int64_t)sizeof(ospnn_result);
  *layout_hash = OSPNN_LAYOUT_HASH;
  return 0;
}

/* Field offsets; *n_params and *n_result: capacity in, field count out (at most capacity written). */
void ospnn_interface_fields(int64_t *params, int64_t *n_params, int64_t *result, int64_t *n_result) {
  static const size_t p[] = OSPNN_PARAMS_OFFSETS, r[] = OSPNN_RESULT_OFFSETS;
  for (int i = 0; i < OSPNN_PARAMS_FIELDS && i < *n_params; ++i) params[i] = (int64_t)p[i];
  for (int i = 0; i < OSPNN_RESULT_FIELDS && i < *n_result; ++i) result[i] = (int64_t)r[i];
  *n_params = OSPNN_PARAMS_FIELDS;
  *n_result = OSPNN_RESULT_FIELDS;
}

/* Offsets of the log columns, then the row width (at most `capacity` numbers); returns the column count. */
int ospnn_log_offsets(int n, int nd, int64_t *out, int capacity) {
  const long offsets[] = OSPNN_LOG_OFFSETS(n, nd);
  for (int i = 0; i < OSPNN_LOG_COLUMNS + 1 && i < capacity; ++i) out[i] = offsets[i];
  return OSPNN_LOG_COLUMNS;
}

typedef struct {
  casadi_int n_arg, n_res, n_iw, n_w;
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
} workspace;

typedef int (*work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

static int ws_init(workspace *ws, work_fn work) {
  work(&ws->n_arg, &ws->n_res, &ws->n_iw, &ws->n_w);
  ws->arg = calloc(ws->n_arg + 1, sizeof(*ws->arg));
  ws->res = calloc(ws->n_res + 1, sizeof(*ws->res));
  ws->iw = calloc(ws->n_iw + 1, sizeof(*ws->iw));
  ws->w = calloc(ws->n_w + 1, sizeof(*ws->w));
  return ws->arg && ws->res && ws->iw && ws->w;
}

static void ws_free(workspace *ws) {
  free(ws->arg);
  free(ws->res);
  free(ws->iw);
  free(ws->w);
}

/* Round to the nearest multiple of the resolution (halves away from zero). */
void ospnn_quantise(const double *q, const double *res, int n, double *out) {
  for (int i = 0; i < n; ++i) out[i] = res[i] > 0 ? res[i] * round(q[i] / res[i]) : q[i];
}

/* splitmix64 and Box-Muller: reproducible Gaussian noise from a seed. */
static uint64_t splitmix64(uint64_t *state) {
  uint64_t z = (*state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

static double uniform01(uint64_t *state) { return ((splitmix64(state) >> 11) + 0.5) * (1.0 / 9007199254740992.0); }

void ospnn_gaussian(uint64_t seed, long count, double *out) {
  uint64_t state = seed;
  for (long i = 0; i < count; ++i) {
    double u1 = uniform01(&state), u2 = uniform01(&state);
    out[i] = sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
  }
}

int ospnn_simulate(const ospnn_params *p, const double *q0, const double *dq0, const double *s0,
                   const double *se0, double *log_rows, long max_rows, double *s_final, double *s_log,
                   ospnn_result *out) {
  const int n = p->n, nd = p->nd, width = OSPNN_LOG_WIDTH(n, nd), nbuf = p->delay + 1;
  uint64_t rng = p->noise_seed;
  double *q = malloc(sizeof(double) * n), *dq = malloc(sizeof(double) * n);
  double *q2 = malloc(sizeof(double) * n), *dq2 = malloc(sizeof(double) * n);
  double *qm = malloc(sizeof(double) * n), *qh = malloc(sizeof(double) * n);
  double *dqh = malloc(sizeof(double) * n), *tau = malloc(sizeof(double) * n);
  double *tau_cmd = malloc(sizeof(double) * n), *diag = malloc(sizeof(double) * (nd + 1));
  double *line = calloc((size_t)n * nbuf, sizeof(double)); /* delay line of commanded torques */
  double *s = malloc(sizeof(double) * p->ns), *s2 = malloc(sizeof(double) * p->ns);
  double *se = malloc(sizeof(double) * (p->nse + 1)), *se2 = malloc(sizeof(double) * (p->nse + 1));
  workspace wc, wp, wo, we;
  int ok = q && dq && q2 && dq2 && qm && qh && dqh && tau && tau_cmd && diag && line && s && s2 && se && se2;
  ok = ok && ws_init(&wc, ctrl_work) && ws_init(&wp, plant_step_work) && ws_init(&wo, observe_work) &&
       ws_init(&we, est_work);
  out->status = OSPNN_OK;
  out->joint = -1;
  out->value = 0;
  out->rows = 0;
  out->steps_done = 0;
  out->t_stop = 0;
  if (!ok) {
    out->status = OSPNN_NOMEM;
    return out->status;
  }
  memcpy(q, q0, sizeof(double) * n);
  memcpy(dq, dq0, sizeof(double) * n);
  memcpy(s, s0, sizeof(double) * p->ns);
  memcpy(se, se0, sizeof(double) * p->nse);
  memset(tau, 0, sizeof(double) * n);

  for (long k = 0; k <= p->n_steps; ++k) {
    double t = k * p->dt;
    /* sensing: noise, quantisation, velocity estimation from what the encoders give */
    for (int i = 0; i < n; ++i) {
      qm[i] = q[i];
      if (p->noise_std > 0) {
        double u1 = uniform01(&rng), u2 = uniform01(&rng);
        qm[i] += p->noise_std * sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
      }
    }
    if (p->resolution) ospnn_quantise(qm, p->resolution, n, qm);
    we.arg[0] = qm;
    we.arg[1] = dq;
    we.arg[2] = tau; /* applied over the period that just ended */
    we.arg[3] = se;
    we.arg[4] = p->p_est;
    we.res[0] = qh;
    we.res[1] = dqh;
    we.res[2] = se2;
    est(we.arg, we.res, we.iw, we.w, 0);
    /* controller */
    wc.arg[0] = qh;
    wc.arg[1] = dqh;
    wc.arg[2] = &t;
    wc.arg[3] = s;
    wc.arg[4] = p->p_ctrl;
    wc.res[0] = tau_cmd;
    wc.res[1] = s2;
    wc.res[2] = diag;
    ctrl(wc.arg, wc.res, wc.iw, wc.w, 0);
    for (int i = 0; i < n && out->status == OSPNN_OK; ++i) {
      if (!isfinite(tau_cmd[i])) {
        out->status = OSPNN_NONFINITE, out->joint = i, out->value = tau_cmd[i];
      } else if (fabs(tau_cmd[i]) > p->blowup_torque) {
        out->status = OSPNN_TORQUE, out->joint = i, out->value = tau_cmd[i];
      }
    }
    /* computation delay: the line starts filled with the first command */
    if (k == 0)
      for (int b = 0; b < nbuf; ++b) memcpy(line + (size_t)b * n, tau_cmd, sizeof(double) * n);
    memcpy(line + (size_t)(k % nbuf) * n, tau_cmd, sizeof(double) * n);
    memcpy(tau, line + (size_t)((k + 1) % nbuf) * n, sizeof(double) * n);
    if (p->tau_limit)
      for (int i = 0; i < n; ++i) {
        double lim = p->tau_limit[i];
        tau[i] = tau[i] > lim ? lim : (tau[i] < -lim ? -lim : tau[i]);
      }
    if (k % p->decimation == 0 && out->rows < max_rows) {
      double *row = log_rows + out->rows * width;
      wo.arg[0] = q;
      wo.arg[1] = &t;
      wo.arg[2] = p->p_observe;
      wo.res[0] = row + OSPNN_LOG_X_OFFSET(n, nd);
      wo.res[1] = row + OSPNN_LOG_XD_OFFSET(n, nd);
      wo.res[2] = row + OSPNN_LOG_E_OFFSET(n, nd);
      observe(wo.arg, wo.res, wo.iw, wo.w, 0);
      row[OSPNN_LOG_T_OFFSET(n, nd)] = t;
      memcpy(row + OSPNN_LOG_Q_OFFSET(n, nd), q, sizeof(double) * OSPNN_LOG_Q_WIDTH(n, nd));
      memcpy(row + OSPNN_LOG_DQ_OFFSET(n, nd), dq, sizeof(double) * OSPNN_LOG_DQ_WIDTH(n, nd));
      memcpy(row + OSPNN_LOG_DQ_HAT_OFFSET(n, nd), dqh, sizeof(double) * OSPNN_LOG_DQ_HAT_WIDTH(n, nd));
      memcpy(row + OSPNN_LOG_TAU_OFFSET(n, nd), tau, sizeof(double) * OSPNN_LOG_TAU_WIDTH(n, nd));
      memcpy(row + OSPNN_LOG_DIAG_OFFSET(n, nd), diag, sizeof(double) * OSPNN_LOG_DIAG_WIDTH(n, nd));
      if (s_log) memcpy(s_log + out->rows * p->ns, s, sizeof(double) * p->ns);
      out->rows++;
    }
    out->t_stop = t;
    if (out->status != OSPNN_OK || k == p->n_steps) break;
    { double *tmp = s; s = s2; s2 = tmp; }
    { double *tmp = se; se = se2; se2 = tmp; }
    /* plant: zero-order hold over one control period */
    for (int j = 0; j < p->substeps; ++j) {
      wp.arg[0] = q;
      wp.arg[1] = dq;
      wp.arg[2] = tau;
      wp.arg[3] = p->p_plant;
      wp.res[0] = q2;
      wp.res[1] = dq2;
      plant_step(wp.arg, wp.res, wp.iw, wp.w, 0);
      { double *tmp = q; q = q2; q2 = tmp; }
      { double *tmp = dq; dq = dq2; dq2 = tmp; }
    }
    out->steps_done = k + 1;
    for (int i = 0; i < n && out->status == OSPNN_OK; ++i) {
      if (!isfinite(q[i]) || !isfinite(dq[i])) {
        out->status = OSPNN_NONFINITE, out->joint = i, out->value = isfinite(q[i]) ? dq[i] : q[i];
      } else if (p->check_limits &&
                 (q[i] < p->q_lo[i] - p->limit_margin || q[i] > p->q_hi[i] + p->limit_margin)) {
        out->status = OSPNN_JOINT_LIMIT, out->joint = i, out->value = q[i];
      }
    }
    if (out->status != OSPNN_OK) {
      out->t_stop = (k + 1) * p->dt;
      break;
    }
  }
  memcpy(s_final, s, sizeof(double) * p->ns);
  ws_free(&wc);
  ws_free(&wp);
  ws_free(&wo);
  ws_free(&we);
  free(q), free(dq), free(q2), free(dq2), free(qm), free(qh), free(dqh), free(tau), free(tau_cmd);
  free(diag), free(line), free(s), free(s2), free(se), free(se2);
  return out->status;
}
