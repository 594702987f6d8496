/* FaultyNaN: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyNaN"
#define FAULTY_GUID "{9b0c0002-fa17-4e57-8d1e-000000000002}"
#define FAULTY_KIND FAULT_NAN
#include "faulty.c"
