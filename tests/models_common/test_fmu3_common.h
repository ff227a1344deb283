/* The FMI 3.0 calls a hand-written FMI 3.0 Co-Simulation test FMU offers none of (Model Exchange,
 * Scheduled Execution, configuration mode, clocks, Binary, dependencies): exported, as the standard
 * asks of every FMU and as fmpy loads them, each answering fmi3Error (no instance for the
 * instantiations, zero counts). */
#ifndef TEST_FMU3_COMMON_H
#define TEST_FMU3_COMMON_H
#include <stddef.h>
#pragma GCC diagnostic ignored "-Wunused-parameter" /* the stubs use none of theirs */

#define TEST_FMU3_REFUSE(name, ...) \
    fmi3Status name(__VA_ARGS__) { return fmi3Error; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String a, fmi3String b, fmi3String c, fmi3Boolean d, fmi3Boolean e,
                                          fmi3InstanceEnvironment f, fmi3LogMessageCallback g) {
    (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; (void)g; return NULL;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String a, fmi3String b, fmi3String c, fmi3Boolean d,
                                               fmi3Boolean e, fmi3InstanceEnvironment f, fmi3LogMessageCallback g,
                                               fmi3ClockUpdateCallback h, fmi3LockPreemptionCallback i,
                                               fmi3UnlockPreemptionCallback j) {
    (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; (void)g; (void)h; (void)i; (void)j; return NULL;
}
TEST_FMU3_REFUSE(fmi3EnterConfigurationMode, fmi3Instance c)
TEST_FMU3_REFUSE(fmi3ExitConfigurationMode, fmi3Instance c)
TEST_FMU3_REFUSE(fmi3EvaluateDiscreteStates, fmi3Instance c)
TEST_FMU3_REFUSE(fmi3EnterContinuousTimeMode, fmi3Instance c)
TEST_FMU3_REFUSE(fmi3ActivateModelPartition, fmi3Instance c, fmi3ValueReference r, fmi3Float64 t)
TEST_FMU3_REFUSE(fmi3SetTime, fmi3Instance c, fmi3Float64 t)
TEST_FMU3_REFUSE(fmi3CompletedIntegratorStep, fmi3Instance c, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *d)
TEST_FMU3_REFUSE(fmi3UpdateDiscreteStates, fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d,
                 fmi3Boolean *e, fmi3Boolean *f, fmi3Float64 *g)
TEST_FMU3_REFUSE(fmi3GetContinuousStates, fmi3Instance c, fmi3Float64 x[], size_t n)
TEST_FMU3_REFUSE(fmi3SetContinuousStates, fmi3Instance c, const fmi3Float64 x[], size_t n)
TEST_FMU3_REFUSE(fmi3GetContinuousStateDerivatives, fmi3Instance c, fmi3Float64 x[], size_t n)
TEST_FMU3_REFUSE(fmi3GetNominalsOfContinuousStates, fmi3Instance c, fmi3Float64 x[], size_t n)
TEST_FMU3_REFUSE(fmi3GetEventIndicators, fmi3Instance c, fmi3Float64 x[], size_t n)
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)c; *n = 0; return fmi3OK; }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)c; *n = 0; return fmi3OK; }
TEST_FMU3_REFUSE(fmi3GetNumberOfVariableDependencies, fmi3Instance c, fmi3ValueReference r, size_t *n)
TEST_FMU3_REFUSE(fmi3GetVariableDependencies, fmi3Instance c, fmi3ValueReference r, size_t a[],
                 fmi3ValueReference b[], size_t d[], fmi3DependencyKind e[], size_t n)
TEST_FMU3_REFUSE(fmi3GetBinary, fmi3Instance c, const fmi3ValueReference r[], size_t n, size_t s[],
                 fmi3Binary v[], size_t m)
TEST_FMU3_REFUSE(fmi3SetBinary, fmi3Instance c, const fmi3ValueReference r[], size_t n, const size_t s[],
                 const fmi3Binary v[], size_t m)
TEST_FMU3_REFUSE(fmi3GetClock, fmi3Instance c, const fmi3ValueReference r[], size_t n, fmi3Clock v[])
TEST_FMU3_REFUSE(fmi3SetClock, fmi3Instance c, const fmi3ValueReference r[], size_t n, const fmi3Clock v[])
TEST_FMU3_REFUSE(fmi3GetIntervalDecimal, fmi3Instance c, const fmi3ValueReference r[], size_t n, fmi3Float64 v[],
                 fmi3IntervalQualifier q[])
TEST_FMU3_REFUSE(fmi3GetIntervalFraction, fmi3Instance c, const fmi3ValueReference r[], size_t n, fmi3UInt64 a[],
                 fmi3UInt64 b[], fmi3IntervalQualifier q[])
TEST_FMU3_REFUSE(fmi3GetShiftDecimal, fmi3Instance c, const fmi3ValueReference r[], size_t n, fmi3Float64 v[])
TEST_FMU3_REFUSE(fmi3GetShiftFraction, fmi3Instance c, const fmi3ValueReference r[], size_t n, fmi3UInt64 a[],
                 fmi3UInt64 b[])
TEST_FMU3_REFUSE(fmi3SetIntervalDecimal, fmi3Instance c, const fmi3ValueReference r[], size_t n,
                 const fmi3Float64 v[])
TEST_FMU3_REFUSE(fmi3SetIntervalFraction, fmi3Instance c, const fmi3ValueReference r[], size_t n,
                 const fmi3UInt64 a[], const fmi3UInt64 b[])
TEST_FMU3_REFUSE(fmi3SetShiftDecimal, fmi3Instance c, const fmi3ValueReference r[], size_t n, const fmi3Float64 v[])
TEST_FMU3_REFUSE(fmi3SetShiftFraction, fmi3Instance c, const fmi3ValueReference r[], size_t n,
                 const fmi3UInt64 a[], const fmi3UInt64 b[])
#endif
