/* The stream client's per-pose decode in C: `lone_pose(conn, data, n)` is
 * protocol.ClientConnection.lone_pose (the pose when data[:n] is one whole, well-formed
 * POSE frame and the connection holds nothing back; else None), with the same checks and
 * the same values: the Pose, its RigTForm and Quat built as new_pose and tuple.__new__
 * build them. The Python method stays as the fallback (no compiler, TRACKBALLD_NATIVE=0)
 * and as this function's oracle (tests/stream/test_wire_native.py).
 *
 * Why C: at 1 kHz the client wakes with its caches cold, and the ~40 bytecodes and five
 * Python calls of the decode were measurable in the stream's latency against a bare
 * socket relay's (docs/performance.md, the live path's seventh round). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#define WIRE_VERSION 1
#define FRAME_SIZE 80
#define SYNC 0xB7
#define POSE_TYPE 0x02
#define POSE_LEN 76

static PyTypeObject *pose_type, *rigtform_type, *quat_type;
static PyObject *set_seq, *set_t, *set_dev, *set_target, *set_rbt; /* Pose's slots */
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

static int
slot(PyObject *owner, const char *name, PyObject **out)
{
    PyObject *dict = PyObject_GetAttrString(owner, "__dict__");
    if (dict == NULL)
        return -1;
    PyObject *d = PyMapping_GetItemString(dict, name);
    Py_DECREF(dict);
    if (d == NULL)
        return -1;
    if (Py_TYPE(d)->tp_descr_set == NULL) {
        PyErr_Format(PyExc_TypeError, "%s is not a slot", name);
        Py_DECREF(d);
        return -1;
    }
    Py_XSETREF(*out, d);
    return 0;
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
    if (slot(args[0], "seq", &set_seq) || slot(args[0], "t_ns", &set_t) ||
        slot(args[0], "device_id", &set_dev) || slot(args[0], "target", &set_target) ||
        slot(args[0], "rbt", &set_rbt))
        return NULL;
    for (int i = 0; i < 3; i++)
        Py_INCREF(args[i]);
    Py_XSETREF(pose_type, (PyTypeObject *)args[0]);
    Py_XSETREF(rigtform_type, (PyTypeObject *)args[1]);
    Py_XSETREF(quat_type, (PyTypeObject *)args[2]);
    Py_RETURN_NONE;
}

static int
put(PyObject *descr, PyObject *obj, PyObject *value)
{
    if (value == NULL)
        return -1;
    int r = Py_TYPE(descr)->tp_descr_set(descr, obj, value);
    Py_DECREF(value);
    return r;
}

static PyObject *
floats_tuple(PyTypeObject *type, const double *v, Py_ssize_t n)
{
    PyObject *t = type->tp_alloc(type, n); /* as tuple.__new__(type, ...) allocates */
    if (t == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(v[i]);
        if (f == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, f);
    }
    return t;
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
    PyObject *p = pose_type->tp_alloc(pose_type, 0); /* object.__new__(Pose) */
    if (p == NULL) {
        Py_DECREF(rbt);
        goto done;
    }
    unsigned target = (unsigned)b[22] | ((unsigned)b[23] << 8);
    Py_INCREF(name);
    if (put(set_seq, p, PyLong_FromUnsignedLongLong(le64(b + 4))) < 0 ||
        put(set_t, p, PyLong_FromLongLong((long long)le64(b + 12))) < 0 ||
        put(set_dev, p, name) < 0 || put(set_target, p, PyLong_FromUnsignedLong(target)) < 0 ||
        put(set_rbt, p, rbt) < 0) {
        Py_DECREF(p);
        goto done;
    }
    result = p;
    goto done;
none: /* not a lone, good POSE frame: receive_data decodes it, or says what is wrong */
    result = Py_None;
    Py_INCREF(result);
done:
    Py_XDECREF(name);
    PyBuffer_Release(&view);
    return result;
}

static PyMethodDef methods[] = {
    {"setup", (PyCFunction)(void (*)(void))wire_setup, METH_FASTCALL,
     "setup(Pose, RigTForm, Quat): the types lone_pose builds."},
    {"lone_pose", (PyCFunction)(void (*)(void))wire_lone_pose, METH_FASTCALL,
     "lone_pose(conn, data, n): protocol.ClientConnection.lone_pose, in C."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "trackballd.stream._wire",
    "The stream client's per-pose decode in C (protocol.ClientConnection.lone_pose).", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC
PyInit__wire(void)
{
    s_opened = PyUnicode_InternFromString("opened");
    s_buf = PyUnicode_InternFromString("_buf");
    s_devices = PyUnicode_InternFromString("devices");
    if (s_opened == NULL || s_buf == NULL || s_devices == NULL)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "VERSION", WIRE_VERSION) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
