/* The master's communication point in one call (hm440.cosim.stepper).
 *
 * A point is a list of operations that the master builds once from its
 * exchange plan: the FMI calls of the exchange (fmi2Get<Type> writing into
 * the master's value store, fmi2Set<Type> from a buffer), the gathers that
 * fill each set's buffer from the store, the record row taken from the
 * store, and every FMU's fmi2DoStep.  This file only makes those calls in
 * order, through the function pointers it is given (of any FMU, ours or
 * not): it knows nothing of the FMUs, the schedule or the record.
 */
#include <stddef.h>

typedef int (*get_fn)(void *, const unsigned *, size_t, void *);
typedef int (*set_fn)(void *, const unsigned *, size_t, const void *);
typedef int (*step_fn)(void *, double, double, int);

enum {
    OP_GET,         /* fn(comp, vr, n, dst) */
    OP_SET,         /* fn(comp, vr, n, dst) */
    OP_GATHER_REAL, /* dst[i] = src[idx[i]], doubles */
    OP_GATHER_INT,  /* dst[i] = src[idx[i]], ints */
    OP_ROW_REAL,    /* dst[pos[i]] = src[idx[i]], doubles into the row */
    OP_ROW_INT,     /* dst[pos[i]] = (double)src[idx[i]], ints into the row */
    OP_TIME,        /* dst[0] = t */
    OP_STEP         /* fn(comp, t, h, fmi2True) */
};

typedef struct {
    int op, pad;
    void *fn, *comp;
    const unsigned *vr;
    size_t n;
    void *dst;
    const void *src;
    const long long *idx, *pos;
} Op;

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

/* Runs ops[0 .. n_ops) in order.  Returns -1, or the index of the first
 * call whose status is above fmi2Warning (the status in *status). */
EXPORT long long hm440_point(const Op *ops, size_t n_ops, double t, double h, int *status)
{
    for (size_t k = 0; k < n_ops; k++) {
        const Op *o = &ops[k];
        int st = 0;
        switch (o->op) {
        case OP_GET:
            st = ((get_fn)o->fn)(o->comp, o->vr, o->n, o->dst);
            break;
        case OP_SET:
            st = ((set_fn)o->fn)(o->comp, o->vr, o->n, o->dst);
            break;
        case OP_GATHER_REAL:
            for (size_t i = 0; i < o->n; i++)
                ((double *)o->dst)[i] = ((const double *)o->src)[o->idx[i]];
            break;
        case OP_GATHER_INT:
            for (size_t i = 0; i < o->n; i++)
                ((int *)o->dst)[i] = ((const int *)o->src)[o->idx[i]];
            break;
        case OP_ROW_REAL:
            for (size_t i = 0; i < o->n; i++)
                ((double *)o->dst)[o->pos[i]] = ((const double *)o->src)[o->idx[i]];
            break;
        case OP_ROW_INT:
            for (size_t i = 0; i < o->n; i++)
                ((double *)o->dst)[o->pos[i]] = (double)((const int *)o->src)[o->idx[i]];
            break;
        case OP_TIME:
            ((double *)o->dst)[0] = t;
            break;
        case OP_STEP:
            st = ((step_fn)o->fn)(o->comp, t, h, 1);
            break;
        default:
            st = 4; /* not an operation: fmi2Fatal */
        }
        if (st > 1) {
            *status = st;
            return (long long)k;
        }
    }
    return -1;
}
