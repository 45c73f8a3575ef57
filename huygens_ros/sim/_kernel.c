/* Whole runs of huygens_ros.wall.Wall in C, bit-identical to the Python reference.
 *
 * Every function below mirrors one in pendulum.py / wall.py operation for operation,
 * in the same order, because the goal is equality of every bit, not closeness.  Build
 * flags forbid FMA contraction and fast-math.  Loaded with ctypes (fast.py): plain C.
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

#define HK_ABI 4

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
