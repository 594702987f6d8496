/* FaultyVariable: the three-mass oscillator unchanged, behind a model description that declares
 * one more output (z, value reference 99) than the binary has (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyVariable"
#define FAULTY_GUID "{9b0c0099-fa17-4e57-8d1e-000000000099}"
#define FAULTY_KIND 0 /* none of the faults: the binary is the oscillator */
#include "faulty.c"
