/* EulerOscillator: the three-mass oscillator, Co-Simulation by fixed-step Euler (see euler.c). */
#define EULER_IDENTIFIER "EulerOscillator"
#define EULER_GUID "{e0e0e0e0-1e57-4c0d-9a1e-0000000000015}"
#include "euler.c"
