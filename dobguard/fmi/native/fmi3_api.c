/* FMI 3.0 co-simulation entry points: thin over fmu_core.c.  Every function of
 * fmi3Functions.h is exported (3.0.2, 2.5: an importer may resolve them all);
 * what a co-simulation FMU without event mode does not support logs and
 * returns fmi3Error. */
/* The standard's header declares fmi3LockPreemptionCallback as "()": clang (the macOS builds)
 * warns of it under -Wstrict-prototypes; that one warning off for that header only. */
#ifdef __clang__
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wstrict-prototypes"
#endif
#include "fmi3Functions.h"
#ifdef __clang__
#pragma clang diagnostic pop
#endif

#include "fmu_core.h"

#define INST(c) ((Instance *)(c))
#define CHECK(c) \
    do { \
        if (!(c)) return fmi3Error; \
    } while (0)

static void emit3(const Instance *I, Status status, const char *category, const char *text)
{
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)I->host_logger;
    log((fmi3InstanceEnvironment)I->host_env, (fmi3Status)status, category, text);
}

static void put_bool3(void *values, size_t i, int value) { ((fmi3Boolean *)values)[i] = value ? fmi3True : fmi3False; }
static int take_bool3(const void *values, size_t i) { return ((const fmi3Boolean *)values)[i] != fmi3False; }

/* Scalar variables only: one value per reference. */
static int counts_match(Instance *I, const char *func, size_t nvr, size_t nvalues)
{
    if (nvr == nvalues) return 1;
    fc_fail(I, func, "nValues = %lu for %lu value references (all variables are scalars)", (unsigned long)nvalues,
            (unsigned long)nvr);
    return 0;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    CHECK(c);
    return (fmi3Status)fc_set_debug_logging(INST(c), "fmi3SetDebugLogging", loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance *I;
    (void)visible, (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    I = fc_instantiate(3, "fmi3InstantiateCoSimulation", instanceName, instantiationToken, resourcePath, loggingOn,
                       emit3, (void (*)(void))logMessage, instanceEnvironment);
    if (I && eventModeUsed) {
        /* hasEventMode="false": event mode cannot be used (3.0.2, 2.3) */
        fc_fail(I, "fmi3InstantiateCoSimulation", "eventModeUsed is true, but %s has no event mode", MODEL_NAME);
        fc_free_instance(I);
        return NULL;
    }
    if (I && nRequiredIntermediateVariables > 0) {
        fc_fail(I, "fmi3InstantiateCoSimulation", "%s provides no intermediate update", MODEL_NAME);
        fc_free_instance(I);
        return NULL;
    }
    return I;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    Instance *I = fc_instantiate(3, "fmi3InstantiateModelExchange", instanceName, instantiationToken, resourcePath,
                                 loggingOn, emit3, (void (*)(void))logMessage, instanceEnvironment);
    (void)visible;
    if (I) {
        fc_fail(I, "fmi3InstantiateModelExchange", "%s is a co-simulation FMU only", MODEL_NAME);
        fc_free_instance(I);
    }
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    Instance *I = fc_instantiate(3, "fmi3InstantiateScheduledExecution", instanceName, instantiationToken,
                                 resourcePath, loggingOn, emit3, (void (*)(void))logMessage, instanceEnvironment);
    (void)visible, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (I) {
        fc_fail(I, "fmi3InstantiateScheduledExecution", "%s is a co-simulation FMU only", MODEL_NAME);
        fc_free_instance(I);
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c)
{
    if (c) fc_free_instance(INST(c));
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Status st;
    (void)toleranceDefined, (void)tolerance;
    CHECK(c);
    st = fc_setup_experiment(INST(c), "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime);
    if (st != ST_OK) return (fmi3Status)st;
    return (fmi3Status)fc_enter_initialization(INST(c), "fmi3EnterInitializationMode");
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    CHECK(c);
    return (fmi3Status)fc_exit_initialization(INST(c), "fmi3ExitInitializationMode");
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    CHECK(c);
    return (fmi3Status)fc_terminate(INST(c), "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    CHECK(c);
    return (fmi3Status)fc_reset(INST(c));
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3GetFloat64", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_get_real(INST(c), "fmi3GetFloat64", vr, nvr, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3SetFloat64", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_set_real(INST(c), "fmi3SetFloat64", vr, nvr, values);
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3GetInt32", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_get_integer(INST(c), "fmi3GetInt32", vr, nvr, values);
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3SetInt32", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_set_integer(INST(c), "fmi3SetInt32", vr, nvr, values);
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3GetBoolean", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_get_boolean(INST(c), "fmi3GetBoolean", vr, nvr, values, put_bool3);
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3SetBoolean", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_set_boolean(INST(c), "fmi3SetBoolean", vr, nvr, values, take_bool3);
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3GetString", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_get_string(INST(c), "fmi3GetString", vr, nvr, values);
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3String values[],
                         size_t nValues)
{
    CHECK(c);
    if (!counts_match(INST(c), "fmi3SetString", nvr, nValues)) return fmi3Error;
    return (fmi3Status)fc_set_string(INST(c), "fmi3SetString", vr, nvr, values);
}

/* Types without variables in this FMU: any reference is an error naming it. */
#define NO_SUCH_GET(T, CT) \
    fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CT values[], size_t nValues) \
    { \
        (void)values, (void)nValues; \
        CHECK(c); \
        return (fmi3Status)fc_no_such_type(INST(c), "fmi3Get" #T, vr, nvr, #T, 0); \
    }
#define NO_SUCH_SET(T, CT) \
    fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const CT values[], \
                          size_t nValues) \
    { \
        (void)values, (void)nValues; \
        CHECK(c); \
        return (fmi3Status)fc_no_such_type(INST(c), "fmi3Set" #T, vr, nvr, #T, 1); \
    }
NO_SUCH_GET(Float32, fmi3Float32)
NO_SUCH_GET(Int8, fmi3Int8)
NO_SUCH_GET(UInt8, fmi3UInt8)
NO_SUCH_GET(Int16, fmi3Int16)
NO_SUCH_GET(UInt16, fmi3UInt16)
NO_SUCH_GET(UInt32, fmi3UInt32)
NO_SUCH_GET(Int64, fmi3Int64)
NO_SUCH_GET(UInt64, fmi3UInt64)
NO_SUCH_SET(Float32, fmi3Float32)
NO_SUCH_SET(Int8, fmi3Int8)
NO_SUCH_SET(UInt8, fmi3UInt8)
NO_SUCH_SET(Int16, fmi3Int16)
NO_SUCH_SET(UInt16, fmi3UInt16)
NO_SUCH_SET(UInt32, fmi3UInt32)
NO_SUCH_SET(Int64, fmi3Int64)
NO_SUCH_SET(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)valueSizes, (void)values, (void)nValues;
    CHECK(c);
    return (fmi3Status)fc_no_such_type(INST(c), "fmi3GetBinary", vr, nvr, "Binary", 0);
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes, (void)values, (void)nValues;
    CHECK(c);
    return (fmi3Status)fc_no_such_type(INST(c), "fmi3SetBinary", vr, nvr, "Binary", 1);
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)values;
    CHECK(c);
    return (fmi3Status)fc_no_such_type(INST(c), "fmi3GetClock", vr, nvr, "Clock", 0);
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)values;
    CHECK(c);
    return (fmi3Status)fc_no_such_type(INST(c), "fmi3SetClock", vr, nvr, "Clock", 1);
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    CHECK(c);
    return (fmi3Status)fc_get_state(INST(c), "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    CHECK(c);
    return (fmi3Status)fc_set_state(INST(c), "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    CHECK(c);
    return (fmi3Status)fc_free_state(INST(c), "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    CHECK(c);
    return (fmi3Status)fc_serialized_size(INST(c), "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    CHECK(c);
    return (fmi3Status)fc_serialize(INST(c), "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    CHECK(c);
    return (fmi3Status)fc_deserialize(INST(c), "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return (fmi3Status)fc_fail(INST(c), "fmi3DoStep", "NULL output argument");
    st = fc_do_step(INST(c), "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    /* all four outputs on every path; lastSuccessfulTime is the FMU's time */
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = INST(c)->cur.time;
    return (fmi3Status)st;
}

/* ------------------------------------------------ not supported: log, fmi3Error */
#define UNSUPPORTED(name) \
    do { \
        CHECK(c); \
        return (fmi3Status)fc_unsupported(INST(c), name); \
    } while (0)

fmi3Status fmi3EnterEventMode(fmi3Instance c) { UNSUPPORTED("fmi3EnterEventMode"); }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { UNSUPPORTED("fmi3EnterStepMode"); }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { UNSUPPORTED("fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { UNSUPPORTED("fmi3ExitConfigurationMode"); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { UNSUPPORTED("fmi3EvaluateDiscreteStates"); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { UNSUPPORTED("fmi3EnterContinuousTimeMode"); }

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference, (void)nDependencies;
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent, (void)elementIndicesOfDependent, (void)independents, (void)elementIndicesOfIndependents;
    (void)dependencyKinds, (void)nDependencies;
    UNSUPPORTED("fmi3GetVariableDependencies");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetAdjointDerivative");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
{
    (void)vr, (void)nvr, (void)shifts;
    UNSUPPORTED("fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    UNSUPPORTED("fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr, (void)nvr, (void)intervals;
    UNSUPPORTED("fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    UNSUPPORTED("fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[])
{
    (void)vr, (void)nvr, (void)shifts;
    UNSUPPORTED("fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    UNSUPPORTED("fmi3SetShiftFraction");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime;
    UNSUPPORTED("fmi3UpdateDiscreteStates");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    UNSUPPORTED("fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    (void)time;
    UNSUPPORTED("fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates, (void)nContinuousStates;
    UNSUPPORTED("fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nContinuousStates)
{
    (void)derivatives, (void)nContinuousStates;
    UNSUPPORTED("fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators, (void)nEventIndicators;
    UNSUPPORTED("fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates, (void)nContinuousStates;
    UNSUPPORTED("fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nContinuousStates)
{
    (void)nominals, (void)nContinuousStates;
    UNSUPPORTED("fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    UNSUPPORTED("fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    UNSUPPORTED("fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference, (void)activationTime;
    UNSUPPORTED("fmi3ActivateModelPartition");
}
