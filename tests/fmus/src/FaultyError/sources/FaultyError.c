/* FaultyError: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyError"
#define FAULTY_GUID "{9b0c0001-fa17-4e57-8d1e-000000000001}"
#define FAULTY_KIND FAULT_ERROR
#include "faulty.c"
