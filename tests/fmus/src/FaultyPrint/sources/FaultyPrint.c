/* FaultyPrint: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyPrint"
#define FAULTY_GUID "{9b0c0006-fa17-4e57-8d1e-000000000006}"
#define FAULTY_KIND FAULT_PRINT
#include "faulty.c"
