/* The evaluation's control-step loop in C (rem2d_mj/_c_loop.py builds and loads it).

   The same operations as the Python loop, in the same order, on the same doubles, so the results
   are the same bit for bit (checked when the library is loaded, and by tests/test_c_loop.py):
   per control step the motors' command (rem2d_mj.servo.Servo.driver), the physics steps with the
   impact rule (rem2d_mj.impacts.Stepper) and the episode's rules (rem2d_mj.episode.Episode.end_step).
   Every constant comes from Python (rem2d_loop_setup); nothing of the world is decided here.

   A MuJoCo error inside a step ends the episode as the Python loop's mujoco.FatalError does: the
   thread's log handler is replaced for the call, as MuJoCo's Python bindings do, and an error
   jumps back here; other messages go on to the handler that was active before. */

#include <math.h>
#include <setjmp.h>
#include <stddef.h>

#include <mujoco/mujoco.h>

/* in libmujoco, used by MuJoCo's own Python bindings the same way, not in its public headers */
extern mjfLogHandler _mjPRIVATE_setTlsLogHandler(mjfLogHandler handler);
extern mjfLogHandler _mjPRIVATE_getGlobalLogHandler(void);

enum { FLAG_NONE = 0, FLAG_BAD_STATE = 1, FLAG_EXPLODED = 2, FLAG_FATAL_ERROR = 3 };

typedef struct {
  int nu;               /* motors */
  int nstep;            /* physics steps per control step */
  int substeps;         /* the impact rule's sub-steps (1: no rule, plain mj_step) */
  int flight;           /* the flight rule's sub-steps (1: none), rem2d_mj.impacts.flight_rule */
  int skip;             /* whether a step may reuse the position stage computed after the last */
  int euler;            /* the integrator: 1 Euler, 0 implicit / implicitfast */
  int state_sig;        /* the state saved before each step */
  int x_adr;            /* qpos address of the root's x slide */
  int max_steps;
  int check_every;      /* control steps between checks of warnings and speeds */
  int nwarnings;
  const int* warnings;  /* the mjtWarning indices that flag a bad state */
  const int* hinge_qpos;
  const int* clock_dof;
  double* state;        /* mj_stateSize(m, state_sig) doubles */
  double gain;          /* commanded speed per radian of target error */
  double depth;         /* the impact rule's depth (m) */
  double skin;          /* the contacts' skin (m; 0: none), rem2d_mj.impacts.contact_skin */
  double x0;            /* the root's x where its slide is 0 */
  double wall_speed, bonus_x, max_speed, max_root_jump;
  int momentum;         /* the momentum rule (rem2d_mj.impacts.momentum_rule): 1 on, 0 off */
  int root_body;        /* the momentum rule's creature (rem2d_mj.impacts.MomentumRoot): its root body, */
  int root_hinge;       /* the root's hinge joint, */
  int nbodies;          /* and the bodies of the root's subtree */
  const int* root_dofs; /* qvel addresses of the root's slide x, slide z and hinge */
  const int* bodies;
} rem2d_loop_setup;

typedef struct {
  int step;             /* control steps ended (the flagged one included) */
  int flag;             /* FLAG_* */
  int caught, over, truncated;
  int impacts;          /* physics steps taken again (the impact rule) */
  int flights;          /* physics steps taken in sub-steps in flight (the flight rule) */
  double x, wall_x;
  double last_time;     /* data time where the position stage was last computed (NaN: none) */
} rem2d_loop_state;

static _Thread_local jmp_buf error_jump;
static _Thread_local mjfLogHandler forward_handler;

static void log_handler(const mjLogMessage* msg) {
  if (msg->level != mjLOG_ERROR) {
    if (forward_handler) forward_handler(msg);
    return;
  }
  longjmp(error_jump, 1);
}

/* the thread's handlers as they were before guard_install, for guard_restore */
typedef struct {
  mjfLogHandler previous, previous_forward;
} guard_saved;

/* MuJoCo errors jump to error_jump from now on; other messages go on to the handler that was active */
static guard_saved guard_install(void) {
  guard_saved saved = {_mjPRIVATE_setTlsLogHandler(log_handler), forward_handler};
  forward_handler = saved.previous ? saved.previous : _mjPRIVATE_getGlobalLogHandler();
  return saved;
}

static void guard_restore(guard_saved saved) {
  forward_handler = saved.previous_forward;
  _mjPRIVATE_setTlsLogHandler(saved.previous);
}

/* fn(arg) with MuJoCo's errors caught as the Python bindings catch them: 0 when it returned, 1
   when a MuJoCo error stopped it (for the library's other entry points, _reparametrise.c) */
int rem2d_guarded_call(void (*fn)(void*), void* arg) {
  guard_saved saved = guard_install();
  volatile int failed = 0;
  if (setjmp(error_jump) == 0) {
    fn(arg);
  } else {
    failed = 1;
  }
  guard_restore(saved);
  return failed;
}

static int too_deep(const mjData* d, double depth) {
  /* MuJoCo orders the rows equality, friction, limit, contact: the contacts' are last */
  for (int i = d->ne + d->nf + d->nl; i < d->nefc; i++) {
    if (d->efc_pos[i] < d->efc_margin[i] - depth) return 1;
  }
  return 0;
}

/* -- with a contact skin or the flight rule (stepped: mj_step's parts; a skin of 0 changes no row):
   rem2d_mj.impacts.Stepper's _position, _step_with_skin, _in_flight_at_a_limit, _call_with_skin */

/* whether a step is mj_step's parts (rem2d_mj.impacts.Stepper's _stepped) */
static int stepped(const rem2d_loop_setup* s) { return s->skin > 0.0 || s->flight > 1 || s->momentum; }

/* rem2d_mj.impacts.apply_skin: a contact row's margin, its contact's less the skin, or its distance */
static void apply_skin(mjData* d, const rem2d_loop_setup* s) {
  for (int i = d->ne + d->nf + d->nl; i < d->nefc; i++) {
    double lowered = d->contact[d->efc_id[i]].includemargin - s->skin;
    d->efc_margin[i] = (isnan(lowered) || lowered >= d->efc_pos[i]) ? lowered : d->efc_pos[i];  /* np.maximum */
  }
}

static void skin_position(const mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  mj_fwdPosition(m, d);
  apply_skin(d, s);
  e->last_time = d->time;
}

static void skin_step(mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  double start = d->time;
  mj_checkPos(m, d);
  mj_checkVel(m, d);
  /* (the Python stepper also applies the skin again to a stage it computed, which a hook may have
     recomputed; no code runs between the steps here, and applying it again changes nothing) */
  if (d->time != start || d->time != e->last_time) skin_position(m, d, s, e);
  mj_forwardSkip(m, d, mjSTAGE_POS, 0);
  mj_checkAcc(m, d);
  if (s->euler) {
    mj_Euler(m, d);
  } else {
    mj_implicit(m, d);
  }
}

/* the physics step taken again from its start (the saved state) as n sub-steps, the position
   stage recomputed at the sub-step's timestep (rem2d_mj.impacts.Stepper._again_in_substeps) */
static void again_in_substeps(mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e, int n) {
  mj_setState(m, d, s->state, s->state_sig);
  e->last_time = NAN;
  double h = m->opt.timestep;
  m->opt.timestep = h / n;
  for (int k = 0; k < n; k++) {  /* an error restores h in the caller */
    if (stepped(s)) {
      skin_step(m, d, s, e);
    } else {
      mj_step(m, d);
    }
  }
  m->opt.timestep = h;
}

/* one physics step with the impact rule (rem2d_mj.impacts.Stepper, one of its nstep) */
static void rule_step(mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  mj_getState(m, d, s->state, s->state_sig);
  if (s->skip && d->time == e->last_time) {
    mj_checkPos(m, d);
    mj_checkVel(m, d);
    if (d->time == e->last_time) {
      mj_forwardSkip(m, d, mjSTAGE_POS, 0);
    } else {
      mj_forward(m, d);
    }
    mj_checkAcc(m, d);
    if (s->euler) {
      mj_Euler(m, d);
    } else {
      mj_implicit(m, d);
    }
  } else {
    mj_step(m, d);
  }
  mj_fwdPosition(m, d);
  if (d->ncon && too_deep(d, s->depth)) {
    e->impacts++;
    again_in_substeps(m, d, s, e, s->substeps);
    mj_fwdPosition(m, d);
  }
  e->last_time = d->time;
}

/* whether the position stage at the current state (computed here unless it is of this state) has
   no contact and a joint-limit row */
static int in_flight_at_a_limit(const mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  if (d->time != e->last_time) skin_position(m, d, s, e);
  return d->ncon == 0 && d->nl > 0;
}

/* after a step from the saved state: the position stage at the new state, and whether the impact
   rule took the step again (rem2d_mj.impacts.Stepper._taken_again_by_the_impact_rule) */
static int taken_again_by_the_impact_rule(mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  skin_position(m, d, s, e);
  if (s->substeps > 1 && d->ncon && too_deep(d, s->depth)) {
    e->impacts++;
    again_in_substeps(m, d, s, e, s->substeps);
    skin_position(m, d, s, e);
    return 1;
  }
  return 0;
}

/* -- the momentum rule: rem2d_mj.impacts.creature_momentum, restore_momentum and Stepper._flight_step */

/* (vx, vz, L) of the root's subtree from the position and velocity stages as they stand */
static void creature_momentum(const mjModel* m, mjData* d, int root, double out[3]) {
  mj_subtreeVel(m, d);
  out[0] = d->subtree_linvel[3 * root];
  out[1] = d->subtree_linvel[3 * root + 2];
  out[2] = d->subtree_angmom[3 * root + 1];
}

/* the root's velocities changed so that the creature has target's momentum at the current position */
static void restore_momentum(const mjModel* m, mjData* d, const rem2d_loop_setup* s, const double target[3]) {
  int root = s->root_body;
  mj_comVel(m, d);
  double now[3];
  creature_momentum(m, d, root, now);
  double cx = d->subtree_com[3 * root], cz = d->subtree_com[3 * root + 2];
  double inertia = 0.0;
  for (int k = 0; k < s->nbodies; k++) {
    int b = s->bodies[k];
    double dx = d->xipos[3 * b] - cx, dz = d->xipos[3 * b + 2] - cz;
    const double* r = d->ximat + 9 * b;
    const double* principal = m->body_inertia + 3 * b;
    inertia += m->body_mass[b] * (dx * dx + dz * dz) +
               (r[3] * r[3] * principal[0] + r[4] * r[4] * principal[1] + r[5] * r[5] * principal[2]);
  }
  double w = -(target[2] - now[2]) / inertia;
  double rx = cx - d->xanchor[3 * s->root_hinge], rz = cz - d->xanchor[3 * s->root_hinge + 2];
  d->qvel[s->root_dofs[0]] += target[0] - now[0] + w * rz;
  d->qvel[s->root_dofs[1]] += target[1] - now[1] - w * rx;
  d->qvel[s->root_dofs[2]] += w;
}

/* a step in flight against a limit under the momentum rule: whole, checked by the impact rule,
   and unless that takes it again the creature's momentum restored */
static void momentum_step(mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  mj_getState(m, d, s->state, s->state_sig);
  double h = m->opt.timestep;
  skin_step(m, d, s, e);
  double start[3];
  creature_momentum(m, d, s->root_body, start);  /* the stages of the step's start */
  if (taken_again_by_the_impact_rule(m, d, s, e)) return;  /* it landed within the step */
  double target[3] = {start[0] + m->opt.gravity[0] * h, start[1] + m->opt.gravity[2] * h, start[2]};
  restore_momentum(m, d, s, target);
}

static void skin_rule_step(mjModel* m, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  if ((s->flight > 1 || s->momentum) && in_flight_at_a_limit(m, d, s, e)) {
    e->flights++;
    if (s->momentum) {
      momentum_step(m, d, s, e);
    } else {  /* the flight rule's sub-steps, not checked by the impact rule */
      mj_getState(m, d, s->state, s->state_sig);
      again_in_substeps(m, d, s, e, s->flight);
    }
    return;
  }
  if (s->substeps <= 1) {
    skin_step(m, d, s, e);
    return;
  }
  mj_getState(m, d, s->state, s->state_sig);
  skin_step(m, d, s, e);
  taken_again_by_the_impact_rule(m, d, s, e);
}

static int has_reset_warning(const mjData* d, const rem2d_loop_setup* s) {
  for (int i = 0; i < s->nwarnings; i++) {
    if (d->warning[s->warnings[i]].number) return 1;
  }
  return 0;
}

/* rem2d_mj.episode.Episode.end_step; returns whether the episode ended */
static int end_step(const mjModel* m, const mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e) {
  int step = ++e->step;
  double x = s->x0 + d->qpos[s->x_adr];
  if (step % s->check_every == 0) {
    if (has_reset_warning(d, s)) {
      e->flag = FLAG_BAD_STATE;
      e->over = 1;
      return 1;
    }
    /* numpy's max of |qvel| is NaN when any speed is NaN, and NaN > max_speed is false */
    double fastest = 0.0;
    for (int i = 0; i < m->nv; i++) {
      double v = fabs(d->qvel[i]);
      if (isnan(v)) {
        fastest = v;
        break;
      }
      if (v > fastest) fastest = v;
    }
    if (fastest > s->max_speed) {
      e->flag = FLAG_EXPLODED;
      e->over = 1;
      return 1;
    }
  }
  if (fabs(x - e->x) > s->max_root_jump) {
    e->flag = FLAG_EXPLODED;
    e->over = 1;
    return 1;
  }
  e->x = x;
  double wall = e->wall_x = e->wall_x + s->wall_speed;  /* a running sum, as the original's */
  if (wall > x || x < 0.0) {
    e->caught = e->over = 1;
  } else if (x > s->bonus_x) {
    e->over = 1;
  } else if (step >= s->max_steps) {
    e->truncated = 1;
  }
  return e->over || e->truncated;
}

/* Control steps e->step + 1 ... on the targets of a chunk of n control steps (row k: step
   e->step + 1 + k; n * nu doubles), until the chunk or the episode ends. xs[step - 1] is the
   root's x after each step that counts. Returns 0 when the episode goes on (next chunk), 1 when
   it ended (e says how, Episode.finish's last check of the warnings included). */
int rem2d_loop_run(const mjModel* m_, mjData* d, const rem2d_loop_setup* s, rem2d_loop_state* e,
                   const double* targets, int n, double* xs) {
  mjModel* m = (mjModel*)m_;  /* the impact rule's sub-steps change opt.timestep and restore it */
  double h = m->opt.timestep;
  /* MuJoCo's profiling clock off for the call (rem2d_mj._libmujoco.timers_off): data.timer is
     not needed here, and reading the clock costs ~2 us a physics step */
  mjfTime clock = mjcb_time;
  mjcb_time = 0;
  guard_saved saved = guard_install();
  /* what setjmp returns to must not live in registers it changed: volatile */
  volatile int k = 0;
  volatile int ended = 0;
  if (setjmp(error_jump) == 0) {
    for (; k < n; k++) {
      const double* row = targets + (size_t)k * s->nu;
      for (int j = 0; j < s->nu; j++) {
        d->userdata[j] = row[j];
        double error = row[j] - d->qpos[s->hinge_qpos[j]];
        d->qvel[s->clock_dof[j]] = s->gain * error;
      }
      if (stepped(s)) {
        for (int i = 0; i < s->nstep; i++) skin_rule_step(m, d, s, e);
      } else if (s->substeps <= 1) {
        for (int i = 0; i < s->nstep; i++) mj_step(m, d);
      } else {
        for (int i = 0; i < s->nstep; i++) rule_step(m, d, s, e);
      }
      if (end_step(m, d, s, e)) {
        if (!e->flag) {
          xs[e->step - 1] = e->x;
          /* rem2d_mj.episode.Episode.finish: the warnings raised since the last check */
          if (has_reset_warning(d, s)) {
            e->flag = FLAG_BAD_STATE;
            e->over = 1;
          }
        }
        ended = 1;
        break;
      }
      xs[e->step - 1] = e->x;
    }
  } else {  /* a MuJoCo error in a step: rem2d_mj.episode.Episode.fail */
    m->opt.timestep = h;
    e->step++;
    e->flag = FLAG_FATAL_ERROR;
    e->over = 1;
    ended = 1;
  }
  guard_restore(saved);
  mjcb_time = clock;
  return ended;
}

/* The open-loop sine targets of control steps start ... start + n - 1 (row k: step start + k, n * nu
   doubles): rem2d_mj.controller.sine_targets_of element by element, in its order of operations
   (t = step dt; y = t w; y += phi; y = sin(y); y *= A; y += D), with the C library's sin. params:
   nu rows of (amplitude, phase, frequency, offset). rem2d_mj/_c_loop.py uses it only where its
   results equal numpy's, byte for byte (numpy's sin for doubles may be its own). */
void rem2d_sine_targets(const double* params, int nu, int start, int n, double dt, double* out) {
  for (int k = 0; k < n; k++) {
    double t = (double)(start + k) * dt;
    double* row = out + (size_t)k * nu;
    for (int j = 0; j < nu; j++) {
      const double* p = params + 4 * (size_t)j;
      double y = t * p[2];
      y += p[1];
      y = sin(y);
      y *= p[0];
      y += p[3];
      row[j] = y;
    }
  }
}
