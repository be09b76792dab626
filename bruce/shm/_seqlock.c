/*
 * bruce.shm._seqlock -- the seqlock and the blocking wait of a blackboard segment, with real memory barriers.
 *
 * One segment = a header (layout in bruce/shm/layout.py, offsets mirrored below) + a payload of fixed size.
 * Writer (single):  s = seq | 1 (odd: writing); store seq = s; release fence; memcpy payload; store t_stamp,
 *                   t_mono, write_count; store-release seq = s + 1 (even: stable); store-release futex = low
 *                   32 bits of seq; seq_cst fence; if waiters > 0: FUTEX_WAKE(futex, INT_MAX) (every waiter).
 * Reader (many):    s1 = load-acquire seq; if odd retry; memcpy payload + t_stamp; acquire fence;
 *                   s2 = load seq; retry unless s1 == s2.
 * Waiter:           waiters += 1 (seq_cst); loop { f = load-acquire futex; s = load-acquire seq; if s >= k+2 and
 *                   even: done; FUTEX_WAIT(futex, f, remaining) }; waiters -= 1.
 * The fences compile to nothing extra on x86-64 (TSO) and to DMB ISH / LDAR / STLR on aarch64, which is what
 * makes the same protocol correct on ARM (a pure-Python seqlock has no barriers there).
 * The payload copies race with the writer by design (a seqlock); the sequence check discards torn copies.
 *
 * SIGBUS guard: a segment file shrunk under its mapping (ftruncate by its owner) makes every access past the new end
 * raise SIGBUS, which would kill the process. Every access of the mapping here runs under a per-thread guard: a
 * SIGBUS handler (installed once, chaining to whatever handler was there before, e.g. faulthandler) jumps back out
 * of a guarded access and the call raises bruce.shm._seqlock.Truncated instead. Faults outside a guarded access go
 * to the previous handler (or the default action). SA_NODEFER: a later fault is not blocked after the jump.
 * History ring (optional, ring_n > 0): after the latest record, ring_n slots of [u64 seq][i64 t_stamp][payload] (slot
 * size a multiple of 64). The write of record seq s (even, s = 2k) also stores it in slot (k - 1) % ring_n, under the
 * slot's own seqlock word (odd while written, then s): a reader that wakes late drains the records it missed with
 * read_slot(s) -- consistent copy or None if the slot already holds a newer record (lost: counted as a gap).
 * wait() decodes "the sequence went backwards" (a rewound or tampered segment) as its own result (-3 in C,
 * "rewound" in Python), so a waiter fails at once instead of waiting for a sequence it will never see.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <errno.h>
#include <setjmp.h>
#include <signal.h>
#include <limits.h>
#include <sched.h>
#include <stdint.h>
#include <string.h>
#include <time.h>
#ifdef __linux__
#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>
#endif

/* header offsets: must equal bruce/shm/layout.py (checked at import by the Python side) */
#define OFF_SEQ 128
#define OFF_FUTEX 136
#define OFF_T_STAMP 144
#define OFF_T_MONO 152
#define OFF_WRITE_COUNT 160
#define OFF_HEARTBEAT 168
#define OFF_WAITERS 192
#define HEADER_MIN 256
#define HELPER_VERSION 4 /* bump on any change; bruce/shm/backend.py refuses a helper of another version */

typedef struct {
    PyObject_HEAD
    Py_buffer view;
    int has_view;
    char *base;
    Py_ssize_t payload_off;
    Py_ssize_t payload_size;
    Py_ssize_t ring_off;  /* history ring: offset of slot 0, 0 if none */
    Py_ssize_t ring_n;    /* slots */
    Py_ssize_t slot_size; /* bytes per slot (16-byte slot header + payload, multiple of 64) */
    int inwait;  /* threads of this process inside wait() (GIL released): the mapping must outlive them */
    int closing; /* set by release(): waiters leave at once */
} Seqlock;

static PyObject *TruncatedError; /* bruce.shm._seqlock.Truncated */

/* the guard: the jump buffer of the access in progress in this thread (NULL: none) */
static __thread sigjmp_buf *guard_jb;
static struct sigaction prev_bus;
static int bus_installed;

static void bus_handler(int sig, siginfo_t *si, void *uc) {
    sigjmp_buf *jb = guard_jb;
    if (jb != NULL) {
        siglongjmp(*jb, 1); /* the guarded call restores guard_jb */
    }
    if (prev_bus.sa_flags & SA_SIGINFO) {
        if (prev_bus.sa_sigaction != NULL) {
            prev_bus.sa_sigaction(sig, si, uc);
            return;
        }
    } else if (prev_bus.sa_handler != SIG_DFL && prev_bus.sa_handler != SIG_IGN) {
        prev_bus.sa_handler(sig);
        return;
    }
    signal(sig, SIG_DFL); /* default action: the faulting access runs again and the process dies as it would */
}

/* install the handler unless it is ours already (faulthandler or another module may have replaced it since) */
static void install_bus_handler(void) {
    struct sigaction cur;
    if (sigaction(SIGBUS, NULL, &cur) == 0 && (cur.sa_flags & SA_SIGINFO) && cur.sa_sigaction == bus_handler)
        return;
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_sigaction = bus_handler;
    sa.sa_flags = SA_SIGINFO | SA_NODEFER | SA_ONSTACK;
    sigemptyset(&sa.sa_mask);
    if (sigaction(SIGBUS, &sa, &prev_bus) == 0) bus_installed = 1;
}

/* GUARD(cleanup): run the accesses that follow under the guard; on SIGBUS run `cleanup`, raise Truncated, return */
#define GUARD(cleanup)                                                                         \
    sigjmp_buf jb_;                                                                            \
    sigjmp_buf *prev_jb_ = guard_jb; /* nested guards (a signal handler run from wait()) */    \
    if (sigsetjmp(jb_, 0) != 0) {                                                              \
        guard_jb = prev_jb_;                                                                   \
        cleanup;                                                                               \
        PyErr_SetString(TruncatedError, "segment file shrunk under its mapping (SIGBUS caught)"); \
        return NULL;                                                                           \
    }                                                                                          \
    guard_jb = &jb_
#define UNGUARD() (guard_jb = prev_jb_)

#define U64(p, off) ((uint64_t *)((p)->base + (off)))
#define I64(p, off) ((int64_t *)((p)->base + (off)))
#define U32(p, off) ((uint32_t *)((p)->base + (off)))

static int64_t mono_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int check_open(Seqlock *self) {
    if (!self->has_view) {
        PyErr_SetString(PyExc_ValueError, "seqlock is released (segment closed)");
        return -1;
    }
    return 0;
}

static int Seqlock_init(Seqlock *self, PyObject *args, PyObject *kw) {
    PyObject *mem;
    Py_ssize_t off, size;
    Py_ssize_t ring_off = 0, ring_n = 0, slot_size = 0;
    if (!PyArg_ParseTuple(args, "Onn|nnn", &mem, &off, &size, &ring_off, &ring_n, &slot_size)) return -1;
    if (self->has_view) {
        PyBuffer_Release(&self->view);
        self->has_view = 0;
    }
    if (PyObject_GetBuffer(mem, &self->view, PyBUF_WRITABLE) < 0) return -1;
    self->has_view = 1;
    self->inwait = 0;
    self->closing = 0;
    if (off < HEADER_MIN || (off % 64) != 0 || size < 0 || off + size > self->view.len) {
        PyBuffer_Release(&self->view);
        self->has_view = 0;
        PyErr_Format(PyExc_ValueError, "bad payload offset/size %zd/%zd for a mapping of %zd bytes", off, size,
                     self->view.len);
        return -1;
    }
    self->base = (char *)self->view.buf;
    if (((uintptr_t)self->base % 64) != 0) {
        PyBuffer_Release(&self->view);
        self->has_view = 0;
        PyErr_SetString(PyExc_ValueError, "mapping is not 64-byte aligned");
        return -1;
    }
    self->payload_off = off;
    self->payload_size = size;
    if (ring_n < 0 || (ring_n > 0 && (ring_off < off + size || (ring_off % 64) != 0 || slot_size < 16 + size ||
                                      (slot_size % 64) != 0 || ring_off + ring_n * slot_size > self->view.len))) {
        PyBuffer_Release(&self->view);
        self->has_view = 0;
        PyErr_Format(PyExc_ValueError, "bad history ring %zd x %zd B at %zd for a mapping of %zd bytes", ring_n,
                     slot_size, ring_off, self->view.len);
        return -1;
    }
    self->ring_off = ring_n > 0 ? ring_off : 0;
    self->ring_n = ring_n;
    self->slot_size = slot_size;
    install_bus_handler();
    return 0;
}

static void Seqlock_dealloc(Seqlock *self) {
    if (self->has_view) PyBuffer_Release(&self->view);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static void futex_wake_all(Seqlock *self) {
#ifdef __linux__
    syscall(SYS_futex, U32(self, OFF_FUTEX), FUTEX_WAKE, INT_MAX, NULL, NULL, 0);
#endif
}

/* release(): drop the mapping's buffer; first make every thread of this process that waits in wait() leave */
static PyObject *Seqlock_release(Seqlock *self, PyObject *Py_UNUSED(ignored)) {
    if (!self->has_view) Py_RETURN_NONE;
    __atomic_store_n(&self->closing, 1, __ATOMIC_SEQ_CST);
    if (__atomic_load_n(&self->inwait, __ATOMIC_SEQ_CST) != 0) {
        Py_BEGIN_ALLOW_THREADS
        while (__atomic_load_n(&self->inwait, __ATOMIC_ACQUIRE) != 0) {
            futex_wake_all(self);
            struct timespec ts = {0, 100000};
            nanosleep(&ts, NULL);
        }
        Py_END_ALLOW_THREADS
    }
    PyBuffer_Release(&self->view);
    self->has_view = 0;
    Py_RETURN_NONE;
}

/* publish(): the end of a write -- stable even sequence, futex word, wake every waiter */
static uint64_t publish(Seqlock *self, uint64_t s_odd) {
    uint64_t s = s_odd + 1;
    __atomic_store_n(U64(self, OFF_SEQ), s, __ATOMIC_RELEASE);
    __atomic_store_n(U32(self, OFF_FUTEX), (uint32_t)s, __ATOMIC_RELEASE);
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
    if (__atomic_load_n(U32(self, OFF_WAITERS), __ATOMIC_RELAXED) != 0) futex_wake_all(self);
    return s;
}

static PyObject *Seqlock_write(Seqlock *self, PyObject *args) {
    PyObject *src;
    long long t_stamp, t_mono;
    if (!PyArg_ParseTuple(args, "OLL", &src, &t_stamp, &t_mono)) return NULL;
    if (check_open(self) < 0) return NULL;
    Py_buffer b;
    if (PyObject_GetBuffer(src, &b, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (b.len != self->payload_size) {
        PyErr_Format(PyExc_ValueError, "record has %zd bytes, segment payload has %zd", b.len, self->payload_size);
        PyBuffer_Release(&b);
        return NULL;
    }
    GUARD(PyBuffer_Release(&b));
    uint64_t s = __atomic_load_n(U64(self, OFF_SEQ), __ATOMIC_RELAXED);
    if ((s & 1u) == 0) s += 1; /* odd; an odd value left by a dead writer is reused */
    __atomic_store_n(U64(self, OFF_SEQ), s, __ATOMIC_RELAXED);
    __atomic_thread_fence(__ATOMIC_RELEASE); /* odd seq visible before any payload store */
    memcpy(self->base + self->payload_off, b.buf, (size_t)b.len);
    if (self->ring_n > 0) { /* the same record into its history slot, under the slot's seqlock word */
        char *slot = self->base + self->ring_off + (Py_ssize_t)((((s + 1) >> 1) - 1) % (uint64_t)self->ring_n) *
                                                       self->slot_size;
        __atomic_store_n((uint64_t *)slot, s, __ATOMIC_RELAXED);
        __atomic_thread_fence(__ATOMIC_RELEASE);
        memcpy(slot + 16, b.buf, (size_t)b.len);
        __atomic_store_n((int64_t *)(slot + 8), (int64_t)t_stamp, __ATOMIC_RELAXED);
        __atomic_store_n((uint64_t *)slot, s + 1, __ATOMIC_RELEASE);
    }
    __atomic_store_n(I64(self, OFF_T_STAMP), (int64_t)t_stamp, __ATOMIC_RELAXED);
    __atomic_store_n(I64(self, OFF_T_MONO), (int64_t)t_mono, __ATOMIC_RELAXED);
    __atomic_store_n(I64(self, OFF_HEARTBEAT), (int64_t)t_mono, __ATOMIC_RELAXED);
    __atomic_store_n(U64(self, OFF_WRITE_COUNT), __atomic_load_n(U64(self, OFF_WRITE_COUNT), __ATOMIC_RELAXED) + 1,
                     __ATOMIC_RELAXED);
    uint64_t published = publish(self, s);
    UNGUARD();
    PyBuffer_Release(&b);
    return PyLong_FromUnsignedLongLong(published);
}

/* read_into(dst, give_up_ns) -> (seq, t_stamp_ns) or None if the sequence stayed odd for give_up_ns */
static PyObject *Seqlock_read_into(Seqlock *self, PyObject *args) {
    PyObject *dst;
    long long give_up_ns;
    if (!PyArg_ParseTuple(args, "OL", &dst, &give_up_ns)) return NULL;
    if (check_open(self) < 0) return NULL;
    Py_buffer b;
    if (PyObject_GetBuffer(dst, &b, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (b.len != self->payload_size) {
        PyErr_Format(PyExc_ValueError, "buffer has %zd bytes, segment payload has %zd", b.len, self->payload_size);
        PyBuffer_Release(&b);
        return NULL;
    }
    int64_t t0 = 0;
    unsigned tries = 0;
    uint64_t s1, s2;
    int64_t ts;
    GUARD(PyBuffer_Release(&b));
    for (;;) {
        s1 = __atomic_load_n(U64(self, OFF_SEQ), __ATOMIC_ACQUIRE);
        if ((s1 & 1u) == 0) {
            memcpy(b.buf, self->base + self->payload_off, (size_t)b.len);
            ts = __atomic_load_n(I64(self, OFF_T_STAMP), __ATOMIC_RELAXED);
            __atomic_thread_fence(__ATOMIC_ACQUIRE); /* payload loads complete before the re-check */
            s2 = __atomic_load_n(U64(self, OFF_SEQ), __ATOMIC_RELAXED);
            if (s1 == s2) break;
        }
        ++tries;
        if (tries < 64) continue;
        if (tries == 64) t0 = mono_ns();
        if (mono_ns() - t0 > give_up_ns) {
            UNGUARD();
            PyBuffer_Release(&b);
            Py_RETURN_NONE;
        }
        sched_yield();
    }
    UNGUARD();
    PyBuffer_Release(&b);
    return Py_BuildValue("KL", (unsigned long long)s1, (long long)ts);
}

/* read_slot(seq, dst) -> t_stamp_ns, or None if the history slot of record `seq` holds another record now */
static PyObject *Seqlock_read_slot(Seqlock *self, PyObject *args) {
    unsigned long long want;
    PyObject *dst;
    if (!PyArg_ParseTuple(args, "KO", &want, &dst)) return NULL;
    if (check_open(self) < 0) return NULL;
    if (self->ring_n <= 0 || want < 2 || (want & 1u)) Py_RETURN_NONE;
    Py_buffer b;
    if (PyObject_GetBuffer(dst, &b, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (b.len != self->payload_size) {
        PyErr_Format(PyExc_ValueError, "buffer has %zd bytes, segment payload has %zd", b.len, self->payload_size);
        PyBuffer_Release(&b);
        return NULL;
    }
    char *slot = self->base + self->ring_off + (Py_ssize_t)(((want >> 1) - 1) % (uint64_t)self->ring_n) *
                                                   self->slot_size;
    GUARD(PyBuffer_Release(&b));
    uint64_t s1 = __atomic_load_n((uint64_t *)slot, __ATOMIC_ACQUIRE);
    int64_t ts = 0;
    int ok = 0;
    if (s1 == want) {
        memcpy(b.buf, slot + 16, (size_t)b.len);
        ts = __atomic_load_n((int64_t *)(slot + 8), __ATOMIC_RELAXED);
        __atomic_thread_fence(__ATOMIC_ACQUIRE);
        ok = __atomic_load_n((uint64_t *)slot, __ATOMIC_RELAXED) == want;
    }
    UNGUARD();
    PyBuffer_Release(&b);
    if (!ok) Py_RETURN_NONE;
    return PyLong_FromLongLong((long long)ts);
}

static PyObject *Seqlock_seq(Seqlock *self, PyObject *Py_UNUSED(ignored)) {
    if (check_open(self) < 0) return NULL;
    GUARD((void)0);
    uint64_t s = __atomic_load_n(U64(self, OFF_SEQ), __ATOMIC_ACQUIRE);
    UNGUARD();
    return PyLong_FromUnsignedLongLong(s);
}

static PyObject *Seqlock_heartbeat(Seqlock *self, PyObject *args) {
    long long t;
    if (!PyArg_ParseTuple(args, "L", &t)) return NULL;
    if (check_open(self) < 0) return NULL;
    GUARD((void)0);
    __atomic_store_n(I64(self, OFF_HEARTBEAT), (int64_t)t, __ATOMIC_RELEASE);
    UNGUARD();
    Py_RETURN_NONE;
}

/* wake(): wake every waiter without a new record (used on close so that waiters re-check) */
static PyObject *Seqlock_wake(Seqlock *self, PyObject *Py_UNUSED(ignored)) {
    if (check_open(self) < 0) return NULL;
    futex_wake_all(self);
    Py_RETURN_NONE;
}

/* wait(k, timeout_ns) -> True once seq is even and > k, False on timeout, "rewound" if the sequence is even and
 * below k (it went backwards: that record will never come). Blocks in FUTEX_WAIT, GIL released. */
static PyObject *Seqlock_wait(Seqlock *self, PyObject *args) {
    unsigned long long k;
    long long timeout_ns;
    if (!PyArg_ParseTuple(args, "KL", &k, &timeout_ns)) return NULL;
    if (check_open(self) < 0) return NULL;
    int64_t deadline = mono_ns() + (timeout_ns > 0 ? timeout_ns : 0);
    uint32_t *fw = U32(self, OFF_FUTEX);
    uint32_t *waiters = U32(self, OFF_WAITERS);
    __atomic_fetch_add(&self->inwait, 1, __ATOMIC_SEQ_CST);
    /* on SIGBUS the mapping is gone: leave without touching the waiter count in it */
    GUARD(__atomic_fetch_sub(&self->inwait, 1, __ATOMIC_SEQ_CST));
    __atomic_fetch_add(waiters, 1u, __ATOMIC_SEQ_CST);
    int result = 0;
    for (;;) {
        if (__atomic_load_n(&self->closing, __ATOMIC_SEQ_CST)) {
            result = -1;
            break;
        }
        uint32_t f = __atomic_load_n(fw, __ATOMIC_ACQUIRE);
        uint64_t s = __atomic_load_n(U64(self, OFF_SEQ), __ATOMIC_ACQUIRE);
        if (s > k && (s & 1u) == 0) {
            result = 1;
            break;
        }
        if (s < k && (s & 1u) == 0) {
            result = -3;
            break;
        }
        int64_t rem = deadline - mono_ns();
        if (rem <= 0) break;
#ifdef __linux__
        struct timespec ts = {(time_t)(rem / 1000000000LL), (long)(rem % 1000000000LL)};
        long r;
        int err = 0;
        Py_BEGIN_ALLOW_THREADS
        r = syscall(SYS_futex, fw, FUTEX_WAIT, f, &ts, NULL, 0);
        if (r == -1) err = errno;
        Py_END_ALLOW_THREADS
        if (r == -1 && err == EINTR && PyErr_CheckSignals() < 0) {
            result = -2;
            break;
        }
#else
        struct timespec ts = {0, 50000};
        Py_BEGIN_ALLOW_THREADS
        nanosleep(&ts, NULL);
        Py_END_ALLOW_THREADS
        if (PyErr_CheckSignals() < 0) {
            result = -2;
            break;
        }
#endif
    }
    __atomic_fetch_sub(waiters, 1u, __ATOMIC_SEQ_CST);
    UNGUARD();
    __atomic_fetch_sub(&self->inwait, 1, __ATOMIC_SEQ_CST); /* last access to the mapping is above */
    if (result == -3) return PyUnicode_FromString("rewound");
    if (result == -2) return NULL; /* a signal handler raised (KeyboardInterrupt) */
    if (result == -1) {
        PyErr_SetString(PyExc_ValueError, "segment closed while waiting");
        return NULL;
    }
    return PyBool_FromLong(result);
}

static PyMethodDef Seqlock_methods[] = {
    {"write", (PyCFunction)Seqlock_write, METH_VARARGS,
     "write(src, t_stamp_ns, t_mono_ns) -> seq: publish one payload (bytes-like of payload size)."},
    {"read_into", (PyCFunction)Seqlock_read_into, METH_VARARGS,
     "read_into(dst, give_up_ns) -> (seq, t_stamp_ns) | None: copy a consistent payload into dst."},
    {"seq", (PyCFunction)Seqlock_seq, METH_NOARGS, "seq() -> current sequence (load-acquire)."},
    {"read_slot", (PyCFunction)Seqlock_read_slot, METH_VARARGS,
     "read_slot(seq, dst) -> t_stamp_ns | None: copy record `seq` from the history ring if it is still there."},
    {"heartbeat", (PyCFunction)Seqlock_heartbeat, METH_VARARGS, "heartbeat(t_mono_ns): store the heartbeat."},
    {"wake", (PyCFunction)Seqlock_wake, METH_NOARGS, "wake(): FUTEX_WAKE every waiter."},
    {"wait", (PyCFunction)Seqlock_wait, METH_VARARGS,
     "wait(k, timeout_ns) -> bool: block (futex) until the sequence is even and > k."},
    {"release", (PyCFunction)Seqlock_release, METH_NOARGS, "release(): drop the buffer of the mapping."},
    {NULL, NULL, 0, NULL}};

static PyTypeObject SeqlockType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "bruce.shm._seqlock.Seqlock",
    .tp_basicsize = sizeof(Seqlock),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Seqlock(mapping, payload_offset, payload_size): seqlock + futex over a writable mapping.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Seqlock_init,
    .tp_dealloc = (destructor)Seqlock_dealloc,
    .tp_methods = Seqlock_methods,
};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "_seqlock",
                                       "Seqlock with real memory barriers and a futex wait for bruce.shm.", -1,
                                       NULL};

PyMODINIT_FUNC PyInit__seqlock(void) {
    if (PyType_Ready(&SeqlockType) < 0) return NULL;
    PyObject *m = PyModule_Create(&moduledef);
    if (m == NULL) return NULL;
    Py_INCREF(&SeqlockType);
    if (PyModule_AddObject(m, "Seqlock", (PyObject *)&SeqlockType) < 0) {
        Py_DECREF(&SeqlockType);
        Py_DECREF(m);
        return NULL;
    }
    TruncatedError = PyErr_NewException("bruce.shm._seqlock.Truncated", PyExc_OSError, NULL);
    if (TruncatedError == NULL || PyModule_AddObject(m, "Truncated", TruncatedError) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(TruncatedError);
    PyModule_AddIntConstant(m, "HELPER_VERSION", HELPER_VERSION);
    PyModule_AddIntConstant(m, "OFF_SEQ", OFF_SEQ);
    PyModule_AddIntConstant(m, "OFF_FUTEX", OFF_FUTEX);
    PyModule_AddIntConstant(m, "OFF_T_STAMP", OFF_T_STAMP);
    PyModule_AddIntConstant(m, "OFF_T_MONO", OFF_T_MONO);
    PyModule_AddIntConstant(m, "OFF_WRITE_COUNT", OFF_WRITE_COUNT);
    PyModule_AddIntConstant(m, "OFF_HEARTBEAT", OFF_HEARTBEAT);
    PyModule_AddIntConstant(m, "OFF_WAITERS", OFF_WAITERS);
#ifdef __linux__
    PyModule_AddIntConstant(m, "HAS_FUTEX", 1);
#else
    PyModule_AddIntConstant(m, "HAS_FUTEX", 0);
#endif
    return m;
}
