/* The master's communication point in one call (hm440.cosim.stepper).
 *
 * A point is a list of operations that the master builds once from its
 * exchange plan: the FMI calls of the exchange (fmi2Get<Type> writing into
 * the master's value store, fmi2Set<Type> from a buffer), the gathers that
 * fill each set's buffer from the store, the record row taken from the
 * store, and every FMU's fmi2DoStep.  This file only makes those calls in
 * order, through the function pointers it is given (of any FMU, ours or
 * not): it knows nothing of the FMUs, the schedule or the record.
 *
 * hm440_point runs one point; hm440_points runs the points k .. k_end - 1
 * of a run in one call, each recorded point's row written straight into
 * the result's block of rows (no call back into the master between them).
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
    OP_ROW_REAL,    /* row[pos[i]] = src[idx[i]], doubles into the row */
    OP_ROW_INT,     /* row[pos[i]] = (double)src[idx[i]], ints into the row */
    OP_TIME,        /* row[0] = t */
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

/* Runs ops[0 .. n_ops) in order at time t; column j of the row goes to
 * row[j * col_stride].  Returns -1, or the index of the first call whose
 * status is above fmi2Warning (the status in *status). */
static long long run_ops(const Op *ops, size_t n_ops, double t, double h, double *row,
                         long long col_stride, int *status)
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
                row[o->pos[i] * col_stride] = ((const double *)o->src)[o->idx[i]];
            break;
        case OP_ROW_INT:
            for (size_t i = 0; i < o->n; i++)
                row[o->pos[i] * col_stride] = (double)((const int *)o->src)[o->idx[i]];
            break;
        case OP_TIME:
            row[0] = t;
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

/* One point: ops[0 .. n_ops) at t, its row into row[0 ..). */
EXPORT long long hm440_point(const Op *ops, size_t n_ops, double t, double h, double *row,
                             int *status)
{
    return run_ops(ops, n_ops, t, h, row, 1, status);
}

/* The points of a run (see hm440.cosim.exchange.Run). */
typedef struct {
    const Op *ops;       /* a recorded point: its exchange (with the row), then the steps */
    size_t n_exchange, n_ops;
    const Op *bare;      /* a point not recorded: its exchange, then the steps */
    size_t bare_exchange, bare_ops;
    double t0, h;
    long long n;         /* the last point: it exchanges (and records) but does not step */
    double *rows;        /* column j of the block's r-th row at rows[j * col_stride + r] */
    long long col_stride, room; /* room: the rows the block has free */
    long long offered;   /* points offered to the result before this call */
    long long every;     /* a point is recorded when its offered count % every is 0; 0: none */
} Points;

typedef struct {
    long long points;    /* points run to their end */
    long long offered;   /* points offered to the result: those, and a failed step's point */
    long long rows;      /* rows written (a failed step's point's row included) */
    long long failed_op; /* -1, or the operation that failed ... */
    int status, failed_bare; /* ... its status, and 1 when it is one of bare's */
} Done;

/* Runs the points k .. k_end - 1 at t = t0 + k h, or fewer: it stops
 * before a point to be recorded when the block is full, and at the first
 * call whose status is above fmi2Warning. */
EXPORT void hm440_points(const Points *p, long long k, long long k_end, Done *d)
{
    d->points = d->offered = d->rows = 0;
    d->failed_op = -1;
    d->status = d->failed_bare = 0;
    for (; k < k_end; k++) {
        int kept = p->every > 0 && (p->offered + d->offered) % p->every == 0;
        if (kept && d->rows >= p->room)
            return;
        const Op *ops = kept ? p->ops : p->bare;
        size_t n_exchange = kept ? p->n_exchange : p->bare_exchange;
        size_t n_ops = k < p->n ? (kept ? p->n_ops : p->bare_ops) : n_exchange;
        double *row = kept ? p->rows + d->rows : NULL;
        long long i = run_ops(ops, n_ops, p->t0 + (double)k * p->h, p->h, row, p->col_stride,
                              &d->status);
        if (i >= 0) {
            d->failed_op = i;
            d->failed_bare = !kept;
            if (kept && (size_t)i >= n_exchange) {
                d->offered++;
                d->rows++; /* a step failed: the point's row is complete */
            }
            return;
        }
        d->points++;
        d->offered++;
        d->rows += kept;
    }
}
