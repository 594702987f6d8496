/* FaultyFork: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyFork"
#define FAULTY_GUID "{9b0c0008-fa17-4e57-8d1e-000000000008}"
#define FAULTY_KIND FAULT_FORK
#include "faulty.c"
