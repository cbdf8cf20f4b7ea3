/* One instance of an HM440 Python FMU as the binary keeps it, and the call
 * of its Python part (bridge_call.c): shared by fmi2Functions.c (instances,
 * lifecycle, values) and fmu_states.c (FMU states). */
#ifndef HM440_INSTANCE_H
#define HM440_INSTANCE_H

#include <stdint.h>

#include "fmi/fmi2Functions.h"
#include "python.h"

#ifndef HM440_MODEL
#error "HM440_MODEL (the model identifier) must be defined"
#endif

typedef struct {
    int64_t id;  /* the bridge's id of the state */
    char *blob;  /* serialized, between fmi2SerializedFMUstateSize and fmi2SerializeFMUstate */
    size_t blen;
} State;

typedef struct {
    fmi2Status status;
    char *category, *text;
} Message;

enum { K_REAL, K_INTEGER, K_BOOLEAN, K_STRING };

/* A variable as the binary's fast path sees it (the bridge's layout()). */
enum { ROLE_INPUT, ROLE_OUTPUT, ROLE_OTHER };
typedef struct {
    signed char kind;   /* K_REAL..K_STRING; -1: no variable has this value reference */
    signed char role;   /* ROLE_INPUT: any value lo <= x <= hi is valid; ROLE_OUTPUT:
                           never evaluated live, its value below cached (cache_ok) */
    double lo, hi;
    double value;       /* a cached output's value; an input's pending value */
    long pending;       /* the input's index in the pending list, or -1 */
} Var;

typedef struct {
    PyObject *inst;
    Var *vars;           /* by value reference, nvars of them */
    size_t nvars;
    fmi2ValueReference *pend; /* inputs set and not yet handed to the Python part */
    size_t npend;
    int settable;        /* the state allows a set (the bridge's settable) */
    int cache_ok;        /* the cached outputs are the model's at this point */
    fmi2CallbackFunctions cb;
    char *name;
    char *strbuf;        /* fmi2GetString values, valid until the next call */
    const char **strptr;
    State **states;
    size_t nstates, capstates;
    Message *msgs;       /* the messages of the current call, logged after the GIL */
    size_t nmsgs, capmsgs;
} Comp;


/* The instance of an fmi2 call's fmi2Component c_, or fmi2Error. */
#define COMP(c)                                                                     \
    Comp *c = (Comp *)c_;                                                           \
    if (!c || !c->inst)                                                             \
        return fmi2Error;


/* Log one message through the host's logger (stderr without one). */
void logmsg(const fmi2CallbackFunctions *cb, const char *name, fmi2Status st, const char *cat,
            const char *msg);
/* Log an error of instance c (NULL: no instance). */
void log_error(Comp *c, const char *msg);
/* Keep a message for logging once the GIL is released (the GIL held). */
void keep_message(Comp *c, fmi2Status st, const char *cat, const char *text);
/* Log the kept messages (without the GIL). */
void log_messages(Comp *c);
/* The GIL held: a bridge reply (status, result, messages) read; see bridge_call.c. */
fmi2Status read_reply(Comp *c, PyObject *r, PyObject **result);
/* The GIL held: inst.<method>(*args); see bridge_call.c. */
fmi2Status invoke(Comp *c, const char *method, PyObject *args, PyObject **result);
/* A call whose result is not needed: the GIL taken, the messages logged. */
fmi2Status call(Comp *c, const char *method, PyObject *(*args)(void *), void *arg);
/* Arguments of a call without any. */
PyObject *no_args(void *unused);
/* The GIL held: the value references as a new list of int (NULL on failure). */
PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr);
/* The GIL held: the variables of the bridge's layout() into c->vars; 0 on failure. */
int read_layout(Comp *c);

#endif
