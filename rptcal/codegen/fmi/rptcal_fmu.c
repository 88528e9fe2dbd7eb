/*
 * rptcal: FMI 2.0 co-simulation wrapper around the emulator step (rptcal_emulator.h).
 *
 * Written for rptcal from the FMI 2.0 standard (Modelica Association, "Functional Mock-up
 * Interface for Model Exchange and Co-Simulation", version 2.0). The variables, their value
 * references and start values come from the generated rptcal_fmu_vars.h (the same table as
 * modelDescription.xml, rptcal/codegen/fmi/variables.py).
 *
 * Timing. The emulator is a sampled system with the sample time dt = rptcal_dt(). Sample k is
 * taken at t_k = t_start + k*dt with the inputs set for the communication point it falls in
 * (held over the step); its outputs are available from t_{k+1} on. fmi2DoStep(t, h) takes every
 * sample with t <= t_k < t + h (a step shorter than dt may take none, a longer one several), so
 * with h = dt the outputs at t + dt are the emulator's response to the inputs at t: one sample of
 * computation delay, as on the real-time target. The outputs after initialisation are the
 * emulator's start values (setpoints zero). fmi2ExitInitializationMode initialises the emulator
 * for the parameters mode and fallhead and resets it bumplessly at the input speeds.
 *
 * C99, no allocation outside fmi2Instantiate (which uses the environment's allocateMemory).
 * Longer than rptcal's usual 600 lines: the whole FMI 2.0 co-simulation interface (every function
 * the standard requires, the unsupported ones returning fmi2Error) is one translation unit.
 */

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "rptcal_emulator.h"
#include "rptcal_fmu_vars.h"

/* States of the co-simulation state machine (FMI 2.0 section 4.2.4). */
#define ST_INSTANTIATED 1
#define ST_INIT 2
#define ST_STEP 4
#define ST_TERMINATED 8
#define ST_ERROR 16
#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

/* Log categories, in the order of RPTCAL_FMU_LOG_CATEGORIES. */
#define CAT_EVENTS 0
#define CAT_WARNING 1
#define CAT_ERROR 2

typedef struct {
    rptcal_emulator emu;
    rptcal_output out;
    fmi2CallbackFunctions cb;
    char *name;
    int state;
    int log_on[RPTCAL_FMU_N_LOG_CATEGORIES];
    fmi2Real real[RPTCAL_FMU_N_REAL];
    fmi2Integer integer[RPTCAL_FMU_N_INTEGER];
    fmi2Boolean boolean[RPTCAL_FMU_N_BOOLEAN];
    double t_start;     /* start time [s] */
    double t_stop;      /* stop time, if stop_defined [s] */
    int stop_defined;
    double t_comm;      /* end of the last communication step [s] */
    double dt;          /* sample time [s] */
    double samples;     /* samples taken since the start (a whole number) */
    int released;
} instance;

static const char *const category_names[RPTCAL_FMU_N_LOG_CATEGORIES] = RPTCAL_FMU_LOG_CATEGORIES;
static const int kinds_real[RPTCAL_FMU_N_REAL] = RPTCAL_FMU_KINDS_REAL;
static const int kinds_integer[RPTCAL_FMU_N_INTEGER] = RPTCAL_FMU_KINDS_INTEGER;
static const int kinds_boolean[RPTCAL_FMU_N_BOOLEAN] = RPTCAL_FMU_KINDS_BOOLEAN;
static const int kinds_string[RPTCAL_FMU_N_STRING] = RPTCAL_FMU_KINDS_STRING;
static const fmi2Real starts_real[RPTCAL_FMU_N_REAL] = RPTCAL_FMU_STARTS_REAL;
static const fmi2Integer starts_integer[RPTCAL_FMU_N_INTEGER] = RPTCAL_FMU_STARTS_INTEGER;
static const fmi2Boolean starts_boolean[RPTCAL_FMU_N_BOOLEAN] = RPTCAL_FMU_STARTS_BOOLEAN;
static const char *const names_real[RPTCAL_FMU_N_REAL] = RPTCAL_FMU_NAMES_REAL;
static const char *const names_integer[RPTCAL_FMU_N_INTEGER] = RPTCAL_FMU_NAMES_INTEGER;
static const char *const names_boolean[RPTCAL_FMU_N_BOOLEAN] = RPTCAL_FMU_NAMES_BOOLEAN;
static const char *const names_string[RPTCAL_FMU_N_STRING] = RPTCAL_FMU_NAMES_STRING;

/* ---------------------------------------------------------------------------------------------
 * Logging and state checks
 * ------------------------------------------------------------------------------------------- */

/* Pass one message to the environment's logger. Errors and warnings always reach it; events
 * only with debug logging on for their category. The message is given as the format with no
 * arguments, so it must not hold a '%' (the texts here never do). */
static void say(const instance *c, fmi2Status status, int category, const char *message) {
    if (c == NULL || c->cb.logger == NULL) {
        return;
    }
    if (category == CAT_EVENTS && !c->log_on[CAT_EVENTS]) {
        return;
    }
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category_names[category], message);
}

static fmi2Status fail(instance *c, const char *message) {
    say(c, fmi2Error, CAT_ERROR, message);
    if (c != NULL) {
        c->state = ST_ERROR;
    }
    return fmi2Error;
}

/* fmi2Error for a function this FMU does not provide (the capability flags say so); the
 * instance stays usable. */
static fmi2Status unsupported(fmi2Component c, const char *what) {
    char msg[160];
    snprintf(msg, sizeof msg, "%s: not supported by this FMU", what);
    say((instance *)c, fmi2Error, CAT_ERROR, msg);
    return fmi2Error;
}

static int allowed(instance *c, int states, const char *function) {
    char msg[160];
    if (c == NULL) {
        return 0;
    }
    if (c->state & states) {
        return 1;
    }
    snprintf(msg, sizeof msg, "%s: not allowed in the FMU's current state", function);
    fail(c, msg);
    return 0;
}

static void defaults(instance *c) {
    int i;
    for (i = 0; i < RPTCAL_FMU_N_REAL; i++) c->real[i] = starts_real[i];
    for (i = 0; i < RPTCAL_FMU_N_INTEGER; i++) c->integer[i] = starts_integer[i];
    for (i = 0; i < RPTCAL_FMU_N_BOOLEAN; i++) c->boolean[i] = starts_boolean[i];
    memset(&c->out, 0, sizeof c->out);
    c->t_start = 0.0;
    c->t_stop = 0.0;
    c->stop_defined = 0;
    c->t_comm = 0.0;
    c->samples = 0.0;
    c->released = 0;
    c->dt = rptcal_dt();
}

/* ---------------------------------------------------------------------------------------------
 * Common functions
 * ------------------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    instance *inst = (instance *)c;
    size_t i;
    int j, found, on = loggingOn != fmi2False;
    if (!allowed(inst, ST_ANY, "fmi2SetDebugLogging")) return fmi2Error;
    if (nCategories > 0 && categories == NULL) return fail(inst, "fmi2SetDebugLogging: categories is NULL");
    for (i = 0; i < nCategories; i++) {  /* check every name first: no partial update */
        found = 0;
        for (j = 0; j < RPTCAL_FMU_N_LOG_CATEGORIES; j++) {
            if (categories[i] != NULL && strcmp(categories[i], category_names[j]) == 0) found = 1;
        }
        if (!found) {
            return fail(inst, "fmi2SetDebugLogging: unknown log category (known: logEvents, "
                        "logStatusWarning, logStatusError)");
        }
    }
    for (j = 0; j < RPTCAL_FMU_N_LOG_CATEGORIES; j++) {
        if (nCategories == 0) {
            inst->log_on[j] = on;
        }
        for (i = 0; i < nCategories; i++) {
            if (strcmp(categories[i], category_names[j]) == 0) inst->log_on[j] = on;
        }
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    instance *c;
    instance probe;
    size_t n;
    int j;
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        return NULL;
    }
    memset(&probe, 0, sizeof probe);  /* to log before the instance exists */
    probe.cb = *functions;
    probe.name = (char *)(instanceName != NULL ? instanceName : "?");
    if (instanceName == NULL || instanceName[0] == '\0') {
        say(&probe, fmi2Error, CAT_ERROR, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        say(&probe, fmi2Error, CAT_ERROR, "fmi2Instantiate: this FMU supports co-simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, RPTCAL_FMU_GUID) != 0) {
        say(&probe, fmi2Error, CAT_ERROR, "fmi2Instantiate: the GUID is not the one of this FMU's "
            "modelDescription.xml (" RPTCAL_FMU_GUID ")");
        return NULL;
    }
    c = (instance *)functions->allocateMemory(1, sizeof(instance));
    if (c == NULL) {
        say(&probe, fmi2Error, CAT_ERROR, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(c, 0, sizeof *c);
    n = strlen(instanceName) + 1;
    c->name = (char *)functions->allocateMemory(n, sizeof(char));
    if (c->name == NULL) {
        functions->freeMemory(c);
        say(&probe, fmi2Error, CAT_ERROR, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(c->name, instanceName, n);
    c->cb = *functions;
    for (j = 0; j < RPTCAL_FMU_N_LOG_CATEGORIES; j++) c->log_on[j] = loggingOn != fmi2False;
    defaults(c);
    c->state = ST_INSTANTIATED;
    say(c, fmi2OK, CAT_EVENTS, "instantiated (" RPTCAL_FMU_MODEL_IDENTIFIER ")");
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component c) {
    instance *inst = (instance *)c;
    fmi2CallbackFreeMemory release_memory;
    if (inst == NULL) return;
    release_memory = inst->cb.freeMemory;
    if (inst->name != NULL) release_memory(inst->name);
    release_memory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    instance *inst = (instance *)c;
    (void)toleranceDefined; (void)tolerance;
    if (!allowed(inst, ST_INSTANTIATED, "fmi2SetupExperiment")) return fmi2Error;
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment: the start time is not finite");
    if (stopTimeDefined != fmi2False && !(stopTime >= startTime && isfinite(stopTime))) {
        return fail(inst, "fmi2SetupExperiment: the stop time is before the start time or not finite");
    }
    inst->t_start = startTime;
    inst->stop_defined = stopTimeDefined != fmi2False;
    inst->t_stop = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    instance *inst = (instance *)c;
    if (!allowed(inst, ST_INSTANTIATED, "fmi2EnterInitializationMode")) return fmi2Error;
    inst->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    instance *inst = (instance *)c;
    fmi2Integer mode;
    fmi2Real fallhead;
    fmi2Status status = fmi2OK;
    char msg[200];
    int rc;
    if (!allowed(inst, ST_INIT, "fmi2ExitInitializationMode")) return fmi2Error;
    mode = inst->integer[RPTCAL_FMU_VR_MODE];
    fallhead = inst->real[RPTCAL_FMU_VR_FALLHEAD];
    rc = rptcal_init(&inst->emu, (int)mode, (double)fallhead);
    if (rc != 0) {
        snprintf(msg, sizeof msg, "fmi2ExitInitializationMode: rptcal_init(mode = %d, fallhead = %.17g m) "
                 "failed with code %d (%s)", (int)mode, (double)fallhead, rc,
                 rc == RPTCAL_ERR_MODE ? "the bundle has no tables of this mode" :
                 rc == RPTCAL_ERR_FALLHEAD ? "the fallhead must be a finite number >= 0 m" : "error");
        return fail(inst, msg);
    }
    /* 1: a steady flow at a described point; 0: none (the emulator starts anyway); < 0: error */
    rc = rptcal_reset(&inst->emu, inst->real[RPTCAL_FMU_VR_OMEGA1], inst->real[RPTCAL_FMU_VR_OMEGA2], 1);
    if (rc < 0) {
        snprintf(msg, sizeof msg, "fmi2ExitInitializationMode: rptcal_reset failed with code %d", rc);
        return fail(inst, msg);
    }
    if (rc == 0) {
        snprintf(msg, sizeof msg, "fmi2ExitInitializationMode: omega1 = %.17g, omega2 = %.17g rad/s have "
                 "no steady flow at a point the bundle describes; the emulator starts there anyway",
                 inst->real[RPTCAL_FMU_VR_OMEGA1], inst->real[RPTCAL_FMU_VR_OMEGA2]);
        say(inst, fmi2Warning, CAT_WARNING, msg);
        status = fmi2Warning;
    }
    inst->t_comm = inst->t_start;
    inst->samples = 0.0;
    inst->released = 0;
    inst->state = ST_STEP;
    snprintf(msg, sizeof msg, "initialised: mode %d, fallhead %.17g m, dt %.17g s, bundle %s", (int)mode,
             (double)fallhead, inst->dt, rptcal_bundle_sha256());
    say(inst, fmi2OK, CAT_EVENTS, msg);
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    instance *inst = (instance *)c;
    if (!allowed(inst, ST_STEP | ST_INIT, "fmi2Terminate")) return fmi2Error;
    inst->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    instance *inst = (instance *)c;
    if (!allowed(inst, ST_ANY, "fmi2Reset")) return fmi2Error;
    defaults(inst);
    inst->state = ST_INSTANTIATED;
    say(inst, fmi2OK, CAT_EVENTS, "reset to the instantiated state");
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------------------
 * Getting and setting values
 * ------------------------------------------------------------------------------------------- */

static int check_refs(instance *c, const fmi2ValueReference vr[], size_t nvr, unsigned n,
                      const char *function) {
    size_t i;
    char msg[160];
    if (nvr > 0 && vr == NULL) {
        snprintf(msg, sizeof msg, "%s: vr is NULL", function);
        fail(c, msg);
        return 0;
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= n) {
            snprintf(msg, sizeof msg, "%s: unknown value reference %u", function, (unsigned)vr[i]);
            fail(c, msg);
            return 0;
        }
    }
    return 1;
}

/* Whether a variable of this kind may be set now: inputs in every state before termination,
 * parameters (fixed) before the end of the initialisation, outputs and constants never. */
static int settable(instance *c, int kind, const char *name, const char *function) {
    char msg[200];
    if (kind == RPTCAL_FMU_KIND_INPUT && (c->state & (ST_INSTANTIATED | ST_INIT | ST_STEP))) return 1;
    if (kind == RPTCAL_FMU_KIND_PARAMETER && (c->state & (ST_INSTANTIATED | ST_INIT))) return 1;
    if (kind == RPTCAL_FMU_KIND_PARAMETER) {
        snprintf(msg, sizeof msg, "%s: %s is a fixed parameter: set it before "
                 "fmi2ExitInitializationMode", function, name);
    } else if (kind == RPTCAL_FMU_KIND_INPUT) {
        snprintf(msg, sizeof msg, "%s: %s cannot be set after fmi2Terminate", function, name);
    } else {
        snprintf(msg, sizeof msg, "%s: %s is an %s and cannot be set", function, name,
                 kind == RPTCAL_FMU_KIND_OUTPUT ? "output" : "constant");
    }
    fail(c, msg);
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    instance *inst = (instance *)c;
    size_t i;
    if (!allowed(inst, ST_ANY, "fmi2GetReal")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_REAL, "fmi2GetReal")) return fmi2Error;
    if (nvr > 0 && value == NULL) return fail(inst, "fmi2GetReal: value is NULL");
    for (i = 0; i < nvr; i++) value[i] = inst->real[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    instance *inst = (instance *)c;
    size_t i;
    if (!allowed(inst, ST_ANY, "fmi2GetInteger")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_INTEGER, "fmi2GetInteger")) return fmi2Error;
    if (nvr > 0 && value == NULL) return fail(inst, "fmi2GetInteger: value is NULL");
    for (i = 0; i < nvr; i++) value[i] = inst->integer[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    instance *inst = (instance *)c;
    size_t i;
    if (!allowed(inst, ST_ANY, "fmi2GetBoolean")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_BOOLEAN, "fmi2GetBoolean")) return fmi2Error;
    if (nvr > 0 && value == NULL) return fail(inst, "fmi2GetBoolean: value is NULL");
    for (i = 0; i < nvr; i++) value[i] = inst->boolean[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    instance *inst = (instance *)c;
    size_t i;
    if (!allowed(inst, ST_ANY, "fmi2GetString")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_STRING, "fmi2GetString")) return fmi2Error;
    if (nvr > 0 && value == NULL) return fail(inst, "fmi2GetString: value is NULL");
    for (i = 0; i < nvr; i++) {
        /* the one String variable is the constant bundle_sha256, from the compiled parameters */
        value[i] = vr[i] == RPTCAL_FMU_VR_BUNDLE_SHA256 ? rptcal_bundle_sha256() : "";
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    instance *inst = (instance *)c;
    size_t i;
    char msg[200];
    if (!allowed(inst, ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetReal")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_REAL, "fmi2SetReal")) return fmi2Error;
    if (nvr > 0 && value == NULL) return fail(inst, "fmi2SetReal: value is NULL");
    for (i = 0; i < nvr; i++) {  /* check all first: a refused call changes nothing */
        if (!settable(inst, kinds_real[vr[i]], names_real[vr[i]], "fmi2SetReal")) return fmi2Error;
        if (vr[i] == RPTCAL_FMU_VR_FALLHEAD && !(isfinite(value[i]) && value[i] >= 0.0)) {
            snprintf(msg, sizeof msg, "fmi2SetReal: fallhead = %.17g m: must be a finite number >= 0",
                     value[i]);
            return fail(inst, msg);
        }
    }
    /* inputs may be non-finite: the emulator trips on them (fault 1), as on the rig */
    for (i = 0; i < nvr; i++) inst->real[vr[i]] = value[i];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    instance *inst = (instance *)c;
    size_t i;
    char msg[200];
    if (!allowed(inst, ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetInteger")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_INTEGER, "fmi2SetInteger")) return fmi2Error;
    if (nvr > 0 && value == NULL) return fail(inst, "fmi2SetInteger: value is NULL");
    for (i = 0; i < nvr; i++) {
        if (!settable(inst, kinds_integer[vr[i]], names_integer[vr[i]], "fmi2SetInteger")) return fmi2Error;
        if (vr[i] == RPTCAL_FMU_VR_MODE && value[i] != RPTCAL_FMU_MODE_PUMP &&
            value[i] != RPTCAL_FMU_MODE_TURBINE) {
            snprintf(msg, sizeof msg, "fmi2SetInteger: mode = %d: expected %d (pump) or %d (turbine)",
                     (int)value[i], RPTCAL_FMU_MODE_PUMP, RPTCAL_FMU_MODE_TURBINE);
            return fail(inst, msg);
        }
        if (vr[i] == RPTCAL_FMU_VR_MODE && !rptcal_has_mode((int)value[i])) {
            snprintf(msg, sizeof msg, "fmi2SetInteger: mode = %d (%s): not in this FMU's bundle export",
                     (int)value[i], value[i] == RPTCAL_FMU_MODE_PUMP ? "pump" : "turbine");
            return fail(inst, msg);
        }
    }
    for (i = 0; i < nvr; i++) inst->integer[vr[i]] = value[i];
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    instance *inst = (instance *)c;
    size_t i;
    if (!allowed(inst, ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetBoolean")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_BOOLEAN, "fmi2SetBoolean")) return fmi2Error;
    if (nvr > 0 && value == NULL) return fail(inst, "fmi2SetBoolean: value is NULL");
    for (i = 0; i < nvr; i++) {
        if (!settable(inst, kinds_boolean[vr[i]], names_boolean[vr[i]], "fmi2SetBoolean")) return fmi2Error;
    }
    for (i = 0; i < nvr; i++) inst->boolean[vr[i]] = value[i] != fmi2False ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    instance *inst = (instance *)c;
    size_t i;
    (void)value;
    if (!allowed(inst, ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetString")) return fmi2Error;
    if (!check_refs(inst, vr, nvr, RPTCAL_FMU_N_STRING, "fmi2SetString")) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (!settable(inst, kinds_string[vr[i]], names_string[vr[i]], "fmi2SetString")) return fmi2Error;
    }
    return fmi2OK;  /* not reached while the only String variable is a constant */
}

/* ---------------------------------------------------------------------------------------------
 * Co-simulation: the step
 * ------------------------------------------------------------------------------------------- */

static void take_sample(instance *c) {
    double shaft[2];
    const double *tau_shaft = NULL;
    if (c->boolean[RPTCAL_FMU_VR_RELEASE] != fmi2False && !c->released) {
        rptcal_release(&c->emu);
        c->released = 1;
        say(c, fmi2OK, CAT_EVENTS, "released: tau_h = 0 from this sample on");
    }
    if (c->boolean[RPTCAL_FMU_VR_USE_SHAFT_TORQUE] != fmi2False) {
        shaft[0] = c->real[RPTCAL_FMU_VR_TAU_SHAFT1];
        shaft[1] = c->real[RPTCAL_FMU_VR_TAU_SHAFT2];
        tau_shaft = shaft;
    }
    rptcal_step(&c->emu, c->real[RPTCAL_FMU_VR_OMEGA1], c->real[RPTCAL_FMU_VR_OMEGA2], tau_shaft, NULL,
                &c->out);
    c->real[RPTCAL_FMU_VR_TAU_SET1] = c->out.tau_set1;
    c->real[RPTCAL_FMU_VR_TAU_SET2] = c->out.tau_set2;
    c->real[RPTCAL_FMU_VR_Q] = c->out.Q;
    c->real[RPTCAL_FMU_VR_LAMBDA1] = c->out.lambda1;
    c->real[RPTCAL_FMU_VR_LAMBDA2] = c->out.lambda2;
    c->real[RPTCAL_FMU_VR_TAU_H1] = c->out.tau_h1;
    c->real[RPTCAL_FMU_VR_TAU_H2] = c->out.tau_h2;
    c->integer[RPTCAL_FMU_VR_FAULT] = c->out.fault;
    c->boolean[RPTCAL_FMU_VR_EXTRAPOLATED] = c->out.extrapolated ? fmi2True : fmi2False;
    c->boolean[RPTCAL_FMU_VR_INSIDE] = c->out.inside ? fmi2True : fmi2False;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    instance *inst = (instance *)c;
    double t = currentCommunicationPoint, h = communicationStepSize, tol, target, n = 0.0;
    char msg[240];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(inst, ST_STEP, "fmi2DoStep")) return fmi2Error;
    if (!(isfinite(t) && isfinite(h) && h > 0.0)) {
        return fail(inst, "fmi2DoStep: the communication point must be finite and the step size > 0");
    }
    /* relative tolerance on times: a master that adds up its step sizes rounds */
    tol = 1e-6 * inst->dt + 1e-14 * fabs(t);
    if (fabs(t - inst->t_comm) > tol) {
        snprintf(msg, sizeof msg, "fmi2DoStep: currentCommunicationPoint = %.17g s is not the end of the "
                 "last step (%.17g s); this FMU cannot go back or skip time", t, inst->t_comm);
        return fail(inst, msg);
    }
    if (inst->stop_defined && t + h > inst->t_stop + tol) {
        snprintf(msg, sizeof msg, "fmi2DoStep: the step to %.17g s goes beyond the stop time %.17g s",
                 t + h, inst->t_stop);
        return fail(inst, msg);
    }
    /* samples k with t_start + k*dt < t + h (a sample within tol of t + h belongs to the next step) */
    target = ceil((t + h - inst->t_start) / inst->dt - 1e-6);
    while (inst->samples < target) {
        take_sample(inst);
        inst->samples += 1.0;
        n += 1.0;
    }
    if (inst->log_on[CAT_EVENTS]) {
        snprintf(msg, sizeof msg, "step %.17g s + %.17g s: %.0f sample(s), fault %d", t, h, n,
                 (int)inst->integer[RPTCAL_FMU_VR_FAULT]);
        say(inst, fmi2OK, CAT_EVENTS, msg);
    }
    inst->t_comm = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return unsupported(c, "fmi2CancelStep (fmi2DoStep never returns fmi2Pending)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus (fmi2DoStep never returns fmi2Pending)");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    instance *inst = (instance *)c;
    if (!allowed(inst, ST_ANY, "fmi2GetRealStatus")) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = inst->t_comm;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus (only fmi2LastSuccessfulTime)");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    instance *inst = (instance *)c;
    if (!allowed(inst, ST_ANY, "fmi2GetBooleanStatus")) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False;  /* the FMU never asks to end the simulation; a trip is the fault output */
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetBooleanStatus (only fmi2Terminated)");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder is 0)");
}

/* ---------------------------------------------------------------------------------------------
 * Not provided (capability flags false in modelDescription.xml)
 * ------------------------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    (void)FMUstate; (void)serializedState; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    (void)serializedState; (void)size; (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
