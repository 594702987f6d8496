/* FaultyHang: the three-mass oscillator with a deliberate fault (see faulty.c). */
#define FAULTY_IDENTIFIER "FaultyHang"
#define FAULTY_GUID "{9b0c0004-fa17-4e57-8d1e-000000000004}"
#define FAULTY_KIND FAULT_HANG
#include "faulty.c"
