/* Whole runs of huygens_ros.wall.Wall in C, bit-identical to the Python reference, and
 * the sub-wall's steps (huygens_ros.sim.subwall, below).
 *
 * Every function below mirrors one in pendulum.py / wall.py (subwall.py / lockstep.py)
 * operation for operation, in the same order, because the goal is equality of every bit,
 * not closeness.  Build flags forbid FMA contraction and fast-math.  Loaded with ctypes
 * (fast.py, subwall_c.py): plain C.
 *
 * What Python does differently from a naive C port, and we therefore copy:
 *  - math.hypot is CPython's own vector_norm, not libm hypot (py_hypot below);
 *  - math.atan2 special-cases zeros before calling libm (py_atan2);
 *  - min/max return the first argument on ties;
 *  - int * float converts the int to double first.
 * sin and cos are called through volatile pointers so that GCC cannot fuse a sin/cos
 * pair into one sincos() call, whose last bit is not promised to match.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define HK_ABI 5

enum { HK_OK = 0, HK_FULL_IMPACTS = 1, HK_FULL_PHASE = 2, HK_NOISE = 3,
       HK_SIM_ERROR = -1, HK_NOMEM = -2, HK_TOO_LONG = -3 };

static const double PI = 3.141592653589793;
static const double HALF_PI = 0.5 * 3.141592653589793;
static const double TWO_PI = 2.0 * 3.141592653589793;
static const double THREE_HALF_PI = 1.5 * 3.141592653589793;
static const double NOISE_CAP = (0.5 * 3.141592653589793) * (1.0 - 1e-9);

static double (*volatile v_sin)(double) = sin;
static double (*volatile v_cos)(double) = cos;

/* -- CPython 3.11 math functions ----------------------------------------------------- */
static double py_atan2(double y, double x)
{
    if (isnan(x) || isnan(y)) return NAN;
    if (isinf(y)) {
        if (isinf(x)) {
            if (copysign(1., x) == 1.) return copysign(0.25 * PI, y);
            return copysign(0.75 * PI, y);
        }
        return copysign(0.5 * PI, y);
    }
    if (isinf(x) || y == 0.) {
        if (copysign(1., x) == 1.) return copysign(0., y);
        return copysign(PI, y);
    }
    return atan2(y, x);
}

/* CPython's vector_norm for two coordinates.  3.10 and 3.11 square with a Veltkamp
 * split (hypot_fma = 0); 3.12 on square with fma and sum in two parts (hypot_fma = 1):
 * the same value nearly always, but not always.  fast.py sets it for its interpreter. */
static int hypot_fma = 0;

void hk_set_hypot(int fma_variant) { hypot_fma = fma_variant; }

static double py_hypot(double a, double b)
{
    const double T27 = 134217729.0; /* 2**27 + 1: Veltkamp split */
    double vec[2], x, scale, oldcsum, csum = 1.0, frac1 = 0.0, frac2 = 0.0, frac3 = 0.0;
    double t, hi, lo, h, max;
    int max_e, i;

    vec[0] = fabs(a);
    vec[1] = fabs(b);
    max = 0.0;
    for (i = 0; i < 2; i++)
        if (vec[i] > max) max = vec[i];
    if (isinf(vec[0]) || isinf(vec[1])) return INFINITY;
    if (isnan(vec[0]) || isnan(vec[1])) return NAN;
    if (max == 0.0) return max;
    frexp(max, &max_e);
    if (max_e < -1023) /* subnormal: CPython rescales by DBL_MIN and recurses */
        return 2.2250738585072014e-308
               * py_hypot(vec[0] / 2.2250738585072014e-308, vec[1] / 2.2250738585072014e-308);
    scale = ldexp(1.0, -max_e);
    if (hypot_fma) { /* dl_mul = (x*x, fma(x, x, -x*x)), dl_fast_sum */
        double p, pl, s;
        for (i = 0; i < 2; i++) {
            x = vec[i] * scale;
            p = x * x;
            pl = fma(x, x, -p);
            s = csum + p;
            frac1 += pl;
            frac2 += (csum - s) + p;
            csum = s;
        }
        h = sqrt(csum - 1.0 + (frac1 + frac2));
        p = -h * h;
        pl = fma(-h, h, -p);
        s = csum + p;
        frac1 += pl;
        frac2 += (csum - s) + p;
        csum = s;
        x = csum - 1.0 + (frac1 + frac2);
        h += x / (2.0 * h);
        return h / scale;
    }
    for (i = 0; i < 2; i++) {
        x = vec[i] * scale;
        t = x * T27;
        hi = t - (t - x);
        lo = x - hi;
        x = hi * hi;
        oldcsum = csum;
        csum += x;
        frac1 += (oldcsum - csum) + x;
        x = 2.0 * hi * lo;
        oldcsum = csum;
        csum += x;
        frac2 += (oldcsum - csum) + x;
        frac3 += lo * lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2 + frac3));
    x = h;
    t = x * T27;
    hi = t - (t - x);
    lo = x - hi;
    x = -hi * hi;
    oldcsum = csum;
    csum += x;
    frac1 += (oldcsum - csum) + x;
    x = -2.0 * hi * lo;
    oldcsum = csum;
    csum += x;
    frac2 += (oldcsum - csum) + x;
    x = -lo * lo;
    oldcsum = csum;
    csum += x;
    frac3 += (oldcsum - csum) + x;
    x = csum - 1.0 + (frac1 + frac2 + frac3);
    return (h + x / (2.0 * h)) / scale;
}

/* -- Pendulum ----------------------------------------------------------------------- */
typedef struct {
    double omega, mu, h, c, loss, sigma, sigma_c;
    double t, theta, R, q_rest, noise;
    int64_t cycles;
    int resting, held, driven, starved; /* starved: 1 own stream, 2 common stream short */
    const double *draws, *cdraws;
    int64_t n_draws, draw_i, n_cdraws, cdraw_i;
} Pend;

static double draw(Pend *p)
{
    double z, m;
    if (p->draw_i >= p->n_draws) { /* fast.py re-runs with a longer stream */
        p->starved = 1;
        return 5e-324;
    }
    z = p->sigma * p->draws[p->draw_i++];
    if (z == 0.0) z = 5e-324;
    m = z < NOISE_CAP ? z : NOISE_CAP;
    return m > -NOISE_CAP ? m : -NOISE_CAP;
}

/* Pendulum._rotation: the own draw plus the common stream's draw of this cycle. */
static double rotation(Pend *p)
{
    double z, m;
    if (p->sigma_c == 0.0) return draw(p);
    if (p->cdraw_i >= p->n_cdraws) {
        p->starved = 2;
        return 5e-324;
    }
    z = p->sigma_c * p->cdraws[p->cdraw_i++];
    if (p->sigma > 0.0) {
        if (p->draw_i >= p->n_draws) {
            p->starved = 1;
            return 5e-324;
        }
        z = p->sigma * p->draws[p->draw_i++] + z;
    }
    if (z == 0.0) z = 5e-324;
    m = z < NOISE_CAP ? z : NOISE_CAP;
    return m > -NOISE_CAP ? m : -NOISE_CAP;
}

static int turnings(double theta0, double theta1)
{
    int n = 0;
    if (theta0 < HALF_PI && HALF_PI <= theta1) n = 1;
    if (theta0 < THREE_HALF_PI && THREE_HALF_PI <= theta1) n += 1;
    return n;
}

static double time_of(const Pend *p, double b)
{
    if (p->noise != 0.0 && p->theta < PI) {
        double tp = p->t + (PI - p->theta) / p->omega;
        if (b <= PI) return p->t + (b - p->theta) / p->omega;
        return tp + (b - (PI + p->noise)) / p->omega;
    }
    return p->t + (b - p->theta) / p->omega;
}

/* Pendulum._rest: the time, and (if rest_theta) where and with what radius it rests. */
static double rest_time(const Pend *p, double *rest_theta, double *rest_R)
{
    double R = p->R, theta = p->theta;
    if (theta < HALF_PI) {
        if (R <= p->loss) {
            if (rest_theta) *rest_theta = HALF_PI, *rest_R = R;
            return p->t + (HALF_PI - theta) / p->omega;
        }
        R -= p->loss;
    }
    if (theta < THREE_HALF_PI && R <= p->loss) {
        if (rest_theta) *rest_theta = THREE_HALF_PI, *rest_R = R;
        return time_of(p, THREE_HALF_PI);
    }
    if (rest_theta) *rest_theta = 0.0, *rest_R = 0.0;
    return INFINITY;
}

static double theta_at(const Pend *p, double t, int *passed)
{
    if (p->noise != 0.0 && p->theta < PI) {
        double tp = p->t + (PI - p->theta) / p->omega;
        if (t >= tp) {
            *passed = 1;
            return PI + p->noise + p->omega * (t - tp);
        }
    }
    *passed = 0;
    return p->theta + p->omega * (t - p->t);
}

static double next_kick_time(const Pend *p)
{
    if (p->resting || !p->driven || rest_time(p, NULL, NULL) < INFINITY) return INFINITY;
    return time_of(p, TWO_PI);
}

static int move(Pend *p, double t)
{
    double rest, theta, theta_r, R;
    int passed;
    if (t < p->t) return HK_SIM_ERROR;
    if (p->resting) {
        p->t = t;
        return HK_OK;
    }
    rest = rest_time(p, &theta_r, &R);
    if (t >= rest) {
        double sign = theta_r == HALF_PI ? 1.0 : -1.0;
        p->q_rest = sign * (R / p->omega - p->c);
        p->resting = 1;
        p->R = 0.0;
        p->theta = theta_r;
        p->t = t;
        return HK_OK;
    }
    theta = theta_at(p, t, &passed);
    if (theta >= TWO_PI) {
        if (t > time_of(p, TWO_PI)) return HK_SIM_ERROR;
        theta = nextafter(TWO_PI, 0.0); /* rounding reached 2pi a hair early */
    }
    if (passed) p->noise = 0.0;
    p->R -= (double)turnings(p->theta, theta) * p->loss;
    p->theta = theta;
    p->t = t;
    return HK_OK;
}

static void to_kick_point(Pend *p, double t)
{
    p->R -= (double)turnings(p->theta, TWO_PI) * p->loss;
    p->t = t;
    p->theta = TWO_PI;
    p->noise = 0.0;
}

static void wrap(Pend *p)
{
    p->theta = 0.0;
    p->cycles += 1;
    if (p->sigma > 0.0 || p->sigma_c > 0.0) p->noise = rotation(p);
}

static int advance(Pend *p, double t)
{
    while (!p->driven && !p->resting) {
        double w = time_of(p, TWO_PI);
        if (w > t || rest_time(p, NULL, NULL) <= t) break;
        to_kick_point(p, w);
        wrap(p);
    }
    return move(p, t);
}

static int kick(Pend *p, double *out)
{
    double t = next_kick_time(p);
    if (t == INFINITY) return HK_SIM_ERROR;
    to_kick_point(p, t);
    p->R = sqrt(p->R * p->R + p->h * p->h);
    wrap(p);
    *out = t;
    return HK_OK;
}

static void set_qv(Pend *p, double q, double v)
{
    double w = p->omega, x, theta;
    p->resting = 0;
    if (v > 0.0) {
        x = w * q + p->mu / w;
        theta = py_atan2(x, v);
        p->theta = theta < 0.0 ? theta + TWO_PI : theta;
    } else if (v < 0.0) {
        x = w * q - p->mu / w;
        theta = py_atan2(x, v);
        p->theta = theta < 0.0 ? theta + TWO_PI : theta;
    } else if (fabs(q) <= p->c) {
        p->resting = 1;
        p->q_rest = q;
        p->R = 0.0;
        return;
    } else if (q > 0.0) {
        x = w * q - p->mu / w;
        p->theta = HALF_PI;
    } else {
        x = w * q + p->mu / w;
        p->theta = THREE_HALF_PI;
    }
    p->R = py_hypot(x, v);
}

static int impulse(Pend *p, double t, double dv)
{
    if (p->held) {
        if (t > p->t) p->t = t;
        return HK_OK;
    }
    if (advance(p, t)) return HK_SIM_ERROR;
    if (p->theta == TWO_PI) return HK_SIM_ERROR;
    if (p->resting) {
        set_qv(p, p->q_rest, dv);
    } else {
        double x = p->R * v_sin(p->theta);
        double y = p->R * v_cos(p->theta) + dv;
        int down = HALF_PI <= p->theta && p->theta < THREE_HALF_PI;
        if ((y < 0.0) == down && y != 0.0) {
            double theta = py_atan2(x, y);
            p->theta = theta < 0.0 ? theta + TWO_PI : theta;
            p->R = py_hypot(x, y);
        } else {
            double centre = down ? p->c : -p->c;
            set_qv(p, centre + x / p->omega, y);
        }
    }
    return HK_OK;
}

static void hold(Pend *p)
{
    double q;
    if (p->resting) {
        q = p->q_rest;
    } else {
        double centre = (p->theta < HALF_PI || p->theta >= THREE_HALF_PI) ? -p->c : p->c;
        q = centre + p->R * v_sin(p->theta) / p->omega;
    }
    p->held = p->resting = 1;
    p->q_rest = q;
    p->R = 0.0;
}

static int phase_at(const Pend *p, double t, double *out)
{
    double rest;
    int passed;
    if (t < p->t) return HK_SIM_ERROR;
    if (p->resting) {
        *out = TWO_PI * (double)p->cycles + p->theta;
        return HK_OK;
    }
    rest = rest_time(p, NULL, NULL);
    *out = TWO_PI * (double)p->cycles + theta_at(p, rest < t ? rest : t, &passed);
    return HK_OK;
}

/* -- Wall --------------------------------------------------------------------------- */
typedef struct { double t; int sender; double dv; } Imp;
typedef struct { Imp *a; int64_t n, cap; } Heap;

/* heapq orders the tuples (time, sender, dv) */
static int imp_less(const Imp *x, const Imp *y)
{
    if (x->t != y->t) return x->t < y->t;
    if (x->sender != y->sender) return x->sender < y->sender;
    return x->dv < y->dv;
}

static int heap_push(Heap *h, Imp e)
{
    int64_t k;
    if (h->n == h->cap) {
        int64_t cap = h->cap ? 2 * h->cap : 8;
        Imp *a = realloc(h->a, (size_t)cap * sizeof(Imp));
        if (!a) return HK_NOMEM;
        h->a = a;
        h->cap = cap;
    }
    k = h->n++;
    while (k > 0) {
        int64_t up = (k - 1) / 2;
        if (!imp_less(&e, &h->a[up])) break;
        h->a[k] = h->a[up];
        k = up;
    }
    h->a[k] = e;
    return HK_OK;
}

static Imp heap_pop(Heap *h)
{
    Imp top = h->a[0], last = h->a[--h->n];
    int64_t k = 0;
    for (;;) {
        int64_t c = 2 * k + 1;
        if (c >= h->n) break;
        if (c + 1 < h->n && imp_less(&h->a[c + 1], &h->a[c])) c++;
        if (!imp_less(&h->a[c], &last)) break;
        h->a[k] = h->a[c];
        k = c;
    }
    if (h->n) h->a[k] = last;
    return top;
}

static int64_t stamp_ns(double t)
{
    int64_t ns = (int64_t)ceil(t * 1e9);
    while ((double)ns / 1e9 < t) ns += 1;
    return ns;
}

/* (t, kind, i) < (bt, bk, bi) as Python compares tuples */
static int ev_less(double t, int k, int i, double bt, int bk, int bi)
{
    if (t != bt) return t < bt;
    if (k != bk) return k < bk;
    return i < bi;
}

int hk_abi(void) { return HK_ABI; }

/* Constants and math as the kernel sees them, for the tests. */
void hk_constants(double *out)
{
    out[0] = PI;
    out[1] = HALF_PI;
    out[2] = TWO_PI;
    out[3] = THREE_HALF_PI;
    out[4] = NOISE_CAP;
}

void hk_math(int64_t n, const double *a, const double *b, double *hyp, double *at2,
             int64_t *stamp)
{
    int64_t k;
    for (k = 0; k < n; k++) {
        hyp[k] = py_hypot(a[k], b[k]);
        at2[k] = py_atan2(a[k], b[k]);
        stamp[k] = a[k] > 0.0 ? stamp_ns(a[k]) : 0;
    }
}

/* The floor under hk_run for the bench: per clock-period the libm work that exactness
 * forces (a kick's sqrt and stamp, a knock's sin, cos, atan2 and CPython hypot), chained
 * so that nothing can be skipped, with no event logic at all.  Returns a checksum. */
double hk_floor(int64_t periods)
{
    double t = 0.0, theta = 1.0, R = 0.2, acc = 0.0;
    int64_t k;
    for (k = 0; k < periods; k++) {
        double x = R * v_sin(theta), y = R * v_cos(theta) - 7e-4, th;
        th = py_atan2(x, y);
        R = py_hypot(x, y);
        R = sqrt(R * R + 0.032 * 0.032) * 0.98;
        t += (TWO_PI - th) / 4.48799 + 1.0;
        acc += (double)stamp_ns(t) / 1e9;
        theta = th < 0.0 ? th + TWO_PI : th;
    }
    return acc + R + theta;
}

/* One Wall.run.
 * dpar: n x 12 (omega mu h c loss sigma t theta R q_rest noise sigma_c); ipar: n x 6 (cycles
 * resting held driven stop_at_period stop_mode, 1 = run_down).  alpha, delay: n x n,
 * [receiver][sender].  draws + draw_off/draw_len: each clock's unused normal stream;
 * cdraws + cdraw_off/cdraw_len: each clock's unused part of the common stream.
 * periods 0 = None; until = inf for None.  Outputs: impacts in order (kick time, stamp,
 * clock), phase rows, counts = (impacts, phase rows, starved stream: the clock, plus n
 * for its common stream), stopped, end, and
 * unless NULL the final states, n x 9 (t theta R q_rest noise cycles resting held driven). */
int hk_run(int n, const double *dpar, const int64_t *ipar, const double *alpha,
           const double *delay, const double *draws, const int64_t *draw_off,
           const int64_t *draw_len, const double *cdraws, const int64_t *cdraw_off,
           const int64_t *cdraw_len, int64_t periods, double until, double period0,
           int64_t imp_cap, double *kick_t, int64_t *imp_stamp, int32_t *imp_clock,
           int64_t phase_cap, double *phase, int64_t *counts, double *stopped,
           double *end_out, double *final)
{
    Pend *P = calloc((size_t)n, sizeof(Pend));
    Heap *H = calloc((size_t)n, sizeof(Heap));
    double *next_kick = calloc((size_t)n, sizeof(double));
    int64_t *kick_count = calloc((size_t)n, sizeof(int64_t));
    int64_t nimp = 0, nphase = 0;
    double end = until;
    int i, j, rc = HK_OK;

    counts[2] = -1;
    if (!P || !H || !next_kick || !kick_count) {
        rc = HK_NOMEM;
        goto done;
    }
    for (i = 0; i < n; i++) {
        const double *d = dpar + 12 * i;
        const int64_t *q = ipar + 6 * i;
        Pend *p = &P[i];
        p->omega = d[0]; p->mu = d[1]; p->h = d[2]; p->c = d[3]; p->loss = d[4];
        p->sigma = d[5]; p->t = d[6]; p->theta = d[7]; p->R = d[8]; p->q_rest = d[9];
        p->noise = d[10]; p->sigma_c = d[11];
        p->cycles = q[0]; p->resting = (int)q[1]; p->held = (int)q[2]; p->driven = (int)q[3];
        p->draws = draws + draw_off[i];
        p->n_draws = draw_len[i];
        p->cdraws = cdraws + cdraw_off[i];
        p->n_cdraws = cdraw_len[i];
        next_kick[i] = next_kick_time(p);
        stopped[i] = INFINITY;
    }
    for (;;) {
        double bt = INFINITY, t;
        int bk = 2, bi = -1;
        int64_t stamp, stop;
        Pend *p;
        for (i = 0; i < n; i++) {
            if (ev_less(next_kick[i], 0, i, bt, bk, bi)) {
                bt = next_kick[i]; bk = 0; bi = i;
            }
            if (H[i].n && ev_less(H[i].a[0].t, 1, i, bt, bk, bi)) {
                bt = H[i].a[0].t; bk = 1; bi = i;
            }
        }
        if (bt > end || bt == INFINITY) break;
        i = bi;
        p = &P[i];
        if (bk == 1) {
            Imp e = heap_pop(&H[i]);
            if ((rc = impulse(p, e.t, e.dv))) goto done;
            next_kick[i] = next_kick_time(p);
            if (p->starved) goto starved;
            continue;
        }
        if ((rc = kick(p, &t))) goto done;
        if (p->starved) goto starved;
        if (!(t < 9e9)) { /* the stamp in ns would leave int64: Python's ints can take it */
            rc = HK_TOO_LONG;
            goto done;
        }
        kick_count[i] += 1;
        stamp = stamp_ns(t);
        for (j = 0; j < n; j++) {
            double a = alpha[j * n + i];
            if (j != i && a != 0.0) {
                Imp e = { (double)stamp / 1e9 + delay[j * n + i], i, -a };
                if ((rc = heap_push(&H[j], e))) goto done;
            }
        }
        stop = ipar[6 * i + 4];
        if (stop && kick_count[i] == stop) {
            if (ipar[6 * i + 5] == 0) hold(p);
            else p->driven = 0;
            stopped[i] = t;
        }
        next_kick[i] = next_kick_time(p);
        if (nimp == imp_cap) {
            rc = HK_FULL_IMPACTS;
            goto done;
        }
        kick_t[nimp] = t;
        imp_stamp[nimp] = stamp;
        imp_clock[nimp] = i;
        nimp++;
        if (i == 0) {
            if (nphase == phase_cap) {
                rc = HK_FULL_PHASE;
                goto done;
            }
            for (j = 0; j < n; j++)
                if ((rc = phase_at(&P[j], t, &phase[nphase * n + j]))) goto done;
            nphase++;
            if (periods && kick_count[0] == periods && t < end) end = t;
        }
        if (periods && end == INFINITY && stopped[0] < INFINITY) end = (double)periods * period0;
    }
    goto done;
starved:
    rc = HK_NOISE;
    counts[2] = P[i].starved == 2 ? i + n : i;
done:
    if (final && P)
        for (i = 0; i < n; i++) {
            double *f = final + 9 * i;
            f[0] = P[i].t; f[1] = P[i].theta; f[2] = P[i].R; f[3] = P[i].q_rest;
            f[4] = P[i].noise; f[5] = (double)P[i].cycles; f[6] = P[i].resting;
            f[7] = P[i].held; f[8] = P[i].driven;
        }
    counts[0] = nimp;
    counts[1] = nphase;
    *end_out = end;
    if (H)
        for (i = 0; i < n; i++) free(H[i].a);
    free(H);
    free(P);
    free(next_kick);
    free(kick_count);
    return rc;
}

/* -- Sub-wall ------------------------------------------------------------------------
 * huygens_ros.sim.subwall.SubWall in C: every clock of a run in one process, each with the
 * ClockProcess state that its kicks, motion and statuses are drawn from, taking events in
 * the core's order.  The host marks every clock local to every other, so a status is due
 * only as lockstep.ClockProcess.status_due then decides (subwall_state.py checks the rest).
 * Every clock hears every kick at once: what each has heard of clock j (seen[j], j's recent
 * stamps, its last kick) is one value for all, kept once.  An event that would need more
 * noise draws than the stream handed in, or that Python must take (its error), is undone
 * before anything but the pendulum changed: the caller hands more draws or takes over. */

enum { SW_RUNNING = 0, SW_STOPPED = 1, SW_DONE = 2 };
#define SW_RECENT 8 /* lockstep._RECENT */
#define SW_NEVER (-1)
#define SW_NO_END (-1)
#define SW_HS 7 /* a handed status: promise kicks state end_bits motion time lookahead */
#define SW_ST 9 /* a step's status row: due, the SW_HS fields, the state (due or not) */
/* Past this sim time a stamp in ns could leave int64 (subwall_c.py bounds periods and
 * delays so that every promise stays below it): Python's ints take over. */
#define SW_MAX_TIME 8e9

typedef struct { double *a; int64_t n, cap; } Buf;
typedef struct { int64_t *a; int64_t n, cap; } IBuf;

/* Room for `need` items of `size` bytes in *a (capacity *cap), doubling as it grows. */
static int grow(void **a, int64_t *cap, int64_t need, size_t size)
{
    if (need <= *cap) return HK_OK;
    int64_t c = *cap ? 2 * *cap : 64;
    while (c < need) c *= 2;
    void *p = realloc(*a, (size_t)c * size);
    if (!p) return HK_NOMEM;
    *a = p;
    *cap = c;
    return HK_OK;
}

static int buf_put(Buf *b, const double *x, int64_t k)
{
    void *a = b->a;
    int rc = grow(&a, &b->cap, b->n + k, sizeof(double));
    b->a = a;
    if (rc != HK_OK) return rc;
    for (int64_t m = 0; m < k; m++) b->a[b->n++] = x[m];
    return HK_OK;
}

static int ibuf_put(IBuf *b, const int64_t *x, int64_t k)
{
    void *a = b->a;
    int rc = grow(&a, &b->cap, b->n + k, sizeof(int64_t));
    b->a = a;
    if (rc != HK_OK) return rc;
    for (int64_t m = 0; m < k; m++) b->a[b->n++] = x[m];
    return HK_OK;
}

typedef struct {
    int n;
    Pend *P;
    Heap *H;          /* each clock's knocks on their way (ClockProcess.pending) */
    double *nk;       /* next kick while running, else inf */
    double *alpha, *delay; /* n x n, [receiver][sender] */
    int64_t *stop_at, *stop_mode, *motion_on, *motion_every, *explicit_only, *look;
    int64_t periods;  /* clock 0's run length (0: none) */
    double ref;       /* clock 0's reference period */
    int64_t *state, *has_end, *motion_count, *unsent, *dirty, *urgent, *last_promise;
    double *end;
    int64_t *K;       /* kicks of each clock: its own count and what all have heard */
    double *last_kick; /* stamp / 1e9 of each clock's last kick as the others heard it */
    int64_t *recent, *rec_n, *forgotten; /* n x SW_RECENT, oldest first */
    int64_t *hs, *hs_seen; /* the status each clock last handed the others; its seen */
    Buf *acc;         /* each clock's arcs not yet in a motion message */
    /* one step */
    int64_t taken, *step_kicks, *moved;
    Buf out_t, out_arcs;
    IBuf out_k, out_m; /* per kick: clock, stamp, leader; per message: clock, arcs */
} Sub;

void hk_sub_free(Sub *s)
{
    int i;
    if (!s) return;
    for (i = 0; i < s->n; i++) {
        if (s->H) free(s->H[i].a);
        if (s->acc) free(s->acc[i].a);
    }
    free(s->P); free(s->H); free(s->nk); free(s->alpha); free(s->delay);
    free(s->stop_at); free(s->stop_mode); free(s->motion_on); free(s->motion_every);
    free(s->explicit_only); free(s->look); free(s->state); free(s->has_end);
    free(s->motion_count); free(s->unsent); free(s->dirty); free(s->urgent);
    free(s->last_promise); free(s->end); free(s->K); free(s->last_kick); free(s->recent);
    free(s->rec_n); free(s->forgotten); free(s->hs); free(s->hs_seen); free(s->acc);
    free(s->step_kicks); free(s->moved); free(s->out_t.a); free(s->out_arcs.a);
    free(s->out_k.a); free(s->out_m.a);
    free(s);
}

#define SW_ALLOC(field, count) \
    if (!(s->field = calloc((size_t)(count), sizeof(*s->field)))) goto fail

/* The clocks' constants.  cd: n x 7 (omega mu h c loss sigma sigma_c); ci: n x 6
 * (stop_at_period, stop_mode 1 = run_down, motion, motion_every, explicit protocol only
 * (no wall_delay), the lookahead a status carries).  NULL if out of memory. */
Sub *hk_sub_new(int n, const double *cd, const int64_t *ci, const double *alpha,
                const double *delay, int64_t periods, double ref)
{
    Sub *s = calloc(1, sizeof(Sub));
    int i;
    if (!s) return NULL;
    s->n = n;
    SW_ALLOC(P, n); SW_ALLOC(H, n); SW_ALLOC(nk, n); SW_ALLOC(alpha, n * n);
    SW_ALLOC(delay, n * n); SW_ALLOC(stop_at, n); SW_ALLOC(stop_mode, n);
    SW_ALLOC(motion_on, n); SW_ALLOC(motion_every, n); SW_ALLOC(explicit_only, n);
    SW_ALLOC(look, n); SW_ALLOC(state, n); SW_ALLOC(has_end, n); SW_ALLOC(motion_count, n);
    SW_ALLOC(unsent, n); SW_ALLOC(dirty, n); SW_ALLOC(urgent, n); SW_ALLOC(last_promise, n);
    SW_ALLOC(end, n); SW_ALLOC(K, n); SW_ALLOC(last_kick, n); SW_ALLOC(recent, n * SW_RECENT);
    SW_ALLOC(rec_n, n); SW_ALLOC(forgotten, n); SW_ALLOC(hs, n * SW_HS);
    SW_ALLOC(hs_seen, n * n); SW_ALLOC(acc, n); SW_ALLOC(step_kicks, n); SW_ALLOC(moved, n);
    for (i = 0; i < n * n; i++) {
        s->alpha[i] = alpha[i];
        s->delay[i] = delay[i];
    }
    for (i = 0; i < n; i++) {
        const double *d = cd + 7 * i;
        const int64_t *q = ci + 6 * i;
        Pend *p = &s->P[i];
        p->omega = d[0]; p->mu = d[1]; p->h = d[2]; p->c = d[3]; p->loss = d[4];
        p->sigma = d[5]; p->sigma_c = d[6];
        s->stop_at[i] = q[0]; s->stop_mode[i] = q[1]; s->motion_on[i] = q[2];
        s->motion_every[i] = q[3]; s->explicit_only[i] = q[4]; s->look[i] = q[5];
    }
    s->periods = periods;
    s->ref = ref;
    return s;
fail:
    hk_sub_free(s);
    return NULL;
}

/* A clock's noise stream from here on: `which` 1 its own, 2 the common one (its copy). */
void hk_sub_draws(Sub *s, int i, int which, const double *draws, int64_t len, int64_t at)
{
    Pend *p = &s->P[i];
    if (which == 1) {
        p->draws = draws; p->n_draws = len; p->draw_i = at;
    } else {
        p->cdraws = draws; p->n_cdraws = len; p->cdraw_i = at;
    }
    p->starved = 0;
}

/* The state, one layout both ways (hk_sub_set / hk_sub_get):
 * pd n x 7: t theta R q_rest noise end last_kick;
 * pi n x 16: cycles resting held driven draw_i cdraw_i state has_end motion_count unsent
 *            dirty urgent last_promise K forgotten recent_n;
 * recent n x SW_RECENT; hs n x SW_HS; hs_seen n x n;
 * heap_n, acc_n: knocks and arcs of each clock; heaps: (t, sender, dv) each, in heap order;
 * arcs: 6 doubles each. */
#define SW_PD 7
#define SW_PI 16

int hk_sub_set(Sub *s, const double *pd, const int64_t *pi, const int64_t *recent,
               const int64_t *hs, const int64_t *hs_seen, const int64_t *heap_n,
               const double *heaps, const int64_t *acc_n, const double *arcs)
{
    int i, n = s->n;
    int64_t k;
    for (i = 0; i < n; i++) {
        const double *d = pd + SW_PD * i;
        const int64_t *q = pi + SW_PI * i;
        Pend *p = &s->P[i];
        p->t = d[0]; p->theta = d[1]; p->R = d[2]; p->q_rest = d[3]; p->noise = d[4];
        s->end[i] = d[5]; s->last_kick[i] = d[6];
        p->cycles = q[0]; p->resting = (int)q[1]; p->held = (int)q[2]; p->driven = (int)q[3];
        p->draw_i = q[4]; p->cdraw_i = q[5];
        s->state[i] = q[6]; s->has_end[i] = q[7]; s->motion_count[i] = q[8];
        s->unsent[i] = q[9]; s->dirty[i] = q[10]; s->urgent[i] = q[11];
        s->last_promise[i] = q[12]; s->K[i] = q[13]; s->forgotten[i] = q[14];
        s->rec_n[i] = q[15];
        for (k = 0; k < SW_RECENT; k++) s->recent[SW_RECENT * i + k] = recent[SW_RECENT * i + k];
        for (k = 0; k < SW_HS; k++) s->hs[SW_HS * i + k] = hs[SW_HS * i + k];
        for (k = 0; k < n; k++) s->hs_seen[n * i + k] = hs_seen[n * i + k];
        s->H[i].n = 0;
        for (k = 0; k < heap_n[i]; k++, heaps += 3) {
            Imp e = { heaps[0], (int)heaps[1], heaps[2] };
            if (heap_push(&s->H[i], e)) return HK_NOMEM;
        }
        s->acc[i].n = 0;
        if (buf_put(&s->acc[i], arcs, 6 * acc_n[i])) return HK_NOMEM;
        arcs += 6 * acc_n[i];
        s->nk[i] = s->state[i] == SW_RUNNING ? next_kick_time(p) : INFINITY;
    }
    return HK_OK;
}

void hk_sub_sizes(const Sub *s, int64_t *heap_n, int64_t *acc_n)
{
    int i;
    for (i = 0; i < s->n; i++) {
        heap_n[i] = s->H[i].n;
        acc_n[i] = s->acc[i].n / 6;
    }
}

void hk_sub_get(const Sub *s, double *pd, int64_t *pi, int64_t *recent, int64_t *hs,
                int64_t *hs_seen, double *heaps, double *arcs)
{
    int i, n = s->n;
    int64_t k;
    for (i = 0; i < n; i++) {
        double *d = pd + SW_PD * i;
        int64_t *q = pi + SW_PI * i;
        const Pend *p = &s->P[i];
        d[0] = p->t; d[1] = p->theta; d[2] = p->R; d[3] = p->q_rest; d[4] = p->noise;
        d[5] = s->end[i]; d[6] = s->last_kick[i];
        q[0] = p->cycles; q[1] = p->resting; q[2] = p->held; q[3] = p->driven;
        q[4] = p->draw_i; q[5] = p->cdraw_i;
        q[6] = s->state[i]; q[7] = s->has_end[i]; q[8] = s->motion_count[i];
        q[9] = s->unsent[i]; q[10] = s->dirty[i]; q[11] = s->urgent[i];
        q[12] = s->last_promise[i]; q[13] = s->K[i]; q[14] = s->forgotten[i];
        q[15] = s->rec_n[i];
        for (k = 0; k < SW_RECENT; k++) recent[SW_RECENT * i + k] = s->recent[SW_RECENT * i + k];
        for (k = 0; k < SW_HS; k++) hs[SW_HS * i + k] = s->hs[SW_HS * i + k];
        for (k = 0; k < n; k++) hs_seen[n * i + k] = s->hs_seen[n * i + k];
        for (k = 0; k < s->H[i].n; k++, heaps += 3) {
            heaps[0] = s->H[i].a[k].t;
            heaps[1] = (double)s->H[i].a[k].sender;
            heaps[2] = s->H[i].a[k].dv;
        }
        for (k = 0; k < s->acc[i].n; k++) *arcs++ = s->acc[i].a[k];
    }
}

/* Pendulum.arcs_to(t), appended to b. */
static int arcs_to(const Pend *p, double t, Buf *b)
{
    double w = p->omega, tc, theta, R, noise;
    if (p->resting) {
        if (t > p->t) {
            double a[6] = { p->t, t, p->q_rest, p->q_rest, 0.0, w };
            return buf_put(b, a, 6);
        }
        return HK_OK;
    }
    tc = p->t; theta = p->theta; R = p->R; noise = p->noise;
    while (tc < t) {
        double bnd, tb, centre;
        if (theta < HALF_PI) bnd = HALF_PI;
        else if (theta < PI && noise != 0.0) bnd = PI;
        else if (theta < THREE_HALF_PI) bnd = THREE_HALF_PI;
        else bnd = TWO_PI;
        tb = tc + (bnd - theta) / w;
        if (bnd == TWO_PI && p->driven && t > tb) tb = t; /* a driven swing ends at its kick */
        centre = (theta < HALF_PI || theta >= THREE_HALF_PI) ? -p->c : p->c;
        {
            double a[6] = { tc, t < tb ? t : tb, centre, centre + R * v_sin(theta) / w,
                            R * v_cos(theta), w };
            if (buf_put(b, a, 6)) return HK_NOMEM;
        }
        if (tb >= t) break;
        tc = tb;
        if (bnd == PI) {
            theta = PI + noise;
            noise = 0.0;
        } else if (bnd == TWO_PI) {
            theta = 0.0;
        } else {
            theta = bnd;
            if (R <= p->loss) {
                double sign = bnd == HALF_PI ? 1.0 : -1.0, q = sign * (R / w - p->c);
                double a[6] = { tc, t, q, q, 0.0, w };
                return buf_put(b, a, 6);
            }
            R -= p->loss;
        }
    }
    return HK_OK;
}

static int64_t sw_promise(const Sub *s, int i)
{
    double k;
    if (s->state[i] != SW_RUNNING) return SW_NEVER;
    k = next_kick_time(&s->P[i]);
    if (s->H[i].n && s->H[i].a[0].t < k) return stamp_ns(s->H[i].a[0].t) + 1;
    return k == INFINITY ? SW_NEVER : stamp_ns(k);
}

static int64_t sw_end_bits(const Sub *s, int i)
{
    int64_t b;
    if (!s->has_end[i] || i != 0) return SW_NO_END;
    memcpy(&b, &s->end[i], sizeof b);
    return b;
}

/* ClockProcess.make_status but seen (which is K). */
static void sw_status(const Sub *s, int i, int64_t *h)
{
    h[0] = sw_promise(s, i); h[1] = s->K[i]; h[2] = s->state[i]; h[3] = sw_end_bits(s, i);
    h[4] = s->motion_count[i]; h[5] = stamp_ns(s->P[i].t); h[6] = s->look[i];
}

/* ClockProcess.leads_at for a kick of clock i at t. */
static int sw_leads(const Sub *s, int i, double t)
{
    double floor = -INFINITY;
    int j;
    if (s->state[i] != SW_RUNNING) return 0;
    for (j = 0; j < i; j++) {
        const int64_t *h = s->hs + SW_HS * j;
        if (h[2] != SW_STOPPED) return 0;
        if (s->K[j] < h[1]) return 0;
        if (s->last_kick[j] > floor) floor = s->last_kick[j];
    }
    return t > floor;
}

static void sw_remember(Sub *s, int k, int64_t stamp)
{
    int64_t *r = s->recent + SW_RECENT * k;
    if (s->rec_n[k] == SW_RECENT) {
        s->forgotten[k] = r[0];
        memmove(r, r + 1, (SW_RECENT - 1) * sizeof(int64_t));
        r[SW_RECENT - 1] = stamp;
    } else {
        r[s->rec_n[k]++] = stamp;
    }
}

static int sw_flush(Sub *s, int i)
{
    Buf *acc = &s->acc[i];
    s->unsent[i] = 0;
    if (acc->n) {
        int64_t m[2] = { i, acc->n / 6 };
        if (ibuf_put(&s->out_m, m, 2) || buf_put(&s->out_arcs, acc->a, acc->n)) return HK_NOMEM;
        s->motion_count[i] += 1;
        acc->n = 0;
    }
    return HK_OK;
}

/* ClockProcess._after_kick */
static void sw_after_kick(Sub *s, int i, double t)
{
    int64_t count = s->K[i] += 1, stop = s->stop_at[i];
    if (stop && count == stop) {
        if (s->stop_mode[i] == 0) hold(&s->P[i]);
        else s->P[i].driven = 0;
        s->state[i] = SW_STOPPED;
        s->urgent[i] = 1;
        if (i == 0 && s->periods && count < s->periods) {
            s->end[0] = (double)s->periods * s->ref;
            s->has_end[0] = 1;
        }
    }
    if (i == 0 && s->periods && count == s->periods && !s->has_end[0]) {
        s->end[0] = t;
        s->has_end[0] = 1;
        s->urgent[0] = 1;
    }
}

/* SubWall._hand_kick: clock i's kick to every other clock (ClockProcess.on_impact). */
static int sw_hand_kick(Sub *s, int i, int64_t stamp)
{
    int j, n = s->n;
    s->last_kick[i] = (double)stamp / 1e9;
    for (j = 0; j < n; j++) {
        double a = s->alpha[j * n + i];
        if (j == i) continue;
        s->dirty[j] = 1;
        if (a != 0.0) {
            Imp e = { (double)stamp / 1e9 + s->delay[j * n + i], i, -a };
            if (heap_push(&s->H[j], e)) return HK_NOMEM;
        }
    }
    return HK_OK;
}

/* SubWall._hand_state: clock i's status to every other clock (ClockProcess.on_status). */
static void sw_hand_state(Sub *s, int i)
{
    int j, n = s->n;
    sw_status(s, i, s->hs + SW_HS * i);
    memcpy(s->hs_seen + n * i, s->K, (size_t)n * sizeof(int64_t));
    if (i != 0 || !s->has_end[0]) return;
    for (j = 1; j < n; j++)
        if (!s->has_end[j]) {
            s->end[j] = s->end[0];
            s->has_end[j] = 1;
            s->dirty[j] = 1;
        }
}

/* ClockProcess.take, then SubWall.step's hand-over.  An error before anything but the
 * pendulum and its unsent arcs changed leaves both as they were: info = (clock, the stream
 * that ran out, its draw the event starts from). */
static int sw_take(Sub *s, int i, double t, int knock, int64_t *info)
{
    Pend *p = &s->P[i], save = *p;
    Buf *acc = &s->acc[i];
    int64_t mark = acc->n, state = s->state[i], had_end = s->has_end[i], stamp = 0;
    double end = s->end[i];
    int rc = HK_OK;
    Imp e = { 0.0, 0, 0.0 };
    if (s->motion_on[i] && arcs_to(p, t, acc)) return HK_NOMEM;
    if (knock) {
        e = s->H[i].a[0];
        rc = impulse(p, t, e.dv);
    } else {
        double tk;
        rc = kick(p, &tk);
    }
    if (rc == HK_OK && p->starved) rc = HK_NOISE;
    if (rc != HK_OK) {
        info[0] = i;
        info[1] = p->starved;
        *p = save;
        info[2] = info[1] == 2 ? p->cdraw_i : p->draw_i; /* where the stream resumes */
        acc->n = mark;
        return rc;
    }
    if (knock) {
        heap_pop(&s->H[i]);
        if (s->state[i] != SW_RUNNING && sw_flush(s, i)) return HK_NOMEM;
    } else {
        int64_t k[3];
        stamp = stamp_ns(t);
        k[0] = i; k[1] = stamp; k[2] = sw_leads(s, i, t);
        if (buf_put(&s->out_t, &t, 1) || ibuf_put(&s->out_k, k, 3)) return HK_NOMEM;
        sw_remember(s, i, stamp);
        sw_after_kick(s, i, t);
        s->unsent[i] += 1;
        if ((s->unsent[i] >= s->motion_every[i] || s->state[i] != SW_RUNNING)
            && sw_flush(s, i))
            return HK_NOMEM;
    }
    if (i == 0 && s->periods && !s->has_end[0] && next_kick_time(p) == INFINITY
        && !s->H[0].n) { /* at rest by friction with nothing on its way */
        s->end[0] = (double)s->periods * s->ref;
        s->has_end[0] = 1;
        s->urgent[0] = 1;
    }
    s->dirty[i] = 1;
    s->moved[i] = 1;
    if (!knock) {
        s->taken += 1;
        s->step_kicks[i] += 1;
        if (sw_hand_kick(s, i, stamp)) return HK_NOMEM;
    }
    if (s->state[i] != state || s->has_end[i] != had_end || (had_end && s->end[i] != end))
        sw_hand_state(s, i);
    s->nk[i] = s->state[i] == SW_RUNNING ? next_kick_time(p) : INFINITY;
    return HK_OK;
}

/* The earliest event of the clocks not done, in the core's order: clock, or -1. */
static int sw_earliest(const Sub *s, double *bt, int *bk)
{
    int i, bi = -1;
    *bt = INFINITY;
    *bk = 2;
    for (i = 0; i < s->n; i++) {
        double k;
        if (s->state[i] == SW_DONE) continue;
        k = s->nk[i];
        if (s->H[i].n && s->H[i].a[0].t < k) {
            if (bi < 0 || ev_less(s->H[i].a[0].t, 1, i, *bt, *bk, bi)) {
                *bt = s->H[i].a[0].t; *bk = 1; bi = i;
            }
        } else if (bi < 0 || ev_less(k, 0, i, *bt, *bk, bi)) {
            *bt = k; *bk = 0; bi = i;
        }
    }
    return bi;
}

/* SubWall._finish_all: the run's end has come for every clock. */
static int sw_finish_all(Sub *s)
{
    int i;
    for (i = 0; i < s->n; i++)
        if (s->state[i] != SW_DONE && !s->has_end[i]) return HK_SIM_ERROR; /* Python asserts */
    for (i = 0; i < s->n; i++) {
        Pend *p = &s->P[i];
        if (s->state[i] == SW_DONE) continue;
        if (s->end[i] > p->t && s->motion_on[i] && arcs_to(p, s->end[i], &s->acc[i]))
            return HK_NOMEM;
        if (sw_flush(s, i)) return HK_NOMEM;
        s->state[i] = SW_DONE;
        s->dirty[i] = s->urgent[i] = 1;
        s->moved[i] = 1;
    }
    return HK_OK;
}

static int sw_in_flight(const Sub *s, int i)
{
    int j;
    for (j = 0; j < s->n; j++)
        if (j != i && s->K[j] > s->hs[SW_HS * j + 1]) return 1;
    return 0;
}

/* SubWall.step's statuses: rows of SW_ST; seen = K. */
static void sw_statuses(Sub *s, int quiet, int64_t *st, int64_t *seen)
{
    int i;
    for (i = 0; i < s->n; i++) {
        int64_t *row = st + SW_ST * i;
        int due = 0;
        if (s->dirty[i]) {
            if (quiet || s->urgent[i]) due = 1;
            else if (s->explicit_only[i])
                due = s->step_kicks[i] || s->moved[i] || !sw_in_flight(s, i);
        }
        row[0] = due;
        row[8] = s->state[i];
        if (!due) continue;
        sw_status(s, i, row + 1);
        s->dirty[i] = s->urgent[i] = 0;
        s->last_promise[i] = row[1];
    }
    memcpy(seen, s->K, (size_t)s->n * sizeof(int64_t));
}

/* SubWall.step (fresh: a new step, else the one an error interrupted goes on).  Returns
 * HK_OK with the step's statuses in st/seen, or the error of the event not taken. */
int hk_sub_step(Sub *s, double horizon, int64_t budget, int quiet, int fresh,
                int64_t *st, int64_t *seen, int64_t *info)
{
    int i, bk, rc;
    double bt;
    if (fresh) {
        s->taken = 0;
        s->out_t.n = s->out_arcs.n = s->out_k.n = s->out_m.n = 0;
        for (i = 0; i < s->n; i++) s->step_kicks[i] = s->moved[i] = 0;
    }
    while (s->taken < budget) {
        i = sw_earliest(s, &bt, &bk);
        if (i < 0) break;
        if (s->has_end[0] && bt > s->end[0]) {
            if ((rc = sw_finish_all(s))) return rc;
            break;
        }
        if (bt == INFINITY || bt > horizon) break;
        if (!(bt < SW_MAX_TIME)) {
            info[0] = i;
            return HK_TOO_LONG;
        }
        if ((rc = sw_take(s, i, bt, bk == 1, info))) return rc;
    }
    sw_statuses(s, quiet, st, seen);
    return HK_OK;
}

/* What the step sent: kick times, kicks (clock stamp leader), messages (clock arcs), arcs,
 * and which clocks took an event (n). */
void hk_sub_out(const Sub *s, const void **ptr, int64_t *count)
{
    ptr[0] = s->out_t.a; ptr[1] = s->out_k.a; ptr[2] = s->out_m.a; ptr[3] = s->out_arcs.a;
    ptr[4] = s->moved;
    count[0] = s->out_t.n; count[1] = s->out_m.n / 2; count[2] = s->out_arcs.n / 6;
}

/* SubWall.blocked_at */
double hk_sub_next(const Sub *s)
{
    double bt;
    int bk;
    sw_earliest(s, &bt, &bk);
    return bt;
}
