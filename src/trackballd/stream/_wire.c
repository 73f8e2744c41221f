/* The stream's per-pose steps in C, each the Python beside it with the same checks and
 * the same values; the Python stays as the fallback (no compiler, TRACKBALLD_NATIVE=0)
 * and as the oracle (tests/stream/test_wire_native.py).
 *
 * - `lone_pose(conn, data, n)`, the client's decode: protocol.ClientConnection.lone_pose
 *   (the pose when data[:n] is one whole, well-formed POSE frame and the connection holds
 *   nothing back; else None), the Pose, its RigTForm and Quat built as new_pose and
 *   tuple.__new__ build them.
 * - `publisher(...)`, the publisher's: a method that stands in for
 *   PoseServer.publish_pose_now, the lock, the closed check and the usual case (a known
 *   device, every client one that takes the frame in a write of its own) in C, any other
 *   case handed, unchanged, to the Python method.
 *
 * Why C: at 1 kHz each side wakes with its caches cold, and the bytecodes and Python
 * calls of these steps were measurable in the stream's latency against a bare socket
 * relay's (docs/performance.md, the live path's seventh and eighth rounds). */

#include "../_cext.h"
#include <errno.h>
#include <limits.h>
#include <unistd.h>
#include <stdint.h>
#include <string.h>

#define WIRE_VERSION 2
#define FRAME_SIZE 80
#define SYNC 0xB7
#define POSE_TYPE 0x02
#define POSE_LEN 76

static PyTypeObject *pose_type, *rigtform_type, *quat_type;
enum { P_SEQ, P_T, P_DEV, P_TARGET, P_RBT, P_N }; /* Pose's slots, new_pose's order */
static const char *const pose_slots[P_N] = {"seq", "t_ns", "device_id", "target", "rbt"};
static Py_ssize_t pose_off[P_N];
static PyObject *s_opened, *s_buf, *s_devices;

static uint64_t
le64(const unsigned char *p)
{
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--)
        v = (v << 8) | p[i];
    return v;
}

static double
le_double(const unsigned char *p)
{
    uint64_t v = le64(p);
    double d;
    memcpy(&d, &v, sizeof d);
    return d;
}

/* setup(Pose, RigTForm, Quat): the types lone_pose builds (once, at import) */
static PyObject *
wire_setup(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 3 || !PyType_Check(args[0]) || !PyType_Check(args[1]) ||
        !PyType_Check(args[2])) {
        PyErr_SetString(PyExc_TypeError, "setup(Pose, RigTForm, Quat) takes three types");
        return NULL;
    }
    if (!PyType_IsSubtype((PyTypeObject *)args[1], &PyTuple_Type) ||
        !PyType_IsSubtype((PyTypeObject *)args[2], &PyTuple_Type)) {
        PyErr_SetString(PyExc_TypeError, "setup(): RigTForm and Quat must be tuple types");
        return NULL;
    }
    if (slot_offsets((PyTypeObject *)args[0], pose_slots, P_N, pose_off) < 0)
        return NULL;
    for (int i = 0; i < 3; i++)
        Py_INCREF(args[i]);
    Py_XSETREF(pose_type, (PyTypeObject *)args[0]);
    Py_XSETREF(rigtform_type, (PyTypeObject *)args[1]);
    Py_XSETREF(quat_type, (PyTypeObject *)args[2]);
    Py_RETURN_NONE;
}

static PyObject *
wire_lone_pose(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 3) {
        PyErr_Format(PyExc_TypeError, "lone_pose() takes 3 arguments (%zd given)", nargs);
        return NULL;
    }
    if (pose_type == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "lone_pose(): setup() was not called");
        return NULL;
    }
    PyObject *conn = args[0];
    Py_ssize_t n = PyNumber_AsSsize_t(args[2], PyExc_OverflowError);
    if (n == -1 && PyErr_Occurred())
        return NULL;
    if (n != FRAME_SIZE)
        Py_RETURN_NONE;
    PyObject *held = PyObject_GetAttr(conn, s_buf);
    if (held == NULL)
        return NULL;
    int busy = PyObject_IsTrue(held);
    Py_DECREF(held);
    if (busy != 0)
        return busy < 0 ? NULL : (Py_INCREF(Py_None), Py_None);
    Py_buffer view;
    if (PyObject_GetBuffer(args[1], &view, PyBUF_SIMPLE) < 0)
        return NULL;
    PyObject *result = NULL, *name = NULL;
    if (view.len < FRAME_SIZE) {
        PyErr_SetString(PyExc_ValueError, "lone_pose(): fewer than 80 bytes in data");
        goto done;
    }
    unsigned char b[FRAME_SIZE];
    memcpy(b, view.buf, FRAME_SIZE);
    if (b[1] != POSE_TYPE)
        goto none;
    PyObject *opened = PyObject_GetAttr(conn, s_opened);
    if (opened == NULL)
        goto done;
    int is_open = PyObject_IsTrue(opened);
    Py_DECREF(opened);
    if (is_open < 0)
        goto done;
    unsigned length = (unsigned)b[2] | ((unsigned)b[3] << 8);
    unsigned dev = (unsigned)b[20] | ((unsigned)b[21] << 8);
    if (!is_open || b[0] != SYNC || length != POSE_LEN)
        goto none;
    PyObject *devices = PyObject_GetAttr(conn, s_devices);
    if (devices == NULL)
        goto done;
    PyObject *key = PyLong_FromUnsignedLong(dev);
    if (key == NULL) {
        Py_DECREF(devices);
        goto done;
    }
    name = PyDict_Check(devices) ? PyDict_GetItemWithError(devices, key) : NULL;
    Py_XINCREF(name);
    Py_DECREF(key);
    Py_DECREF(devices);
    if (name == NULL) {
        if (!PyErr_Occurred())
            goto none;
        goto done;
    }
    double v[7];
    for (int i = 0; i < 7; i++)
        v[i] = le_double(b + 24 + 8 * i);
    PyObject *t = floats_tuple(&PyTuple_Type, v, 3);
    PyObject *q = floats_tuple(quat_type, v + 3, 4);
    PyObject *rbt = NULL;
    if (t != NULL && q != NULL) {
        rbt = rigtform_type->tp_alloc(rigtform_type, 2);
        if (rbt != NULL) {
            PyTuple_SET_ITEM(rbt, 0, t);
            PyTuple_SET_ITEM(rbt, 1, q);
            t = q = NULL;
        }
    }
    Py_XDECREF(t);
    Py_XDECREF(q);
    if (rbt == NULL)
        goto done;
    unsigned target = (unsigned)b[22] | ((unsigned)b[23] << 8);
    Py_INCREF(name);
    PyObject *values[P_N] = {PyLong_FromUnsignedLongLong(le64(b + 4)),
                             PyLong_FromLongLong((long long)le64(b + 12)), name,
                             PyLong_FromUnsignedLong(target), rbt};
    result = new_slotted(pose_type, pose_off, P_N, values); /* as new_pose builds it */
    goto done;
none: /* not a lone, good POSE frame: receive_data decodes it, or says what is wrong */
    result = Py_None;
    Py_INCREF(result);
done:
    Py_XDECREF(name);
    PyBuffer_Release(&view);
    return result;
}

/* ----- the publisher: PoseServer.publish_pose_now's usual case ----------------------- */

/* The server's _Client slots publish_pose_now reads and writes (by offset: _cext.h) */
enum {
    C_PENDING, C_RELIABLE, C_HEARTBEAT, C_FILTERED, C_PAUSED, C_CLOSING, C_SPILL,
    C_MIN_INTERVAL, C_FD, C_FRAMES_SENT, C_SUPERSEDED, C_N
};
static const char *const client_slots[C_N] = {
    "pending", "reliable", "heartbeat", "filtered", "paused", "closing", "spill",
    "min_interval", "fd", "frames_sent", "superseded",
};
static Py_ssize_t client_off[C_N];
static PyTypeObject *client_type;
static PyObject *py_publish; /* the Python PoseServer.publish_pose_now */
static PyObject *one, *zero;
static PyObject *s_lock, *s_closed, *s_acquire, *s_release;
static PyObject *s_dev_id, *s_dev_idx, *s_open, *s_last_pose, *s_last_target, *s_last_seq,
    *s_published, *s_dirty;

static void
put_le(unsigned char *p, uint64_t v, int n)
{
    for (int i = 0; i < n; i++, v >>= 8)
        p[i] = (unsigned char)v;
}

/* An exact int in [lo, hi] (as struct's format checks it), else -1 and no error set:
 * the Python path then packs it, or raises the error that says why. */
static int
exact_int(PyObject *o, long long lo, unsigned long long hi, uint64_t *out)
{
    if (o == NULL || !PyLong_CheckExact(o))
        return -1;
    int overflow;
    long long v = PyLong_AsLongLongAndOverflow(o, &overflow);
    if (overflow > 0 && lo >= 0) { /* above LLONG_MAX: a Q may still hold it */
        unsigned long long u = PyLong_AsUnsignedLongLong(o);
        if (u == (unsigned long long)-1 && PyErr_Occurred()) {
            PyErr_Clear();
            return -1;
        }
        if (u > hi)
            return -1;
        *out = u;
        return 0;
    }
    if (overflow || (v == -1 && PyErr_Occurred())) {
        PyErr_Clear();
        return -1;
    }
    if (v < lo || (v >= 0 && (unsigned long long)v > hi))
        return -1;
    *out = (uint64_t)v;
    return 0;
}

/* `n` exact floats of a plain tuple (or a subclass that iterates as one), else -1 */
static int
tuple_doubles(PyObject *t, Py_ssize_t n, unsigned char *out)
{
    if (t == NULL || !PyTuple_Check(t) || PyTuple_GET_SIZE(t) != n ||
        Py_TYPE(t)->tp_iter != PyTuple_Type.tp_iter)
        return -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyTuple_GET_ITEM(t, i);
        if (!PyFloat_CheckExact(f))
            return -1;
        double d = PyFloat_AS_DOUBLE(f);
        uint64_t v;
        memcpy(&v, &d, sizeof v);
        put_le(out + 8 * i, v, 8);
    }
    return 0;
}

/* 1: the client takes the frame in a write of its own (publish_pose_now's inline test);
 * 0: it does not (offer and write_now); -1: an error */
static int
usual_client(PyObject *c)
{
    if (!Py_IS_TYPE(c, client_type))
        return 0;
    static const int falsy[] = {C_PENDING, C_RELIABLE, C_FILTERED, C_PAUSED,
                                C_CLOSING, C_SPILL,    C_MIN_INTERVAL};
    for (size_t i = 0; i < sizeof falsy / sizeof falsy[0]; i++) {
        PyObject *v = SLOT(c, client_off[falsy[i]]);
        if (v == NULL)
            return 0;
        int t = PyObject_IsTrue(v);
        if (t != 0)
            return t < 0 ? -1 : 0;
    }
    PyObject *hb = SLOT(c, client_off[C_HEARTBEAT]), *fd = SLOT(c, client_off[C_FD]);
    uint64_t ignored;
    if (hb != Py_None || exact_int(fd, 0, INT_MAX, &ignored) < 0)
        return 0;
    return SLOT(c, client_off[C_FRAMES_SENT]) != NULL &&
           SLOT(c, client_off[C_SUPERSEDED]) != NULL;
}

/* slot += by (a new int: the slot's own is shared) */
static int
add_to_slot(PyObject *obj, Py_ssize_t off, PyObject *by)
{
    PyObject *sum = PyNumber_Add(SLOT(obj, off), by);
    if (sum == NULL)
        return -1;
    Py_SETREF(SLOT(obj, off), sum);
    return 0;
}

/* publish_pose_now's usual case under its lock: 1 done, 0 not the usual case (nothing
 * changed), -1 an error */
static int
usual_publish(PyObject *server, PyObject *pose, PyObject *sup)
{
    if (!Py_IS_TYPE(pose, pose_type) || !PyLong_CheckExact(sup))
        return 0;
    PyObject *seq = SLOT(pose, pose_off[P_SEQ]), *target = SLOT(pose, pose_off[P_TARGET]);
    PyObject *rbt = SLOT(pose, pose_off[P_RBT]);
    unsigned char b[FRAME_SIZE];
    uint64_t u_seq, u_t, u_target, u_idx;
    b[0] = SYNC;
    b[1] = POSE_TYPE;
    put_le(b + 2, POSE_LEN, 2);
    if (exact_int(seq, 0, UINT64_MAX, &u_seq) < 0 ||
        exact_int(SLOT(pose, pose_off[P_T]), LLONG_MIN, LLONG_MAX, &u_t) < 0 ||
        exact_int(target, 0, 0xFFFF, &u_target) < 0 || rbt == NULL || !PyTuple_Check(rbt) ||
        PyTuple_GET_SIZE(rbt) != 2 || Py_TYPE(rbt)->tp_iter != PyTuple_Type.tp_iter ||
        tuple_doubles(PyTuple_GET_ITEM(rbt, 0), 3, b + 24) < 0 ||
        tuple_doubles(PyTuple_GET_ITEM(rbt, 1), 4, b + 48) < 0)
        return 0;
    put_le(b + 4, u_seq, 8);
    put_le(b + 12, u_t, 8);
    put_le(b + 22, u_target, 2);

    int result = -1;
    PyObject *open = NULL, *frame = NULL, *last = NULL, *v;
    PyObject *held_seq = NULL, *held_target = NULL;
    /* the device: only the one the last publish named (the Python caches a new one) */
    if ((v = PyObject_GetAttr(server, s_dev_id)) == NULL)
        return -1;
    int same = v == SLOT(pose, pose_off[P_DEV]);
    Py_DECREF(v);
    if (!same)
        return 0;
    if ((v = PyObject_GetAttr(server, s_dev_idx)) == NULL)
        return -1;
    int idx_ok = exact_int(v, 0, 0xFFFF, &u_idx);
    Py_DECREF(v);
    if (idx_ok < 0)
        return 0;
    put_le(b + 20, u_idx, 2);

    if ((open = PyObject_GetAttr(server, s_open)) == NULL)
        return -1;
    if ((last = PyObject_GetAttr(server, s_last_pose)) == NULL)
        goto done;
    if (!PyList_CheckExact(open) || !PyDict_CheckExact(last))
        goto not_usual;
    for (Py_ssize_t i = 0; i < PyList_GET_SIZE(open); i++) {
        int u = usual_client(PyList_GET_ITEM(open, i));
        if (u < 0)
            goto done;
        if (u == 0)
            goto not_usual;
    }
    /* every client usual: from here on it is publish_pose_now's inline path, in order;
     * seq and target held (their pose's, read after the writes and _dirty's Python) */
    held_seq = Py_NewRef(seq);
    held_target = Py_NewRef(target);
    if ((frame = PyBytes_FromStringAndSize((const char *)b, FRAME_SIZE)) == NULL)
        goto done;
    int any_sup = PyObject_IsTrue(sup);
    for (Py_ssize_t i = 0; i < PyList_GET_SIZE(open); i++) {
        PyObject *c = PyList_GET_ITEM(open, i);
        uint64_t u_fd; /* checked above; read again as the Python reads it at its write */
        int fd = exact_int(SLOT(c, client_off[C_FD]), 0, INT_MAX, &u_fd) < 0 ? -1 : (int)u_fd;
        ssize_t n;
        for (;;) {
            Py_BEGIN_ALLOW_THREADS
            n = write(fd, b, FRAME_SIZE);
            Py_END_ALLOW_THREADS
            if (n >= 0 || errno != EINTR)
                break;
            if (PyErr_CheckSignals() < 0) /* as os.write: a handler's exception */
                goto done;
        }
        if (n < 0)
            n = 0; /* EAGAIN, or a dead peer: the loop's write of the tail finds out */
        Py_INCREF(c); /* _dirty below runs Python */
        int err = (any_sup && add_to_slot(c, client_off[C_SUPERSEDED], sup) < 0) ||
                  add_to_slot(c, client_off[C_FRAMES_SENT], one) < 0;
        if (!err && n < FRAME_SIZE) {
            PyObject *tail = PyBytes_FromStringAndSize((const char *)b + n, FRAME_SIZE - n);
            err = tail == NULL;
            if (!err) {
                Py_SETREF(SLOT(c, client_off[C_SPILL]), tail);
                PyObject *r = PyObject_CallMethodNoArgs(server, s_dirty);
                err = r == NULL;
                Py_XDECREF(r);
            }
        }
        Py_DECREF(c);
        if (err)
            goto done;
    }
    /* the bookkeeping after the writes */
    if ((v = PyObject_GetAttr(server, s_last_target)) == NULL)
        goto done;
    int moved = PyObject_RichCompareBool(target, v, Py_NE);
    Py_DECREF(v);
    if (moved < 0)
        goto done;
    if (moved) {
        if (PyDict_DelItem(last, target) < 0) {
            if (!PyErr_ExceptionMatches(PyExc_KeyError))
                goto done;
            PyErr_Clear();
        }
        if (PyObject_SetAttr(server, s_last_target, target) < 0)
            goto done;
    }
    if (PyDict_SetItem(last, target, frame) < 0 ||
        PyObject_SetAttr(server, s_last_seq, seq) < 0)
        goto done;
    if ((v = PyObject_GetAttr(server, s_published)) == NULL)
        goto done;
    PyObject *count = PyNumber_Add(v, one);
    Py_DECREF(v);
    if (count == NULL)
        goto done;
    int set = PyObject_SetAttr(server, s_published, count);
    Py_DECREF(count);
    if (set == 0)
        result = 1;
    goto done;
not_usual:
    result = 0;
done:
    Py_XDECREF(frame);
    Py_XDECREF(held_seq);
    Py_XDECREF(held_target);
    Py_XDECREF(last);
    Py_XDECREF(open);
    return result;
}

/* The Python publish_pose_now (the fallback), called with the same arguments */
static PyObject *
python_publish(PyObject *server, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames)
{
    PyObject *all[8];
    Py_ssize_t total = nargs + (kwnames == NULL ? 0 : PyTuple_GET_SIZE(kwnames));
    if (total > 7) {
        PyErr_SetString(PyExc_TypeError, "publish_pose_now() takes at most 2 arguments");
        return NULL;
    }
    all[0] = server;
    memcpy(all + 1, args, (size_t)total * sizeof *args);
    return PyObject_Vectorcall(py_publish, all, (size_t)nargs + 1, kwnames);
}

/* PoseServer.publish_pose_now(pose, superseded=0), as a method: the lock, the closed
 * check, then the usual case here or the Python method (the lock is an RLock) */
static PyObject *
server_publish_pose_now(PyObject *server, PyObject *const *args, Py_ssize_t nargs,
                        PyObject *kwnames)
{
    if (kwnames != NULL || nargs < 1 || nargs > 2)
        return python_publish(server, args, nargs, kwnames); /* it says what is wrong */
    PyObject *lock = PyObject_GetAttr(server, s_lock);
    if (lock == NULL)
        return NULL;
    PyObject *r = PyObject_CallMethodNoArgs(lock, s_acquire);
    if (r == NULL) {
        Py_DECREF(lock);
        return NULL;
    }
    Py_DECREF(r);
    PyObject *result = NULL;
    PyObject *closed = PyObject_GetAttr(server, s_closed);
    int shut = closed == NULL ? -1 : PyObject_IsTrue(closed);
    Py_XDECREF(closed);
    int done = shut != 0 ? shut : usual_publish(server, args[0], nargs == 2 ? args[1] : zero);
    if (done > 0) {
        result = Py_None;
        Py_INCREF(result);
    } else if (done == 0) {
        result = python_publish(server, args, nargs, NULL);
    }
    /* released on every path, the call's own error (if any) kept */
    PyObject *et, *ev, *tb;
    PyErr_Fetch(&et, &ev, &tb);
    r = PyObject_CallMethodNoArgs(lock, s_release);
    Py_DECREF(lock);
    if (r == NULL) {
        if (et != NULL) {
            PyErr_Clear();
            PyErr_Restore(et, ev, tb);
        }
        Py_XDECREF(result);
        return NULL;
    }
    Py_DECREF(r);
    PyErr_Restore(et, ev, tb);
    return result;
}

static PyMethodDef publish_def = {
    "publish_pose_now", (PyCFunction)(void (*)(void))server_publish_pose_now,
    METH_FASTCALL | METH_KEYWORDS,
    "publish_pose_now(pose, superseded=0): publish_now([(pose, superseded)]); the usual "
    "case (a known device, every client one that takes the frame in a write of its own) "
    "in C (stream/_wire.c), any other in the Python method."};

/* publisher(PoseServer, _Client, PoseServer.publish_pose_now): the C method that
 * stands in for that Python one, which stays its fallback (once, at import) */
static PyObject *
wire_publisher(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 3 || !PyType_Check(args[0]) || !PyType_Check(args[1]) ||
        !PyCallable_Check(args[2])) {
        PyErr_SetString(PyExc_TypeError,
                        "publisher(Server, Client, publish_pose_now) takes two types and the "
                        "Python method");
        return NULL;
    }
    if (pose_type == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "publisher(): setup() was not called");
        return NULL;
    }
    if (slot_offsets((PyTypeObject *)args[1], client_slots, C_N, client_off) < 0)
        return NULL;
    Py_INCREF(args[1]);
    Py_XSETREF(client_type, (PyTypeObject *)args[1]);
    Py_INCREF(args[2]);
    Py_XSETREF(py_publish, args[2]);
    return PyDescr_NewMethod((PyTypeObject *)args[0], &publish_def);
}

static PyMethodDef methods[] = {
    {"setup", (PyCFunction)(void (*)(void))wire_setup, METH_FASTCALL,
     "setup(Pose, RigTForm, Quat): the types lone_pose builds."},
    {"lone_pose", (PyCFunction)(void (*)(void))wire_lone_pose, METH_FASTCALL,
     "lone_pose(conn, data, n): protocol.ClientConnection.lone_pose, in C."},
    {"publisher", (PyCFunction)(void (*)(void))wire_publisher, METH_FASTCALL,
     "publisher(PoseServer, _Client, PoseServer.publish_pose_now): that method in C."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "trackballd.stream._wire",
    "The stream's per-pose steps in C: the client's decode, the publisher's usual write.",
    -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC
PyInit__wire(void)
{
    static const struct {
        PyObject **name;
        const char *text;
    } strings[] = {
        {&s_opened, "opened"},
        {&s_buf, "_buf"},
        {&s_devices, "devices"},
        {&s_lock, "_lock"},
        {&s_closed, "_closed"},
        {&s_acquire, "acquire"},
        {&s_release, "release"},
        {&s_dev_id, "_dev_id"},
        {&s_dev_idx, "_dev_idx"},
        {&s_open, "_open"},
        {&s_last_pose, "_last_pose"},
        {&s_last_target, "_last_target"},
        {&s_last_seq, "_last_seq"},
        {&s_published, "published"},
        {&s_dirty, "_dirty"},
    };
    for (size_t i = 0; i < sizeof strings / sizeof strings[0]; i++)
        if ((*strings[i].name = PyUnicode_InternFromString(strings[i].text)) == NULL)
            return NULL;
    if ((one = PyLong_FromLong(1)) == NULL || (zero = PyLong_FromLong(0)) == NULL)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "VERSION", WIRE_VERSION) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
