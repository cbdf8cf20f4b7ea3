/* The FMI 2.0 co-simulation functions the HM440 FMUs do not provide (their
 * model descriptions say so), for both binaries: the native plant FMUs'
 * (fmi2Functions.c here) and the Python FMUs' (../c/fmi2Functions.c).
 * Include it once, after defining
 *     static fmi2Status unsupported(fmi2Component c, const char *fn, const char *why);
 * which logs "<fn>: not supported by this FMU (<why>)" and returns fmi2Error. */
#ifndef HM440_FMI2_UNSUPPORTED_H
#define HM440_FMI2_UNSUPPORTED_H

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[],
                                                    size_t na, const fmi2ValueReference b[],
                                                    size_t nb, const fmi2Real dv[], fmi2Real df[])
{
    (void)a, (void)na, (void)b, (void)nb, (void)dv, (void)df;
    return unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative=false");
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t nvr, const fmi2Integer order[],
                                                   const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives",
                       "canInterpolateInputs=false; connect the *_rate/*_acceleration inputs");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                    size_t nvr, const fmi2Integer order[],
                                                    fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives",
                       "maxOutputDerivativeOrder=0; read the *_rate/*_acceleration outputs");
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep", "steps are synchronous");
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetStatus", "steps are synchronous");
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetRealStatus", "steps are synchronous");
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                            fmi2Integer *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetIntegerStatus", "steps are synchronous");
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                            fmi2Boolean *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetBooleanStatus", "steps are synchronous");
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                                           fmi2String *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetStringStatus", "steps are synchronous");
}

#endif
