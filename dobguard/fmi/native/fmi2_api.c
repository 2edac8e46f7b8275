/* FMI 2.0 co-simulation entry points: thin over fmu_core.c.  Every function of
 * fmi2Functions.h is exported; the model-exchange ones and the unsupported
 * co-simulation ones log and return fmi2Error. */
#include "fmi2Functions.h"

#include "fmu_core.h"

#define INST(c) ((Instance *)(c))
/* No instance: nothing to log to. */
#define CHECK(c) \
    do { \
        if (!(c)) return fmi2Error; \
    } while (0)

static void emit2(const Instance *I, Status status, const char *category, const char *text)
{
    fmi2CallbackLogger log = (fmi2CallbackLogger)I->host_logger;
    /* the text is an argument: the logger is printf-like (FMI 2.0.4, 2.1.5) */
    log((fmi2ComponentEnvironment)I->host_env, I->name, (fmi2Status)status, category, "%s", text);
}

static void put_bool2(void *values, size_t i, int value) { ((fmi2Boolean *)values)[i] = value ? fmi2True : fmi2False; }
static int take_bool2(const void *values, size_t i) { return ((const fmi2Boolean *)values)[i] != fmi2False; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    CHECK(c);
    return (fmi2Status)fc_set_debug_logging(INST(c), "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char path[PATH_LENGTH];
    Instance *I;
    (void)visible;
    if (!functions) return NULL;
    fc_path_from_uri(fmuResourceLocation, path, sizeof path);
    I = fc_instantiate(2, "fmi2Instantiate", instanceName, fmuGUID, path, loggingOn, emit2,
                       (void (*)(void))functions->logger, functions->componentEnvironment);
    if (I && fmuType != fmi2CoSimulation) {
        fc_fail(I, "fmi2Instantiate", "%s is a co-simulation FMU only (fmuType fmi2ModelExchange requested)",
                MODEL_NAME);
        fc_free_instance(I);
        return NULL;
    }
    return I;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c) fc_free_instance(INST(c));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    CHECK(c);
    return (fmi2Status)fc_setup_experiment(INST(c), "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    CHECK(c);
    return (fmi2Status)fc_enter_initialization(INST(c), "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    CHECK(c);
    return (fmi2Status)fc_exit_initialization(INST(c), "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    CHECK(c);
    return (fmi2Status)fc_terminate(INST(c), "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component c)
{
    CHECK(c);
    return (fmi2Status)fc_reset(INST(c));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    CHECK(c);
    return (fmi2Status)fc_get_real(INST(c), "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    CHECK(c);
    return (fmi2Status)fc_get_integer(INST(c), "fmi2GetInteger", vr, nvr, (int32_t *)value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    CHECK(c);
    return (fmi2Status)fc_get_boolean(INST(c), "fmi2GetBoolean", vr, nvr, value, put_bool2);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    CHECK(c);
    return (fmi2Status)fc_get_string(INST(c), "fmi2GetString", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    CHECK(c);
    return (fmi2Status)fc_set_real(INST(c), "fmi2SetReal", vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    CHECK(c);
    return (fmi2Status)fc_set_integer(INST(c), "fmi2SetInteger", vr, nvr, (const int32_t *)value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    CHECK(c);
    return (fmi2Status)fc_set_boolean(INST(c), "fmi2SetBoolean", vr, nvr, value, take_bool2);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    CHECK(c);
    return (fmi2Status)fc_set_string(INST(c), "fmi2SetString", vr, nvr, value);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK(c);
    return (fmi2Status)fc_get_state(INST(c), "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    CHECK(c);
    return (fmi2Status)fc_set_state(INST(c), "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK(c);
    return (fmi2Status)fc_free_state(INST(c), "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    CHECK(c);
    return (fmi2Status)fc_serialized_size(INST(c), "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    CHECK(c);
    return (fmi2Status)fc_serialize(INST(c), "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState,
                                    size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    CHECK(c);
    return (fmi2Status)fc_deserialize(INST(c), "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState,
                                      size, FMUstate);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c);
    return (fmi2Status)fc_do_step(INST(c), "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

/* Status queries: doStep never runs asynchronously, so only the last successful time has an answer. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    CHECK(c);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CHECK(c);
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    if (!fc_allowed(INST(c), "fmi2GetRealStatus", PHASES(PH_STEP) | PHASES(PH_TERMINATED) | PHASES(PH_ERROR)))
        return fmi2Error;
    *value = INST(c)->cur.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    CHECK(c);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    CHECK(c);
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False; /* the FMU never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    CHECK(c);
    return fmi2Discard;
}

/* ------------------------------------------------ not supported: log, fmi2Error */
#define UNSUPPORTED(name) \
    do { \
        CHECK(c); \
        return (fmi2Status)fc_unsupported(INST(c), name); \
    } while (0)

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    UNSUPPORTED("fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    UNSUPPORTED("fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    UNSUPPORTED("fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED("fmi2CancelStep"); }

fmi2Status fmi2EnterEventMode(fmi2Component c) { UNSUPPORTED("fmi2EnterEventMode"); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo)
{
    (void)fmi2eventInfo;
    UNSUPPORTED("fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { UNSUPPORTED("fmi2EnterContinuousTimeMode"); }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    UNSUPPORTED("fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    (void)time;
    UNSUPPORTED("fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    (void)x, (void)nx;
    UNSUPPORTED("fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    (void)derivatives, (void)nx;
    UNSUPPORTED("fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators, (void)ni;
    UNSUPPORTED("fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)x, (void)nx;
    UNSUPPORTED("fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    (void)x_nominal, (void)nx;
    UNSUPPORTED("fmi2GetNominalsOfContinuousStates");
}
