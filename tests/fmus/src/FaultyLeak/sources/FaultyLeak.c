/* FaultyLeak: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyLeak"
#define FAULTY_GUID "{9b0c0007-fa17-4e57-8d1e-000000000007}"
#define FAULTY_KIND FAULT_LEAK
#include "faulty.c"
