/* FaultyReset: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyReset"
#define FAULTY_GUID "{9b0c0005-fa17-4e57-8d1e-000000000005}"
#define FAULTY_KIND FAULT_RESET
#include "faulty.c"
