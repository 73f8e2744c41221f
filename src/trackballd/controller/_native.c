/* The batch path's loops, in C: `walk` (the crossing search and the rim walk of
 * batch._crossings), `commit` (batch.commit_chain) and `rotations` (batch._free_group's
 * numpy passes, fused: one pass over the readings instead of ~40 over arrays). Each is the Python loop
 * it stands in for, operation for operation in the same order, on IEEE doubles, so the
 * poses stay bit for bit what `Pipeline.feed` gives: no fused multiply-add (setup.py
 * builds this with -ffp-contract=off), no reassociation, sqrt correctly rounded as
 * math.sqrt is, and a ZeroDivisionError wherever Python's float division would raise
 * one. The Python loops stay in batch.py as the fallback (no compiler, or
 * TRACKBALLD_NATIVE=0) and as these functions' test oracle
 * (tests/controller/test_native.py).
 *
 * Why C at all: each crossing re-anchors from the last one's remainder and each commit
 * normalises the product of the one before, so neither loop vectorises without changing
 * the rounding; in Python they were ~2.7 us a crossing, ~0.23 s of an hour's replay.
 *
 * And `new_pose` (pose.new_pose, the Pose every path builds): at 1 kHz its six Python
 * calls were ~2 us of each pose's way to the stream with the caches cold. */

#include "../_cext.h"
#include <math.h>
#include <stdint.h>
#include <string.h>

#define NATIVE_VERSION 3

/* A contiguous buffer of one kind: 'd' float64, 'q' int64 ('l' or 'q'), '?' bool; 'D' is
 * a writable float64 one. */
static int
get_buf(PyObject *obj, Py_buffer *view, char kind, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (kind == 'D' ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0)
        return -1;
    const char *f = view->format ? view->format : "B";
    if (*f == '@' || *f == '=' || *f == '<')
        f++;
    int ok = f[0] != '\0' && f[1] == '\0';
    if (kind == 'd' || kind == 'D')
        ok = ok && view->itemsize == 8 && f[0] == 'd';
    else if (kind == 'q')
        ok = ok && view->itemsize == 8 && (f[0] == 'l' || f[0] == 'q');
    else
        ok = ok && view->itemsize == 1 && f[0] == '?';
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s: a contiguous buffer of %s expected", name,
                     kind == 'D' ? "float64, writable," : kind == 'd' ? "float64"
                     : kind == 'q' ? "int64" : "bool");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static void
release_bufs(Py_buffer *views, int n)
{
    for (int i = 0; i < n; i++)
        PyBuffer_Release(&views[i]);
}

/* get_buf for args[0..n-1] into views[0..n-1], kinds[i] and names[i] each; all or none */
static int
get_bufs(PyObject *const *args, Py_buffer *views, const char *kinds, const char *const *names,
         int n)
{
    for (int i = 0; i < n; i++) {
        if (get_buf(args[i], &views[i], kinds[i], names[i]) < 0) {
            release_bufs(views, i);
            return -1;
        }
    }
    return 0;
}

static int
div_zero(void)
{
    PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
    return -1;
}

/* bisect.bisect_left(a, x, lo, hi), its comparisons to the letter (nan included) */
static Py_ssize_t
bisect_left(const double *a, double x, Py_ssize_t lo, Py_ssize_t hi)
{
    while (lo < hi) {
        Py_ssize_t mid = (Py_ssize_t)(((size_t)lo + (size_t)hi) / 2);
        if (a[mid] < x)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* list.append(o) of a new reference o (NULL: its constructor failed), which it releases */
static int
append_new(PyObject *list, PyObject *o)
{
    if (o == NULL)
        return -1;
    int r = PyList_Append(list, o);
    Py_DECREF(o);
    return r;
}

static int
arg_double(PyObject *o, double *out)
{
    *out = PyFloat_AsDouble(o);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int
arg_ssize(PyObject *o, Py_ssize_t *out)
{
    *out = PyNumber_AsSsize_t(o, PyExc_OverflowError);
    return (*out == -1 && PyErr_Occurred()) ? -1 : 0;
}

static int
arg_ll(PyObject *o, long long *out)
{
    *out = PyLong_AsLongLong(o);
    return (*out == -1 && PyErr_Occurred()) ? -1 : 0;
}

/* The loop of batch._walk: see there for the arguments and what it appends. */
static PyObject *
native_walk(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 19) {
        PyErr_Format(PyExc_TypeError, "walk() takes 19 arguments (%zd given)", nargs);
        return NULL;
    }
    Py_ssize_t i0, i1;
    double sx, sy, r2, rad, ux, uy, omx, omy, ox0, oy0;
    long long bx, by;
    PyObject *segs = args[17], *rims = args[18];
    if (arg_ssize(args[3], &i0) || arg_ssize(args[4], &i1) || arg_double(args[5], &sx) ||
        arg_double(args[6], &sy) || arg_double(args[7], &r2) || arg_double(args[8], &rad) ||
        arg_double(args[9], &ux) || arg_double(args[10], &uy) || arg_ll(args[11], &bx) ||
        arg_ll(args[12], &by) || arg_double(args[13], &omx) || arg_double(args[14], &omy) ||
        arg_double(args[15], &ox0) || arg_double(args[16], &oy0))
        return NULL;
    if (!PyList_Check(segs) || !PyList_Check(rims)) {
        PyErr_SetString(PyExc_TypeError, "walk(): segs and rims must be lists");
        return NULL;
    }
    static const char *const walk_names[] = {"lens", "cx", "cy"};
    Py_buffer views[3];
    if (get_bufs(args, views, "dqq", walk_names, 3) < 0)
        return NULL;
    Py_buffer bl = views[0], bcx = views[1], bcy = views[2];
    PyObject *result = NULL;
    Py_ssize_t n = bl.len / 8;
    if (i0 < 0 || i1 < i0 || i1 >= n || bcx.len / 8 < n || bcy.len / 8 < n) {
        PyErr_SetString(PyExc_IndexError, "walk(): positions out of range");
        goto done;
    }
    const double *lens = (const double *)bl.buf;
    const int64_t *cxs = (const int64_t *)bcx.buf;
    const int64_t *cys = (const int64_t *)bcy.buf;
    Py_ssize_t nrims = PyList_GET_SIZE(rims) / 2; /* pairs, as len(rims) >> 1 */
    Py_ssize_t end = i1 + 1, pos = i0;
    for (;;) {
        double x = lens[pos] + (rad - sqrt(omx * omx + omy * omy));
        Py_ssize_t hi = pos + 64, k;
        if (hi < end) {
            k = bisect_left(lens, x, pos + 1, hi);
            if (k == hi)
                k = bisect_left(lens, x, hi, end);
        }
        else {
            k = bisect_left(lens, x, pos + 1, end);
        }
        if (k == end)
            break;
        long long bx_ = cxs[k], by_ = cys[k];
        double ox = ux + sx * (double)(bx_ - bx);
        double oy = uy + sy * (double)(by_ - by);
        if (ox * ox + oy * oy <= r2) {
            pos = k;
            omx = ox;
            omy = oy;
            continue;
        }
        Py_ssize_t j = k - 1;
        double px, py;
        if (j != i0) {
            px = ux + sx * (double)(cxs[j] - bx);
            py = uy + sy * (double)(cys[j] - by);
        }
        else {
            px = ox0;
            py = oy0;
        }
        for (;;) { /* Pipeline._rim_walk */
            double ddx = ox - px;
            double ddy = oy - py;
            double a = ddx * ddx + ddy * ddy;
            double b = 2.0 * (px * ddx + py * ddy);
            double c = px * px + py * py - r2;
            double disc = b * b - 4.0 * a * c;
            double sq = sqrt(disc < 0.0 ? 0.0 : disc);
            double s;
            if (b >= 0.0) {
                double q = -0.5 * (b + sq);
                s = q != 0.0 ? c / q : 0.0;
            }
            else {
                if (a == 0.0) {
                    div_zero();
                    goto done;
                }
                s = 0.5 * (sq - b) / a;
            }
            if (s < 0.0)
                s = 0.0;
            else if (s > 1.0)
                s = 1.0;
            double rx = px + s * ddx;
            double ry = py + s * ddy;
            if (append_new(rims, PyFloat_FromDouble(rx)) < 0 ||
                append_new(rims, PyFloat_FromDouble(ry)) < 0)
                goto done;
            nrims++;
            ox -= rx;
            oy -= ry;
            if (ox * ox + oy * oy <= r2)
                break;
            px = py = 0.0;
        }
        ux = ox;
        uy = oy;
        bx = bx_;
        by = by_;
        if (append_new(segs, PyLong_FromLongLong(bx)) < 0 ||
            append_new(segs, PyLong_FromLongLong(by)) < 0 ||
            append_new(segs, PyFloat_FromDouble(ux)) < 0 ||
            append_new(segs, PyFloat_FromDouble(uy)) < 0 ||
            append_new(segs, PyLong_FromLongLong((long long)(j - i0))) < 0 ||
            append_new(segs, PyLong_FromLongLong((long long)nrims)) < 0)
            goto done;
        pos = k;
        omx = ux;
        omy = uy;
    }
    result = Py_BuildValue("(ddLL)", ux, uy, bx, by);
done:
    release_bufs(views, 3);
    return result;
}

static int
floats_of(PyObject *seq, double *out, Py_ssize_t n, const char *name)
{
    PyObject *fast = PySequence_Fast(seq, name);
    if (fast == NULL)
        return -1;
    if (PySequence_Fast_GET_SIZE(fast) != n) {
        PyErr_Format(PyExc_ValueError, "%s: %zd numbers expected", name, n);
        Py_DECREF(fast);
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(fast);
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(items[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
    }
    Py_DECREF(fast);
    return 0;
}

/* The drag's rotation to the sphere vector v (the arcball's [v.z, -v.y, v.x, 0] from the
 * anchor at the centre, or the trackball's half-way normalised form), its vector part
 * turned by the frame m, times b: commit_chain's and _free_quats' common steps, in their
 * order of operations. A trackball's norm cannot be 0 for v on the unit sphere (z >= 0). */
static inline void
rotate(double vx, double vy, double vz, int trackball, const double *m, const double *b,
       double *o)
{
    double mw, mx, my;
    if (trackball) {
        double hz = vz + 1.0;
        double n = 1.0 / sqrt(vx * vx + vy * vy + hz * hz);
        mw = hz * n;
        mx = -vy * n;
        my = vx * n;
    }
    else {
        mw = vz;
        mx = -vy;
        my = vx;
    }
    double wx = m[0] * mx + m[1] * my;
    double wy = m[3] * mx + m[4] * my;
    double wz = m[6] * mx + m[7] * my;
    double bw = b[0], bx = b[1], by = b[2], bz = b[3];
    o[0] = mw * bw - wx * bx - wy * by - wz * bz;
    o[1] = mw * bx + bw * wx + wy * bz - wz * by;
    o[2] = mw * by + bw * wy + wz * bx - wx * bz;
    o[3] = mw * bz + bw * wz + wx * by - wy * bx;
}

/* The loop of batch.commit_chain: commit(rims, b, m9, radius, hyper, trackball, eye)
 * -> (bs, b, m9); see there. */
static PyObject *
native_commit(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 7) {
        PyErr_Format(PyExc_TypeError, "commit() takes 7 arguments (%zd given)", nargs);
        return NULL;
    }
    double bq[4], m[9], radius;
    if (floats_of(args[1], bq, 4, "b") < 0 || floats_of(args[2], m, 9, "m9") < 0 ||
        arg_double(args[3], &radius) < 0)
        return NULL;
    int hyper = PyObject_IsTrue(args[4]), trackball = PyObject_IsTrue(args[5]),
        eye = PyObject_IsTrue(args[6]);
    if (hyper < 0 || trackball < 0 || eye < 0)
        return NULL;
    PyObject *rims = PySequence_Fast(args[0], "rims must be a sequence");
    if (rims == NULL)
        return NULL;
    Py_ssize_t nr = PySequence_Fast_GET_SIZE(rims);
    if (nr % 2) {
        PyErr_SetString(PyExc_ValueError, "rims: an even count of numbers expected");
        Py_DECREF(rims);
        return NULL;
    }
    PyObject **items = PySequence_Fast_ITEMS(rims);
    Py_ssize_t per = eye ? 13 : 4;
    PyObject *bs = PyList_New((nr / 2) * per);
    if (bs == NULL) {
        Py_DECREF(rims);
        return NULL;
    }
    double bw = bq[0], bx = bq[1], by = bq[2], bz = bq[3];
    double r2 = radius * radius;
    Py_ssize_t w = 0;
    for (Py_ssize_t i = 0; i < nr; i += 2) {
        double rx = PyFloat_AsDouble(items[i]), ry = PyFloat_AsDouble(items[i + 1]);
        if ((rx == -1.0 || ry == -1.0) && PyErr_Occurred())
            goto fail;
        double vx, vy, vz;
        if (hyper) { /* sphere.sphere_point(rx, ry, radius, True) */
            double rho2 = rx * rx + ry * ry;
            double z = rho2 <= 0.5 * r2 ? sqrt(r2 - rho2) : 0.5 * r2 / sqrt(rho2);
            if (!(rho2 <= 0.5 * r2) && sqrt(rho2) == 0.0) {
                div_zero();
                goto fail;
            }
            double n = sqrt(rho2 + z * z);
            if (n == 0.0) {
                div_zero();
                goto fail;
            }
            vx = rx / n;
            vy = ry / n;
            vz = z / n;
        }
        else {
            double d = sqrt(rx * rx + ry * ry);
            if (d == 0.0) {
                div_zero();
                goto fail;
            }
            double rr = 1.0 / d;
            vx = rx * rr;
            vy = ry * rr;
            vz = 0.0;
        }
        double bnow[4] = {bw, bx, by, bz}, qq[4];
        rotate(vx, vy, vz, trackball, m, bnow, qq);
        double qw = qq[0], qx = qq[1], qy = qq[2], qz = qq[3];
        double d = sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
        if (d == 0.0) {
            div_zero();
            goto fail;
        }
        double n = 1.0 / d;
        bw = qw * n;
        bx = qx * n;
        by = qy * n;
        bz = qz * n;
        double row[13] = {bw, bx, by, bz};
        if (eye) { /* manipulator._matrix((bw, bx, by, bz), -1.0) */
            double s = -1.0;
            m[0] = s * (1.0 - 2.0 * (by * by + bz * bz));
            m[1] = s * (2.0 * (bx * by - bw * bz));
            m[2] = s * (2.0 * (bx * bz + bw * by));
            m[3] = s * (2.0 * (bx * by + bw * bz));
            m[4] = s * (1.0 - 2.0 * (bx * bx + bz * bz));
            m[5] = s * (2.0 * (by * bz - bw * bx));
            m[6] = s * (2.0 * (bx * bz - bw * by));
            m[7] = s * (2.0 * (by * bz + bw * bx));
            m[8] = s * (1.0 - 2.0 * (bx * bx + by * by));
            memcpy(row + 4, m, sizeof m);
        }
        for (Py_ssize_t c = 0; c < per; c++) {
            PyObject *o = PyFloat_FromDouble(row[c]);
            if (o == NULL)
                goto fail;
            PyList_SET_ITEM(bs, w++, o);
        }
    }
    Py_DECREF(rims);
    double bq2[4] = {bw, bx, by, bz};
    PyObject *tb = floats_tuple(&PyTuple_Type, bq2, 4), *tm = floats_tuple(&PyTuple_Type, m, 9);
    if (tb == NULL || tm == NULL) {
        Py_XDECREF(tb);
        Py_XDECREF(tm);
        Py_DECREF(bs);
        return NULL;
    }
    return Py_BuildValue("(NNN)", bs, tb, tm);
fail:
    /* the list's unfilled slots are NULL, which list_dealloc allows */
    Py_DECREF(rims);
    Py_DECREF(bs);
    return NULL;
}

/* numpy's maximum(x, 0.0): x when x >= 0 or x is nan */
static inline double
max0(double x)
{
    return (x >= 0.0 || isnan(x)) ? x : 0.0;
}

/* The loop of batch._free_group (its numpy passes, `_free_quats` and `_qmul_into`, one
 * reading at a time in their order of operations):
 * rotations(q, cx, cy, moving, segs, bl, jobs, hyper, trackball, eye, r2, inv_r, sx, sy, m0).
 * jobs: int64 (nj, 6), a job's rows r0..r1, its span i0..i1 of the chunk, how many
 * segments (6 numbers each in segs) and b entries (4, or 13 for the eye, in bl) it has. */
static PyObject *
native_rotations(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 15) {
        PyErr_Format(PyExc_TypeError, "rotations() takes 15 arguments (%zd given)", nargs);
        return NULL;
    }
    double r2, inv_r, sx, sy, m0[9] = {0};
    int hyper = PyObject_IsTrue(args[7]), trackball = PyObject_IsTrue(args[8]),
        eye = PyObject_IsTrue(args[9]);
    if (hyper < 0 || trackball < 0 || eye < 0 || arg_double(args[10], &r2) ||
        arg_double(args[11], &inv_r) || arg_double(args[12], &sx) || arg_double(args[13], &sy))
        return NULL;
    if (!eye && floats_of(args[14], m0, 9, "m0") < 0)
        return NULL;
    static const char *const rot_names[] = {"q", "cx", "cy", "moving", "segs", "bl", "jobs"};
    Py_buffer views[7];
    PyObject *result = NULL;
    if (get_bufs(args, views, "Dqq?ddq", rot_names, 7) < 0)
        return NULL;
    Py_buffer bq = views[0], bcx = views[1], bcy = views[2], bmv = views[3], bsg = views[4],
              bbl = views[5], bjb = views[6];
    {
        double *q = (double *)bq.buf;
        const int64_t *cx = (const int64_t *)bcx.buf, *cy = (const int64_t *)bcy.buf;
        const char *moving = (const char *)bmv.buf;
        const double *segs = (const double *)bsg.buf, *bl = (const double *)bbl.buf;
        const int64_t *jobs = (const int64_t *)bjb.buf;
        Py_ssize_t nq = bq.len / 32, ncx = bcx.len / 8, nmv = bmv.len;
        Py_ssize_t nsg = bsg.len / 48, w = eye ? 13 : 4, nbl = bbl.len / (8 * w);
        Py_ssize_t nj = bjb.len / 48;
        if (bcy.len / 8 < ncx || nmv + 1 > ncx) {
            PyErr_SetString(PyExc_ValueError, "rotations(): cx, cy and moving disagree");
            goto done;
        }
        double half = 0.5 * r2;
        Py_ssize_t soff = 0, boff = 0;
        for (Py_ssize_t j = 0; j < nj; j++) {
            const int64_t *jb = jobs + 6 * j;
            int64_t r0 = jb[0], r1 = jb[1], i0 = jb[2], i1 = jb[3], ns = jb[4], nb = jb[5];
            if (r0 < 0 || r1 < r0 || r1 > nq || i0 < 0 || i1 < i0 || i1 > nmv || ns < 1 ||
                soff + ns > nsg || nb < 1 || boff + nb > nbl) {
                PyErr_Format(PyExc_ValueError, "rotations(): job %zd out of range", j);
                goto done;
            }
            int64_t row = r0;
            for (int64_t s = 0; s < ns; s++) {
                const double *sg = segs + 6 * (soff + s);
                int64_t start = i0 + (int64_t)sg[4];
                int64_t end = s + 1 < ns ? i0 + (int64_t)sg[6 + 4] : i1;
                int64_t e = (int64_t)sg[5];
                if (start < i0 || end > i1 || start > end || e < 0 || e >= nb) {
                    PyErr_Format(PyExc_ValueError, "rotations(): job %zd's segment %lld is "
                                 "out of range", j, (long long)s);
                    goto done;
                }
                const double *be = bl + w * (boff + e);
                const double *m = eye ? be + 4 : m0;
                double ax = sg[0], ay = sg[1], ux = sg[2], uy = sg[3];
                for (int64_t k = start; k < end; k++) {
                    if (!moving[k])
                        continue;
                    if (row >= r1) {
                        PyErr_Format(PyExc_ValueError, "rotations(): job %zd has more "
                                     "moving readings than rows", j);
                        goto done;
                    }
                    double ox = ((double)cx[k + 1] - ax) * sx + ux;
                    double oy = ((double)cy[k + 1] - ay) * sy + uy;
                    double rho2 = ox * ox + oy * oy;
                    double vx, vy, vz;
                    if (hyper) {
                        double z = rho2 <= half ? sqrt(max0(r2 - rho2)) : half / sqrt(rho2);
                        double nn = 1.0 / sqrt(z * z + rho2);
                        vx = ox * nn;
                        vy = oy * nn;
                        vz = z * nn;
                    }
                    else {
                        vx = ox * inv_r;
                        vy = oy * inv_r;
                        vz = sqrt(r2 - rho2) * inv_r;
                    }
                    rotate(vx, vy, vz, trackball, m, be, q + 4 * row++);
                }
            }
            if (row != r1) {
                PyErr_Format(PyExc_ValueError, "rotations(): job %zd has %lld rows for %lld "
                             "moving readings", j, (long long)(r1 - r0), (long long)(row - r0));
                goto done;
            }
            soff += ns;
            boff += nb;
        }
        if (soff != nsg || boff != nbl) {
            PyErr_SetString(PyExc_ValueError, "rotations(): segs or bl longer than the jobs");
            goto done;
        }
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_bufs(views, 7);
    return result;
}

/* ----- new_pose ------------------------------------------------------------------- */

static PyTypeObject *pose_type;
static const char *const pose_slots[] = {"seq", "t_ns", "device_id", "target", "rbt"};
static Py_ssize_t pose_off[5];

/* setup_pose(Pose): the type new_pose builds (once, at import) */
static PyObject *
native_setup_pose(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 1 || !PyType_Check(args[0])) {
        PyErr_SetString(PyExc_TypeError, "setup_pose(Pose) takes one type");
        return NULL;
    }
    if (slot_offsets((PyTypeObject *)args[0], pose_slots, 5, pose_off) < 0)
        return NULL;
    Py_INCREF(args[0]);
    Py_XSETREF(pose_type, (PyTypeObject *)args[0]);
    Py_RETURN_NONE;
}

/* new_pose(seq, t_ns, device_id, target, rbt): pose.new_pose, the same object */
static PyObject *
native_new_pose(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 5) {
        PyErr_Format(PyExc_TypeError, "new_pose() takes 5 arguments (%zd given)", nargs);
        return NULL;
    }
    if (pose_type == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "new_pose(): setup_pose() was not called");
        return NULL;
    }
    PyObject *values[5];
    for (int i = 0; i < 5; i++) {
        values[i] = args[i];
        Py_INCREF(values[i]);
    }
    return new_slotted(pose_type, pose_off, 5, values);
}

static PyMethodDef methods[] = {
    {"walk", (PyCFunction)(void (*)(void))native_walk, METH_FASTCALL,
     "The crossing search and rim walk of batch._crossings (batch._walk's loop)."},
    {"commit", (PyCFunction)(void (*)(void))native_commit, METH_FASTCALL,
     "The commits of batch.commit_chain: commit(rims, b, m9, radius, hyper, trackball, eye)."},
    {"rotations", (PyCFunction)(void (*)(void))native_rotations, METH_FASTCALL,
     "The free drags' rotations of batch._free_group, into q."},
    {"setup_pose", (PyCFunction)(void (*)(void))native_setup_pose, METH_FASTCALL,
     "setup_pose(Pose): the type new_pose builds."},
    {"new_pose", (PyCFunction)(void (*)(void))native_new_pose, METH_FASTCALL,
     "new_pose(seq, t_ns, device_id, target, rbt): pose.new_pose, in C."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "trackballd.controller._native",
    "The batch path's sequential loops in C, and new_pose (see controller/_native.c).", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC
PyInit__native(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "VERSION", NATIVE_VERSION) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
