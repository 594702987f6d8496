/* FaultyStubborn: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyStubborn"
#define FAULTY_GUID "{9b0c0009-fa17-4e57-8d1e-000000000009}"
#define FAULTY_KIND FAULT_STUBBORN
#include "faulty.c"
