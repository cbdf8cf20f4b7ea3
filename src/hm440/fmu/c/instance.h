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

typedef struct {
    PyObject *inst;
    fmi2CallbackFunctions cb;
    char *name;
    char *strbuf;        /* fmi2GetString values, valid until the next call */
    const char **strptr;
    State **states;
    size_t nstates, capstates;
    Message *msgs;       /* the messages of the current call, logged after the GIL */
    size_t nmsgs, capmsgs;
} Comp;

enum { K_REAL, K_INTEGER, K_BOOLEAN, K_STRING };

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

#endif
