/* A creature's values written into a compiled model of its structure, in C (rem2d_mj/_c_loop.py
   builds it into one library with the episode loop; rem2d_mj/_model_cache.py is the Python path).

   The same operations as ModelCache._reparametrise after the MjData is reset, in the same order,
   on the same doubles, so the model is the same bit for bit (the cache's own self-check compares
   the first structures' bytes with the compiler's, and tests/test_model_cache.py covers both
   paths): the creature's values written as the compiler stores them (body quaternions normalised
   as its mjuu_normvec), mj_setConst, the model statistics as _model_cache._set_statistics computes
   them (the compiler's formulas, its sums in its order), and mj_resetData. A MuJoCo error inside
   (caught by the episode loop's rem2d_guarded_call, other messages passed on as there) returns 1
   with the model's values written; the caller then takes the Python path, which raises it
   through the bindings. */

#include <math.h>
#include <stddef.h>

#include <mujoco/mujoco.h>

/* _episode_loop.c: fn(arg) with MuJoCo's errors caught; 1 when one stopped it */
int rem2d_guarded_call(void (*fn)(void*), void* arg);

#define NORM_EPS 1e-14      /* mjEPS of MuJoCo's compiler (_model_cache._EPS) */
#define MIN_BODY_SIZE 1e-5  /* the compiler's floor on a body's size (_model_cache._MIN_BODY_SIZE) */

typedef struct {
  int n;                        /* expressed modules: bodies, geoms; n - 1 hinges */
  const long long* bodies;      /* body id per module */
  const long long* hinges;      /* joint id per module but the root */
  const long long* geoms;       /* geom id per module */
  int ncand;                    /* candidates of the bodies' sizes (_Entry.reach_*) */
  const long long* cand_body;   /* reach_body */
  const long long* cand_point;  /* reach_point: into the joint anchors, then the geom centres */
  const long long* cand_geom;   /* the geom whose bounding radius is added, or -1 */
  int nseg;                     /* bodies with candidates */
  const long long* seg_start;   /* reach_start */
  const long long* seg_body;    /* reach_of */
} rem2d_structure;

/* the creature's values (rem2d_mj.mjcf.CreatureParameters.table), one row of VALUES doubles per module:
   body pos (3), body quat as built (4, normalised here), joint pos (3; the root's row is not
   written), mass (1), inertia (3), geom size (3); and its material ids, one int per module */
enum { POS = 0, QUAT = 3, JOINT = 7, MASS = 10, INERTIA = 11, SIZE = 14, VALUES = 17 };

/* Python's max(a, b) on two floats: the first unless the second is strictly larger */
static double py_max(double a, double b) { return b > a ? b : a; }

static void write_values(mjModel* m, const rem2d_structure* s, const double* values, const int* matid) {
  for (int k = 0; k < s->n; k++) {
    long long b = s->bodies[k], g = s->geoms[k];
    const double* row = values + (size_t)VALUES * k;
    const double* q = row + QUAT;
    double norm = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    int rescale = norm >= NORM_EPS && fabs(sqrt(norm) - 1.0) > NORM_EPS;
    double root = rescale ? sqrt(norm) : 1.0;
    for (int i = 0; i < 3; i++) {
      m->body_pos[3 * b + i] = row[POS + i];
      m->body_inertia[3 * b + i] = row[INERTIA + i];
      m->geom_size[3 * g + i] = row[SIZE + i];
    }
    for (int i = 0; i < 4; i++) m->body_quat[4 * b + i] = rescale ? q[i] / root : q[i];
    m->body_mass[b] = row[MASS];
    m->geom_matid[g] = matid[k];
    if (k > 0) {
      long long j = s->hinges[k - 1];
      for (int i = 0; i < 3; i++) m->jnt_pos[3 * j + i] = row[JOINT + i];
    }
  }
}

/* _model_cache._set_statistics, operation for operation */
static void set_statistics(mjModel* m, const mjData* d, const rem2d_structure* s) {
  double low[3], high[3];
  for (int i = 0; i < 3; i++) {
    low[i] = INFINITY;
    high[i] = -INFINITY;
  }
  /* the bounding box of bodies, inertial frames, joint anchors, sites and geom spheres */
  const double* sets[4] = {d->xpos + 3, d->xipos + 3, d->xanchor, d->site_xpos};
  int counts[4] = {m->nbody - 1, m->nbody - 1, m->njnt, m->nsite};
  for (int k = 0; k < 4; k++) {
    for (int p = 0; p < counts[k]; p++) {
      for (int i = 0; i < 3; i++) {
        double x = sets[k][3 * p + i];
        if (x < low[i]) low[i] = x;
        if (x > high[i]) high[i] = x;
      }
    }
  }
  for (int g = 0; g < m->ngeom; g++) {
    for (int i = 0; i < 3; i++) {
      double lo = d->geom_xpos[3 * g + i] - m->geom_rbound[g];
      double hi = d->geom_xpos[3 * g + i] + m->geom_rbound[g];
      if (lo < low[i]) low[i] = lo;
      if (hi > high[i]) high[i] = hi;
    }
  }
  for (int i = 0; i < 3; i++) m->stat.center[i] = (low[i] + high[i]) * 0.5;
  double extent = m->stat.extent;
  if (high[0] > low[0]) {
    double span0 = high[0] - low[0], span1 = high[1] - low[1], span2 = high[2] - low[2];
    extent = py_max(1e-5, py_max(span0, py_max(span1, span2)));
  }
  int nbody = m->nbody;
  if (nbody > 1) {
    /* a body's size: the largest of its candidates' distances from its com (+ a geom's radius) */
    double meansize = 0.0;
    int seg = 0;
    for (int b = 1; b < nbody; b++) {
      double size = 0.0;
      if (seg < s->nseg && s->seg_body[seg] == b) {
        int end = seg + 1 < s->nseg ? (int)s->seg_start[seg + 1] : s->ncand;
        for (int c = (int)s->seg_start[seg]; c < end; c++) {
          const double* a = d->xipos + 3 * s->cand_body[c];
          long long point = s->cand_point[c];
          const double* p = point < m->njnt ? d->xanchor + 3 * point : d->geom_xpos + 3 * (point - m->njnt);
          double d0 = a[0] - p[0], d1 = a[1] - p[1], d2 = a[2] - p[2];
          double r = sqrt(d0 * d0 + d1 * d1 + d2 * d2);
          if (s->cand_geom[c] >= 0) r += m->geom_rbound[s->cand_geom[c]];
          if (c == (int)s->seg_start[seg] || r > size) size = r;
        }
        seg++;
      }
      meansize += (size > MIN_BODY_SIZE ? size : MIN_BODY_SIZE) / (nbody - 1);
    }
    m->stat.meansize = meansize;
    extent = py_max(extent, 2 * meansize);
    double meanmass = 0.0;
    for (int b = 1; b < nbody; b++) meanmass += m->body_mass[b];
    m->stat.meanmass = meanmass / (nbody - 1);
  }
  m->stat.extent = extent;
  if (m->nv) {
    double meaninertia = 0.0;
    for (int i = 0; i < m->nv; i++) meaninertia += d->M[m->M_rowadr[i] + m->M_rownnz[i] - 1];
    m->stat.meaninertia = meaninertia / m->nv;
  }
}

typedef struct {
  mjModel* m;
  mjData* d;
  const rem2d_structure* s;
} derive_args;

static void derive(void* arg) {
  derive_args* a = arg;
  mj_setConst(a->m, a->d);
  set_statistics(a->m, a->d, a->s);
  mj_resetData(a->m, a->d);
}

/* Write the values, derive the constants and statistics, reset d. 0: done; 1: a MuJoCo error */
int rem2d_reparametrise(mjModel* m, mjData* d, const rem2d_structure* s, const double* values,
                        const int* matid) {
  write_values(m, s, values, matid);
  derive_args args = {m, d, s};
  return rem2d_guarded_call(derive, &args);
}
