/* The closed loop, entirely in C: controller sampled at a fixed rate with zero-order hold,
 * plant integrated by `substeps` RK4 steps per period, NN weights (controller state) advanced
 * at the control rate, logging every `decimation` periods, divergence detection.
 *
 * It drives the CasADi-generated Functions of ospnn_generated.c:
 *   ctrl(q, dq, t, s) -> (tau, s_next, diag)
 *   plant_step(q, dq, tau) -> (q_next, dq_next)
 *   observe(q, t) -> (x, xd, e)
 * Log row: t, q, dq, x, xd, e, tau, diag (1 + 2n + 3 + 3 + 6 + n + nd numbers); when s_log is
 * not NULL the controller state s at the same instants goes there (ns numbers a row).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ospnn_generated.h"

enum { OSPNN_OK = 0, OSPNN_NONFINITE = 1, OSPNN_JOINT_LIMIT = 2, OSPNN_TORQUE = 3, OSPNN_NOMEM = 4 };

typedef struct {
  long n_steps;
  int substeps;
  int decimation;
  int n;  /* joints */
  int ns; /* controller state size */
  int nd; /* diagnostics size */
  double dt;
  const double *q_lo, *q_hi;
  double limit_margin;
  int check_limits;
  const double *tau_limit; /* NULL: no saturation */
  double blowup_torque;
} ospnn_params;

typedef struct {
  long steps_done;
  long rows;
  int status;
  int joint;    /* offending joint for status 1-3, -1 otherwise */
  double value; /* offending value */
  double t_stop;
} ospnn_result;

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

int ospnn_simulate(const ospnn_params *p, const double *q0, const double *dq0, const double *s0,
                   double *log, long max_rows, double *s_final, double *s_log, ospnn_result *out) {
  const int n = p->n;
  const int width = 1 + 2 * n + 12 + n + p->nd;
  double *q = malloc(sizeof(double) * n), *dq = malloc(sizeof(double) * n);
  double *q2 = malloc(sizeof(double) * n), *dq2 = malloc(sizeof(double) * n);
  double *tau = malloc(sizeof(double) * n), *diag = malloc(sizeof(double) * (p->nd + 1));
  double *s = malloc(sizeof(double) * p->ns), *s2 = malloc(sizeof(double) * p->ns);
  double obs[12];
  workspace wc, wp, wo;
  int ok = q && dq && q2 && dq2 && tau && diag && s && s2;
  ok = ok && ws_init(&wc, ctrl_work) && ws_init(&wp, plant_step_work) && ws_init(&wo, observe_work);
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

  for (long k = 0; k <= p->n_steps; ++k) {
    double t = k * p->dt;
    /* controller: sample the state, command tau, advance its own state */
    wc.arg[0] = q;
    wc.arg[1] = dq;
    wc.arg[2] = &t;
    wc.arg[3] = s;
    wc.res[0] = tau;
    wc.res[1] = s2;
    wc.res[2] = diag;
    ctrl(wc.arg, wc.res, wc.iw, wc.w, 0);
    for (int i = 0; i < n; ++i) {
      if (!isfinite(tau[i])) {
        out->status = OSPNN_NONFINITE, out->joint = i, out->value = tau[i];
      } else if (fabs(tau[i]) > p->blowup_torque) {
        out->status = OSPNN_TORQUE, out->joint = i, out->value = tau[i];
      }
      if (p->tau_limit) {
        double lim = p->tau_limit[i];
        tau[i] = tau[i] > lim ? lim : (tau[i] < -lim ? -lim : tau[i]);
      }
    }
    if (k % p->decimation == 0 && out->rows < max_rows) {
      double *row = log + out->rows * width;
      wo.arg[0] = q;
      wo.arg[1] = &t;
      wo.res[0] = obs;
      wo.res[1] = obs + 3;
      wo.res[2] = obs + 6;
      observe(wo.arg, wo.res, wo.iw, wo.w, 0);
      row[0] = t;
      memcpy(row + 1, q, sizeof(double) * n);
      memcpy(row + 1 + n, dq, sizeof(double) * n);
      memcpy(row + 1 + 2 * n, obs, sizeof(double) * 12);
      memcpy(row + 13 + 2 * n, tau, sizeof(double) * n);
      memcpy(row + 13 + 3 * n, diag, sizeof(double) * p->nd);
      if (s_log) memcpy(s_log + out->rows * p->ns, s, sizeof(double) * p->ns);
      out->rows++;
    }
    out->t_stop = t;
    if (out->status != OSPNN_OK || k == p->n_steps) break;
    { double *tmp = s; s = s2; s2 = tmp; }
    /* plant: zero-order hold over one control period */
    for (int j = 0; j < p->substeps; ++j) {
      wp.arg[0] = q;
      wp.arg[1] = dq;
      wp.arg[2] = tau;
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
  free(q), free(dq), free(q2), free(dq2), free(tau), free(diag), free(s), free(s2);
  return out->status;
}
