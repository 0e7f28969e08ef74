/* FMI 2.0 functions the test models do not support.  They exist because importers bind
 * every function of the standard when they load a binary (FMPy, fmilib); each returns
 * fmi2Error (3) whatever its arguments. This file does not include the FMI headers: one
 * body serves every signature. */
#define UNSUPPORTED(name) \
    int name(void) { return 3; }

UNSUPPORTED(fmi2GetStatus)
UNSUPPORTED(fmi2GetIntegerStatus)
UNSUPPORTED(fmi2GetStringStatus)
UNSUPPORTED(fmi2GetFMUstate)
UNSUPPORTED(fmi2SetFMUstate)
UNSUPPORTED(fmi2FreeFMUstate)
UNSUPPORTED(fmi2SerializedFMUstateSize)
UNSUPPORTED(fmi2SerializeFMUstate)
UNSUPPORTED(fmi2DeSerializeFMUstate)
UNSUPPORTED(fmi2GetDirectionalDerivative)
UNSUPPORTED(fmi2SetRealInputDerivatives)
UNSUPPORTED(fmi2GetRealOutputDerivatives)
