/* FaultyCrash: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyCrash"
#define FAULTY_GUID "{9b0c0003-fa17-4e57-8d1e-000000000003}"
#define FAULTY_KIND FAULT_CRASH
#include "faulty.c"
