/* What the project's C extensions share (controller/_native.c, stream/_wire.c): one
 * header, its functions static inline, so each module stays one self-contained file. */

#ifndef TRACKBALLD_CEXT_H
#define TRACKBALLD_CEXT_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>

/* A slot read or written by its offset, as CPython's own LOAD_ATTR_SLOT does: the
 * offsets come from `slot_offsets`, the object's exact type is checked by the caller. */
#define SLOT(obj, off) (*(PyObject **)((char *)(obj) + (off)))

/* The offsets of `type`'s writable object slots `names` (a __slots__ class's, or a
 * slotted dataclass's): -1 with a TypeError when one is not such a slot. */
static inline int
slot_offsets(PyTypeObject *type, const char *const *names, int n, Py_ssize_t *out)
{
    for (int i = 0; i < n; i++) {
        /* a member descriptor read from its class is the descriptor itself */
        PyObject *d = PyObject_GetAttrString((PyObject *)type, names[i]);
        if (d == NULL)
            return -1;
        int ok = Py_IS_TYPE(d, &PyMemberDescr_Type) &&
                 ((PyMemberDescrObject *)d)->d_member->type == T_OBJECT_EX &&
                 !(((PyMemberDescrObject *)d)->d_member->flags & READONLY);
        if (ok)
            out[i] = ((PyMemberDescrObject *)d)->d_member->offset;
        Py_DECREF(d);
        if (!ok) {
            PyErr_Format(PyExc_TypeError, "%s.%s is not a writable slot", type->tp_name,
                         names[i]);
            return -1;
        }
    }
    return 0;
}

/* object.__new__(type) with its n slots set to values (references stolen, each may be
 * NULL after a failed allocation: then NULL, and every value released) */
static inline PyObject *
new_slotted(PyTypeObject *type, const Py_ssize_t *off, int n, PyObject **values)
{
    PyObject *obj = NULL;
    for (int i = 0; i < n; i++)
        if (values[i] == NULL)
            goto fail;
    if ((obj = type->tp_alloc(type, 0)) == NULL)
        goto fail;
    for (int i = 0; i < n; i++)
        SLOT(obj, off[i]) = values[i];
    return obj;
fail:
    for (int i = 0; i < n; i++)
        Py_XDECREF(values[i]);
    return NULL;
}

/* A tuple of `type` (a tuple subclass, or &PyTuple_Type) of n floats, allocated as
 * tuple.__new__(type, ...) allocates it */
static inline PyObject *
floats_tuple(PyTypeObject *type, const double *v, Py_ssize_t n)
{
    PyObject *t = type == &PyTuple_Type ? PyTuple_New(n) : type->tp_alloc(type, n);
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

#endif
