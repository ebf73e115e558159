/* VSR per-step kernel: the same operations, in the same order, as the Python/numpy
 * reference in ccd.py, springs.py and sensors.py (compiled with -ffp-contract=off, so
 * no fused multiply-add: the results are bitwise those of the reference).
 *
 * Part 1: dyn4j 3.3.0's continuous collision detection for corner squares against
 * static ground quads (see ccd.py for what it does and why).
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#define VSR_E 1.1102230246251565e-16          /* dyn4j Epsilon.E */
#define VSR_GJK_EPS 1.0536712127723509e-08    /* sqrt(E) */
#define VSR_CA_EPS 4.806217383937352e-06      /* cbrt(E), as Java computes it */
#define VSR_MAX_ITER 30
#define VSR_LINEAR_TOLERANCE 0.005
#define VSR_MAX_LINEAR_CORRECTION 0.2
#define VSR_PI 3.141592653589793
#define VSR_TWO_PI 6.283185307179586

typedef struct { double m00, m01, m10, m11, x, y; } tf_t;
typedef struct { double px, py, s1x, s1y, s2x, s2y; } msp_t; /* Minkowski point + supports */
typedef struct { double dist, nx, ny, p1x, p1y, p2x, p2y; } sep_t;

static void closest_on_segment(double ax, double ay, double bx, double by, double *ox, double *oy)
{
    double px = 0.0 - ax, py = 0.0 - ay;
    double lx = bx - ax, ly = by - ay;
    double ab2 = lx * lx + ly * ly;
    double ap_ab = px * lx + py * ly;
    double t;
    if (ab2 <= VSR_E) {
        *ox = ax;
        *oy = ay;
        return;
    }
    t = ap_ab / ab2;
    t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    *ox = lx * t + ax;
    *oy = ly * t + ay;
}

static void farthest(const double *v, int nv, const tf_t *t, double dx, double dy,
                     double *ox, double *oy)
{
    double lx = t->m00 * dx + t->m10 * dy;
    double ly = t->m01 * dx + t->m11 * dy;
    double vx = v[0], vy = v[1];
    double best = lx * vx + ly * vy;
    int i;
    for (i = 1; i < nv; i++) {
        double p = lx * v[2 * i] + ly * v[2 * i + 1];
        if (p > best) {
            vx = v[2 * i];
            vy = v[2 * i + 1];
            best = p;
        }
    }
    *ox = t->m00 * vx + t->m01 * vy + t->x;
    *oy = t->m10 * vx + t->m11 * vy + t->y;
}

static msp_t support(const double *v1, int n1, const tf_t *t1, const double *v2, int n2,
                     const tf_t *t2, double dx, double dy)
{
    msp_t m;
    farthest(v1, n1, t1, dx, dy, &m.s1x, &m.s1y);
    farthest(v2, n2, t2, -dx, -dy, &m.s2x, &m.s2y);
    m.px = m.s1x - m.s2x;
    m.py = m.s1y - m.s2y;
    return m;
}

static void closest_points(const msp_t *a, const msp_t *b, sep_t *s)
{
    double lx = b->px - a->px, ly = b->py - a->py;
    double ll, l1, l2;
    if (fabs(lx) <= VSR_E && fabs(ly) <= VSR_E) {
        s->p1x = a->s1x; s->p1y = a->s1y; s->p2x = a->s2x; s->p2y = a->s2y;
        return;
    }
    ll = lx * lx + ly * ly;
    l2 = -(lx * a->px + ly * a->py) / ll;
    l1 = 1 - l2;
    if (l1 < 0) {
        s->p1x = b->s1x; s->p1y = b->s1y; s->p2x = b->s2x; s->p2y = b->s2y;
    } else if (l2 < 0) {
        s->p1x = a->s1x; s->p1y = a->s1y; s->p2x = a->s2x; s->p2y = a->s2y;
    } else {
        s->p1x = a->s1x * l1 + b->s1x * l2;
        s->p1y = a->s1y * l1 + b->s1y * l2;
        s->p2x = a->s2x * l1 + b->s2x * l2;
        s->p2y = a->s2y * l1 + b->s2y * l2;
    }
}

/* Vector2.normalize: returns the length; leaves (x, y) alone if it is ~0. */
static double normalize(double *x, double *y)
{
    double m = sqrt(*x * *x + *y * *y), k;
    if (m <= VSR_E) return 0.0;
    k = 1.0 / m;
    *x = *x * k;
    *y = *y * k;
    return m;
}

/* Gjk.distance: 0 if the shapes overlap, else 1 with the separation in s. */
static int gjk_distance(const double *v1, int n1, const double *c1, const tf_t *t1,
                        const double *v2, int n2, const double *c2, const tf_t *t2, sep_t *s)
{
    double c1x = t1->m00 * c1[0] + t1->m01 * c1[1] + t1->x;
    double c1y = t1->m10 * c1[0] + t1->m11 * c1[1] + t1->y;
    double c2x = t2->m00 * c2[0] + t2->m01 * c2[1] + t2->x;
    double c2y = t2->m10 * c2[0] + t2->m11 * c2[1] + t2->y;
    double dx = c2x - c1x, dy = c2y - c1y, nx, ny;
    msp_t a, b, c;
    int i;
    if (fabs(dx) <= VSR_E && fabs(dy) <= VSR_E) return 0;
    a = support(v1, n1, t1, v2, n2, t2, dx, dy);
    dx = -dx;
    dy = -dy;
    b = support(v1, n1, t1, v2, n2, t2, dx, dy);
    closest_on_segment(b.px, b.py, a.px, a.py, &dx, &dy);
    c = a;
    for (i = 0; i < VSR_MAX_ITER; i++) {
        double sa, sb, sc, projection, p1x, p1y, p2x, p2y, p1m, p2m;
        dx = -dx;
        dy = -dy;
        if (dx * dx + dy * dy <= VSR_E) return 0;
        c = support(v1, n1, t1, v2, n2, t2, dx, dy);
        sa = a.px * b.py - a.py * b.px;
        sb = b.px * c.py - b.py * c.px;
        sc = c.px * a.py - c.py * a.px;
        if (sa * sb > 0 && sa * sc > 0) return 0;
        projection = c.px * dx + c.py * dy;
        if ((projection - (a.px * dx + a.py * dy)) < VSR_GJK_EPS) {
            nx = dx;
            ny = dy;
            normalize(&nx, &ny);
            s->dist = -(c.px * nx + c.py * ny);
            s->nx = nx;
            s->ny = ny;
            closest_points(&a, &b, s);
            return 1;
        }
        closest_on_segment(a.px, a.py, c.px, c.py, &p1x, &p1y);
        closest_on_segment(c.px, c.py, b.px, b.py, &p2x, &p2y);
        p1m = p1x * p1x + p1y * p1y;
        p2m = p2x * p2x + p2y * p2y;
        if (p1m <= VSR_E) {
            nx = dx;
            ny = dy;
            normalize(&nx, &ny);
            s->dist = normalize(&p1x, &p1y);
            s->nx = nx;
            s->ny = ny;
            closest_points(&a, &c, s);
            return 1;
        }
        if (p2m <= VSR_E) {
            nx = dx;
            ny = dy;
            normalize(&nx, &ny);
            s->dist = normalize(&p2x, &p2y);
            s->nx = nx;
            s->ny = ny;
            closest_points(&c, &b, s);
            return 1;
        }
        if (p1m < p2m) {
            b = c;
            dx = p1x;
            dy = p1y;
        } else {
            a = c;
            dx = p2x;
            dy = p2y;
        }
    }
    nx = dx;
    ny = dy;
    normalize(&nx, &ny);
    s->dist = -(c.px * nx + c.py * ny);
    s->nx = nx;
    s->ny = ny;
    closest_points(&a, &b, s);
    return 1;
}

static tf_t tf_rotate(const tf_t *t, double theta, double x, double y)
{
    double cs = cos(theta), sn = sin(theta);
    double rx = x - cs * x + sn * y;
    double ry = y - sn * x - cs * y;
    tf_t r;
    r.m00 = cs * t->m00 - sn * t->m10;
    r.m01 = cs * t->m01 - sn * t->m11;
    r.m10 = sn * t->m00 + cs * t->m10;
    r.m11 = sn * t->m01 + cs * t->m11;
    r.x = cs * t->x - sn * t->y + rx;
    r.y = sn * t->x + cs * t->y + ry;
    return r;
}

static tf_t lerp_motion(const tf_t *t, double dpx, double dpy, double da, double alpha)
{
    tf_t m = *t;
    m.x = m.x + dpx * alpha;
    m.y = m.y + dpy * alpha;
    return tf_rotate(&m, da * alpha, m.x, m.y);
}

/* ConservativeAdvancement.getTimeOfImpact against a static shape: 0 = no impact. */
static int time_of_impact(const double *v1, int n1, const double *c1, double r1, const tf_t *t1,
                          double dpx, double dpy, double da, const double *v2, int n2,
                          const double *c2, const tf_t *t2, double l_max, double *t_out,
                          sep_t *sep)
{
    double d, nx, ny, rvx, rvy, rvl, amax, lo, l0, drel;
    int it = 0;
    sep_t s;
    tf_t moved;
    if (!gjk_distance(v1, n1, c1, t1, v2, n2, c2, t2, sep)) return 0;
    d = sep->dist;
    if (d < VSR_CA_EPS) {
        *t_out = 0.0;
        return 1;
    }
    nx = sep->nx;
    ny = sep->ny;
    rvx = dpx - 0.0;
    rvy = dpy - 0.0;
    rvl = sqrt(rvx * rvx + rvy * rvy);
    amax = r1 * fabs(da) + 0.0;
    if (rvl + amax == 0.0) return 0;
    lo = 0.0;
    l0 = lo;
    while (d > VSR_CA_EPS && it < VSR_MAX_ITER) {
        drel = (rvx * nx + rvy * ny) + amax;
        if (drel <= VSR_E) return 0;
        lo += d / drel;
        if (lo < 0.0 || lo > l_max) return 0;
        if (lo <= l0) break;
        l0 = lo;
        it++;
        moved = lerp_motion(t1, dpx, dpy, da, lo);
        if (!gjk_distance(v1, n1, c1, &moved, v2, n2, c2, t2, &s)) {
            lo -= 0.5 * VSR_CA_EPS / drel;
            moved = lerp_motion(t1, dpx, dpy, da, lo);
            if (gjk_distance(v1, n1, c1, &moved, v2, n2, c2, t2, &s)) *sep = s;
            break;
        }
        *sep = s;
        nx = sep->nx;
        ny = sep->ny;
        d = sep->dist;
    }
    *t_out = lo;
    return 1;
}

static tf_t lerp_transform(const tf_t *t0, const tf_t *t1, double alpha)
{
    double a1 = 1.0 - alpha;
    double x = a1 * t0->x + alpha * t1->x;
    double y = a1 * t0->y + alpha * t1->y;
    double rs = atan2(t0->m10, t0->m00);
    double re = atan2(t1->m10, t1->m00);
    double diff = re - rs, a, cs, sn;
    tf_t r;
    if (diff < -VSR_PI) diff += VSR_TWO_PI;
    if (diff > VSR_PI) diff -= VSR_TWO_PI;
    a = diff * alpha + rs;
    cs = cos(a);
    sn = sin(a);
    r.m00 = cs * 1.0 - sn * 0.0;
    r.m01 = cs * 0.0 - sn * 1.0;
    r.m10 = sn * 1.0 + cs * 0.0;
    r.m11 = sn * 0.0 + cs * 1.0;
    r.x = x;
    r.y = y;
    return r;
}

static tf_t solve_toi(const tf_t *t, double inv_m, double inv_i, const sep_t *s)
{
    double c1x = t->x, c1y = t->y;
    double r1x = s->p1x - c1x, r1y = s->p1y - c1y;
    double cval = s->dist - VSR_LINEAR_TOLERANCE;
    double rn1, k, impulse, jx, jy;
    tf_t moved = *t;
    cval = cval < -VSR_MAX_LINEAR_CORRECTION ? -VSR_MAX_LINEAR_CORRECTION : (cval < 0.0 ? cval : 0.0);
    rn1 = r1x * s->ny - r1y * s->nx;
    k = inv_m + 0.0 + inv_i * rn1 * rn1 + 0.0;
    impulse = k > 0.0 ? -cval / k : 0.0;
    jx = s->nx * impulse;
    jy = s->ny * impulse;
    moved.x = t->x + jx * inv_m;
    moved.y = t->y + jy * inv_m;
    return tf_rotate(&moved, inv_i * (r1x * jy - r1y * jx), c1x, c1y);
}

/* World.solveTOI over the corner squares. Per square: its row in `rows` (angle, origin x,
 * y, cog vx, vy, omega of its body), its body, its centre's offset from the body origin;
 * per body its cog (body coordinates). Per quad: 8 local vertex coordinates, centre (2),
 * radius, translation (x, y): 13 values; qbox: per quad its world centre's x + r, x - r,
 * y + r, y - r (the swept-box test; static quads: computed once, ccd.quad_boxes).
 * touch[s * n_quads + q] != 0: square s touches quad q. Writes per event: square, t1 (6), new transform (6) = 13 values; returns the
 * number of events (at most max_events). */
/* A corner square's rotation (cos, sin), centre and centre velocity (v_cog + w x arm). */
static void square_motion(const double *row, const double *off, const double *g, double *cs,
                          double *sn, double *cx, double *cy, double *sx, double *sy)
{
    double x = row[1], y = row[2], vx = row[3], vy = row[4], w = row[5], rx, ry;
    *cs = cos(row[0]);
    *sn = sin(row[0]);
    *cx = x + (*cs * off[0] - *sn * off[1]);
    *cy = y + (*sn * off[0] + *cs * off[1]);
    rx = *cx - (x + (*cs * g[0] - *sn * g[1]));
    ry = *cy - (y + (*sn * g[0] + *cs * g[1]));
    *sx = vx - w * ry;
    *sy = vy + w * rx;
}

int vsr_toi(const double *rows, int n_squares, const int *sq_row, const int *sq_body,
            const double *sq_off, const double *cog, double h, double sq_half, double sq_radius,
            double inv_m, double inv_i, int n_quads, const double *quads, const double *qbox,
            const unsigned char *touch, double *out, int max_events)
{
    double sv[8], r_lo = INFINITY, r_hi = -INFINITY;
    const double zero[2] = {0.0, 0.0};
    int s, q, c, n_out = 0, n_cand = 0, finite = 1;
    int cand[n_quads + 1];
    sv[0] = -sq_half; sv[1] = -sq_half; sv[2] = sq_half; sv[3] = -sq_half;
    sv[4] = sq_half; sv[5] = sq_half; sv[6] = -sq_half; sv[7] = sq_half;
    /* The robot's swept x-range: a quad whose box lies outside it fails every square's own
     * x test below, so dropping it first changes nothing (unless a value is NaN). */
    for (s = 0; s < n_squares; s++) {
        double cs, sn, cx, cy, sx, sy, x1, lo, hi;
        square_motion(rows + 6 * sq_row[s], sq_off + 2 * s, cog + 2 * sq_body[s], &cs, &sn,
                      &cx, &cy, &sx, &sy);
        x1 = cx + h * sx;
        lo = (cx < x1 ? cx : x1) - sq_radius;
        hi = (cx > x1 ? cx : x1) + sq_radius;
        if (lo != lo || hi != hi) finite = 0;
        r_lo = lo < r_lo ? lo : r_lo;
        r_hi = hi > r_hi ? hi : r_hi;
    }
    for (q = 0; q < n_quads; q++) {
        const double *box = qbox + 4 * q;
        if (finite && (r_lo > box[0] || r_hi < box[1])) continue;
        cand[n_cand++] = q;
    }
    for (s = 0; s < n_squares; s++) {
        const double *row = rows + 6 * sq_row[s];
        double w = row[5], cs, sn, cx, cy, sx, sy;
        double a1 = row[0] + h * w, c1, s1, lo_x, hi_x, lo_y, hi_y, t2 = 1.0;
        tf_t t0, t1;
        sep_t best_sep = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        int found = 0;
        square_motion(row, sq_off + 2 * s, cog + 2 * sq_body[s], &cs, &sn, &cx, &cy, &sx, &sy);
        t0.m00 = cs; t0.m01 = -sn; t0.m10 = sn; t0.m11 = cs; t0.x = cx; t0.y = cy;
        c1 = cos(a1);
        s1 = sin(a1);
        t1.m00 = c1; t1.m01 = -s1; t1.m10 = s1; t1.m11 = c1;
        t1.x = cx + h * sx;
        t1.y = cy + h * sy;
        lo_x = (t0.x < t1.x ? t0.x : t1.x) - sq_radius;
        hi_x = (t0.x > t1.x ? t0.x : t1.x) + sq_radius;
        lo_y = (t0.y < t1.y ? t0.y : t1.y) - sq_radius;
        hi_y = (t0.y > t1.y ? t0.y : t1.y) + sq_radius;
        for (c = 0; c < n_cand; c++) {
            const double *qd, *box;
            tf_t tq;
            double t;
            sep_t sep;
            q = cand[c];
            qd = quads + 13 * q;
            box = qbox + 4 * q;
            /* box: the quad's centre (world) +- its radius, computed once (ccd.py) */
            if (lo_x > box[0] || hi_x < box[1] || lo_y > box[2] || hi_y < box[3]) continue;
            if (touch[(size_t)s * (size_t)n_quads + (size_t)q]) continue;
            tq.m00 = 1.0; tq.m01 = 0.0; tq.m10 = 0.0; tq.m11 = 1.0; tq.x = qd[11]; tq.y = qd[12];
            if (time_of_impact(sv, 4, zero, sq_radius, &t0, sx * h, sy * h, w * h, qd, 4,
                               qd + 8, &tq, t2, &t, &sep) && t < t2) {
                t2 = t;
                best_sep = sep;
                found = 1;
            }
        }
        if (found && n_out < max_events) {
            tf_t moved = lerp_transform(&t0, &t1, t2);
            tf_t nw = solve_toi(&moved, inv_m, inv_i, &best_sep);
            double *o = out + 13 * n_out;
            o[0] = (double)s;
            o[1] = t1.m00; o[2] = t1.m01; o[3] = t1.m10; o[4] = t1.m11; o[5] = t1.x; o[6] = t1.y;
            o[7] = nw.m00; o[8] = nw.m01; o[9] = nw.m10; o[10] = nw.m11; o[11] = nw.x; o[12] = nw.y;
            n_out++;
        }
    }
    return n_out;
}

/* Part 2: sensing and the springs' per-step dyn4j parameters (sensors.py, springs.py). */

#include "vsr_kernel.h"

static double expit(double x) { return 1.0 / (1.0 + exp(-x)); }

/* Gather the corner rows from the batch array and predict dyn4j's state. */
void vsr_predict(vsr_t *k, const double *raw)
{
    int r, n = 4 * k->n_vox;
    for (r = 0; r < n; r++) {
        const double *b = raw + (size_t)k->batch_row[r] * (size_t)k->stride;
        double *c = k->cs + 6 * r;
        double a = b[k->col_angle], x = b[k->col_pos], y = b[k->col_pos + 1];
        double vx = b[k->col_vel], vy = b[k->col_vel + 1], w = b[k->col_w];
        double cs = cos(a), sn = sin(a);
        double gx = k->cog[2 * r], gy = k->cog[2 * r + 1];
        double ax = k->arm[2 * r], ay = k->arm[2 * r + 1];
        double rgx = cs * gx - sn * gy, rgy = sn * gx + cs * gy;
        double rax = cs * ax - sn * ay, ray = sn * ax + cs * ay;
        c[0] = a; c[1] = x; c[2] = y; c[3] = vx; c[4] = vy; c[5] = w;
        k->rot[2 * r] = cs;
        k->rot[2 * r + 1] = sn;
        k->org[2 * r] = x + k->h * (vx + w * rgy);
        k->org[2 * r + 1] = y + k->h * (vy - w * rgx);
        k->sv[2 * r] = vx - w * ray;
        k->sv[2 * r + 1] = vy + w * rax;
    }
}

/* Sense (after vsr_predict): windows, features; returns the sum of the voxel centres' x.
 * count: readings so far (before this one); nt, nv: this reading's window lengths. */
double vsr_sense(vsr_t *k, int count, int nt, int nv)
{
    int i, j, n = k->n_vox;
    int st = count % k->touch_window + k->touch_window;
    int sv = count % k->vel_window + k->vel_window;
    double xsum = 0.0;
    for (i = 0; i < n; i++) {
        const double *o = k->org + 8 * i; /* BL BR TR TL */
        const double *v = k->sv + 8 * i;
        double e1x = o[2] - o[0], e1y = o[3] - o[1];
        double e2x = o[4] - o[6], e2y = o[5] - o[7];
        double d1x = o[4] - o[0], d1y = o[5] - o[1];
        double d2x = o[6] - o[2], d2y = o[7] - o[3];
        double cx = ((o[0] + o[2]) + (o[4] + o[6])) * 0.25;
        double cy = ((o[1] + o[3]) + (o[5] + o[7])) * 0.25;
        double r1 = sqrt(e1x * e1x + e1y * e1y), r2 = sqrt(e2x * e2x + e2y * e2y);
        double ux = e1x / r1 + e2x / r2, uy = e1y / r1 + e2y / r2;
        double ru = sqrt(ux * ux + uy * uy);
        double vmx = ((v[0] + v[2]) + (v[4] + v[6])) * 0.25;
        double vmy = ((v[1] + v[3]) + (v[5] + v[7])) * 0.25;
        double lx, ly, t;
        ux = ux / ru;
        uy = uy / ru;
        lx = vmx * ux + vmy * uy;
        ly = vmy * ux - vmx * uy;
        k->centre[2 * i] = cx;
        k->centre[2 * i + 1] = cy;
        k->axis[2 * i] = ux;
        k->axis[2 * i + 1] = uy;
        k->pre_a[i] = ((d1x * d2y - d1y * d2x) * (0.5 / 9.0) - 1.0) * 8.0;
        xsum = xsum + cx;
        t = k->contacts[i] < 1.0 ? k->contacts[i] : 1.0;
        k->touch_ring[(size_t)st * n + i] = t;
        k->touch_ring[(size_t)(st - k->touch_window) * n + i] = t;
        k->vel_ring[2 * ((size_t)sv * n + i)] = lx;
        k->vel_ring[2 * ((size_t)sv * n + i) + 1] = ly;
        k->vel_ring[2 * ((size_t)(sv - k->vel_window) * n + i)] = lx;
        k->vel_ring[2 * ((size_t)(sv - k->vel_window) * n + i) + 1] = ly;
    }
    for (i = 0; i < n; i++) {
        double ax = 0.0, ay = 0.0, tt = 0.0;
        for (j = sv + 1 - nv; j <= sv; j++) {
            ax = ax + k->vel_ring[2 * ((size_t)j * n + i)];
            ay = ay + k->vel_ring[2 * ((size_t)j * n + i) + 1];
        }
        for (j = st + 1 - nt; j <= st; j++) tt = tt + k->touch_ring[(size_t)j * n + i];
        k->pre[2 * i] = ax / nv * 0.5;
        k->pre[2 * i + 1] = ay / nv * 0.5;
        k->pre[2 * n + i] = k->pre_a[i];
        k->f[3 * n + i] = tt / nt;
    }
    for (i = 0; i < 3 * n; i++) k->f[i] = expit(k->pre[i]);
    for (i = 0; i < k->n_lidar; i++) {
        int vi = k->lidar_voxels[i];
        double cx = k->centre[2 * vi], cy = k->centre[2 * vi + 1];
        double ux = k->axis[2 * vi], uy = k->axis[2 * vi + 1];
        for (j = 0; j < 3; j++) {
            int r = 3 * i + j;
            double rx = k->ray[2 * j], ry = k->ray[2 * j + 1];
            vsr_vect a, b;
            a.x = cx;
            a.y = cy;
            b.x = cx + (ux * rx - uy * ry);
            b.y = cy + (ux * ry + uy * rx);
            k->query(k->space, a, b, 0.0, k->filter, k->info + r);
            k->f[4 * n + r] = k->info[r].alpha;
        }
    }
    return xsum;
}

/* Stiffness and damping of every spring for the current (predicted) geometry, written
 * into chipmunk's structs and into k->stiff / k->damp. */
void vsr_springs(vsr_t *k)
{
    int j, e, s = k->n_springs;
    for (j = 0; j < s; j++) {
        double px[2], py[2], dx, dy, len, nx, ny, inv_o, inv_b, cro[2], crb[2], x;
        for (e = 0; e < 2; e++) {
            int q = 2 * j + e, r = k->spring_row[q];
            double cs = k->rot[2 * r], sn = k->rot[2 * r + 1];
            double ax = k->anchor[2 * q], ay = k->anchor[2 * q + 1];
            px[e] = k->org[2 * r] + (cs * ax - sn * ay);
            py[e] = k->org[2 * r + 1] + (sn * ax + cs * ay);
        }
        dx = px[1] - px[0];
        dy = py[1] - py[0];
        len = sqrt(dx * dx + dy * dy);
        nx = dx / len;
        ny = dy / len;
        for (e = 0; e < 2; e++) {
            int q = 2 * j + e, r = k->spring_row[q];
            double cs = k->rot[2 * r], sn = k->rot[2 * r + 1];
            double ox = k->lever_o[2 * q], oy = k->lever_o[2 * q + 1];
            double bx = k->lever_b[2 * q], by = k->lever_b[2 * q + 1];
            double rox = cs * ox - sn * oy, roy = sn * ox + cs * oy;
            double rbx = cs * bx - sn * by, rby = sn * bx + cs * by;
            cro[e] = rox * ny - roy * nx;
            crb[e] = rbx * ny - rby * nx;
        }
        inv_o = (k->inv_m[2 * j] + k->inv_m[2 * j + 1]) +
                (cro[0] * cro[0] * k->inv_i[2 * j] + cro[1] * cro[1] * k->inv_i[2 * j + 1]);
        inv_b = k->bare_inv_m2 + (crb[0] * crb[0] * k->bare_inv_i + crb[1] * crb[1] * k->bare_inv_i);
        x = k->hh * inv_o / inv_b;
        k->stiff[j] = k->w2 / inv_b;
        k->damp[j] = log1p(x) / (k->h_damp * inv_o);
        k->field_base[k->field_index[s + j]] = k->stiff[j];
        k->field_base[k->field_index[2 * s + j]] = k->damp[j];
    }
}

/* Rest lengths for one signal per voxel f (already clipped): rest - (span0 f+ + span1 f-). */
void vsr_rest(vsr_t *k, const double *f, double *rest)
{
    int i, j, per = k->n_springs / k->n_vox;
    for (i = 0; i < k->n_vox; i++) {
        double fp = f[i] > 0.0 ? f[i] : 0.0, fm = f[i] < 0.0 ? f[i] : 0.0;
        for (j = i * per; j < (i + 1) * per; j++) {
            rest[j] = k->rest0[j] - (k->span0[j] * fp + k->span1[j] * fm);
            k->field_base[k->field_index[j]] = rest[j];
        }
    }
}

/* Part 3: the whole control step in one call (env.py's reference path, in the same
 * order): the rest lengths for the clipped signals, chipmunk's step, the predicted
 * state, dyn4j's TOI pass and its corrections of the bodies, the reading (sensors,
 * windows, lidar) and the springs' parameters for the next step, the observation.
 * Chipmunk is called through function pointers taken from pymunk's library, and the
 * ground contacts are counted by C collision callbacks (vsr_on_begin / separate). */

/* Python's float % (the result takes the divisor's sign), as ccd.RobotCCD.share uses. */
static double py_mod(double v, double w)
{
    double m = fmod(v, w);
    if (m != 0.0) {
        if ((w < 0) != (m < 0)) m += w;
    } else {
        m = copysign(0.0, w);
    }
    return m;
}

/* Read every body (pymunk's batched iterator into its float array), then predict. */
static void read_predict(vsr_t *k)
{
    *k->raw_num = 0;
    k->each_body(k->space, k->body_iter, k->batch);
    vsr_predict(k, *k->raw_arr);
}

/* ccd.RobotCCD.share for each event, summed per body in order of first appearance, then
 * applied as env._toi does (angle first, then the origin). */
static void apply_events(vsr_t *k, int n)
{
    int e, j, n_moved = 0;
    for (e = 0; e < n; e++) {
        const double *o = k->events + 13 * e;
        const double *t1 = o + 1, *nw = o + 7; /* m00 m01 m10 m11 x y */
        int s = (int)o[0], row = k->sq_row[s], body = k->sq_body[s];
        double dx = nw[4] - t1[4], dy = nw[5] - t1[5];
        double dth = atan2(nw[2], nw[0]) - atan2(t1[2], t1[0]);
        double big_m = k->body_mass[body], big_i = k->body_moment[body];
        double *acc;
        dth = py_mod(dth + VSR_PI, VSR_TWO_PI) - VSR_PI;
        if (!(big_m <= k->sq_mass * 1.0000001)) { /* welded to others: the weld's share */
            const double *r = k->cs + 6 * row;
            double a = r[0], x = r[1], y = r[2], vx = r[3], vy = r[4], w = r[5];
            double gx = k->body_cog[2 * body], gy = k->body_cog[2 * body + 1];
            double cs = cos(a + k->ccd_h * w), sn = sin(a + k->ccd_h * w);
            double rx = t1[4] - (x + k->ccd_h * vx + (cs * gx - sn * gy));
            double ry = t1[5] - (y + k->ccd_h * vy + (sn * gx + cs * gy));
            double q = k->sq_mass / big_m;
            double th = (k->sq_inertia * dth + k->sq_mass * (rx * dy - ry * dx)) / big_i;
            dx = dx * q;
            dy = dy * q;
            dth = th;
        }
        if (k->move_slot[body] < 0) {
            k->move_slot[body] = n_moved;
            k->move_order[n_moved++] = body;
            k->moves[3 * body] = 0.0;
            k->moves[3 * body + 1] = 0.0;
            k->moves[3 * body + 2] = 0.0;
        }
        acc = k->moves + 3 * body;
        acc[0] += dx;
        acc[1] += dy;
        acc[2] += dth;
    }
    for (j = 0; j < n_moved; j++) {
        int body = k->move_order[j];
        void *b = k->body_ptr[body];
        const double *acc = k->moves + 3 * body;
        vsr_vect p;
        k->set_angle(b, k->get_angle(b) + acc[2]);
        p = k->get_pos(b);
        p.x = p.x + acc[0];
        p.y = p.y + acc[1];
        k->set_pos(b, p);
        k->move_slot[body] = -1;
    }
}

/* One control step (first != 0: the step of reset, whose springs come from the state
 * read now). count: readings so far. Returns the sum of the voxel centres' x; the
 * number of CCD events is left in k->n_events. */
double vsr_step(vsr_t *k, int count, int first)
{
    int i, s, n = 0;
    double x;
    for (i = 0; i < k->n_vox; i++) {
        double v = k->act_in[i];
        if (v != v) {
            v = 0.0; /* NaN: no signal (np.nan_to_num after the clip) */
        } else {
            v = v < -1.0 ? -1.0 : v;
            v = v > 1.0 ? 1.0 : v;
        }
        k->act[i] = v;
    }
    vsr_rest(k, k->act, k->rest_out);
    if (first) {
        read_predict(k);
        vsr_springs(k);
    }
    for (s = 0; s < k->substeps; s++) k->space_step(k->space, k->dt);
    read_predict(k);
    if (k->ccd) {
        n = vsr_toi(k->cs, k->n_squares, k->sq_row, k->sq_body, k->sq_off, k->body_cog,
                    k->ccd_h, k->sq_half, k->sq_radius, k->sq_inv_m, k->sq_inv_i, k->n_quads,
                    k->quads, k->qbox, k->touch, k->events, k->n_squares);
        if (n > 0) {
            apply_events(k, n);
            read_predict(k);
        }
    }
    k->n_events = n;
    x = vsr_sense(k, count, k->nt_len[count], k->nv_len[count]);
    vsr_springs(k);
    for (i = 0; i < k->n_obs; i++) k->obs[i] = k->f[k->obs_index[i]];
    return x;
}

/* Index of shape p in a sorted table, or -1. */
static int find_shape(const uintptr_t *keys, int n, uintptr_t p)
{
    int lo = 0, hi = n - 1;
    while (lo <= hi) {
        int mid = lo + (hi - lo) / 2;
        if (keys[mid] == p) return mid;
        if (keys[mid] < p) lo = mid + 1;
        else hi = mid - 1;
    }
    return -1;
}

/* sensors.on_begin / on_separate and the CCD's contact counts (env._on_begin). */
static void count_contact(vsr_t *k, void *arb, int delta)
{
    void *a = NULL, *b = NULL;
    int ra, rb, r, ga, gb, g;
    k->arb_shapes(arb, &a, &b);
    ra = find_shape(k->robot_shape, k->n_robot_shapes, (uintptr_t)a);
    rb = find_shape(k->robot_shape, k->n_robot_shapes, (uintptr_t)b);
    r = ra >= 0 ? ra : rb;
    if (r >= 0) {
        double *c = k->contacts + k->robot_voxel[r];
        if (delta > 0) *c += 1;
        else if (*c > 0) *c -= 1;
    }
    if (!k->ccd) return;
    gb = find_shape(k->ground_shape, k->n_ground_shapes, (uintptr_t)b);
    ga = find_shape(k->ground_shape, k->n_ground_shapes, (uintptr_t)a);
    g = gb >= 0 ? gb : ga;
    if (r >= 0 && g >= 0) {
        unsigned char *t = k->touch + (size_t)k->robot_square[r] * (size_t)k->n_quads +
                           (size_t)k->ground_quad[g];
        int c = (int)*t + delta;
        if (c >= 0) *t = (unsigned char)c;
    }
}

/* Live kernels by id: the callbacks get an id, not a pointer, because a space reports
 * separations when it is freed, which may be after its kernel (Python frees them in no
 * set order); a kernel leaves the table before its memory goes (StepKernel.__del__). */
#define VSR_SLOTS 4096
static vsr_t *vsr_live[VSR_SLOTS];
static uintptr_t vsr_live_id[VSR_SLOTS];
static uintptr_t vsr_generation = 0;

uintptr_t vsr_register(vsr_t *k)
{
    uintptr_t i;
    for (i = 0; i < VSR_SLOTS; i++) {
        if (vsr_live[i] == NULL) {
            vsr_generation++;
            vsr_live[i] = k;
            vsr_live_id[i] = vsr_generation * VSR_SLOTS + i;
            return vsr_live_id[i];
        }
    }
    return 0; /* full: the caller counts contacts in Python instead */
}

void vsr_unregister(uintptr_t id)
{
    uintptr_t i = id % VSR_SLOTS;
    if (id != 0 && vsr_live_id[i] == id) {
        vsr_live[i] = NULL;
        vsr_live_id[i] = 0;
    }
}

static vsr_t *live_kernel(void *data)
{
    uintptr_t id = (uintptr_t)data, i = id % VSR_SLOTS;
    return id != 0 && vsr_live_id[i] == id ? vsr_live[i] : NULL;
}

void vsr_on_begin(void *arb, void *space, void *data)
{
    vsr_t *k = live_kernel(data);
    (void)space;
    if (k != NULL) count_contact(k, arb, 1);
}

void vsr_on_separate(void *arb, void *space, void *data)
{
    vsr_t *k = live_kernel(data);
    (void)space;
    if (k != NULL) count_contact(k, arb, -1);
}
