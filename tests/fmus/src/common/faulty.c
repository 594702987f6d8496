/* Deliberately faulty FMI 2.0 variants of the three-mass oscillator, for the reliability tests.
 *
 * One translation unit: the oscillator's equations (ThreeMassOscillator.c) and the shared FMI 2.0
 * implementation (fmi2common.c) are included unchanged, with fmi2DoStep and fmi2Reset renamed so
 * that this file can wrap them.  A model's own source defines, before including this file,
 *
 *   FAULTY_IDENTIFIER  its modelIdentifier (a string)
 *   FAULTY_GUID        its GUID (a string)
 *   FAULTY_KIND        one of the FAULT_* below
 *
 * and the FMU behaves like the oscillator except for its fault, which fires when k > FAULTY_K
 * (1.2) for all but FAULT_RESET (always) and FAULT_PRINT (whose printing is at every step; at
 * k > 1.2 it also aborts).
 */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "model.h"

#define FAULT_ERROR 1 /* fmi2DoStep logs "spring broke: k = ... > 1.2" and returns fmi2Error */
#define FAULT_NAN 2   /* fmi2DoStep returns fmi2OK with NaN states (so NaN outputs) */
#define FAULT_CRASH 3 /* fmi2DoStep raises SIGSEGV */
#define FAULT_HANG 4  /* fmi2DoStep never returns */
#define FAULT_RESET 5 /* fmi2Reset always fails */
#define FAULT_PRINT 6 /* fmi2DoStep prints 4 KiB to stdout and a line to stderr at every step;
                         at k > 1.2 it prints its last words and aborts */
#define FAULT_LEAK 7  /* fmi2DoStep allocates (and touches) 16 MiB it never frees */
#define FAULT_FORK 8  /* fmi2DoStep forks (once per process) a helper that writes its pid into
                         the folder $COSIM_TEST_PID_DIR and sleeps for 10 minutes */
#define FAULT_STUBBORN 9 /* fmi2DoStep ignores SIGTERM and never returns */

#define FAULTY_K 1.2

#if !defined(FAULTY_IDENTIFIER) || !defined(FAULTY_GUID) || !defined(FAULTY_KIND)
#error "define FAULTY_IDENTIFIER, FAULTY_GUID and FAULTY_KIND before including faulty.c"
#endif

/* the oscillator, its model_info renamed out of the way */
#define model_info oscillator_model_info
#include "ThreeMassOscillator.c"
#undef model_info

const ModelInfo model_info = {
    FAULTY_IDENTIFIER, FAULTY_GUID, NV, vars, 6, X1, DX1,
    check, calculated, derivatives, outputs, tangent,
};

/* the FMI 2.0 implementation, with the two functions wrapped here renamed */
#undef fmi2DoStep
#define fmi2DoStep oscillator_fmi2DoStep
#undef fmi2Reset
#define fmi2Reset oscillator_fmi2Reset
#include "fmi2common.c"
#undef fmi2DoStep
#define fmi2DoStep fmi2FullName(fmi2DoStep)
#undef fmi2Reset
#define fmi2Reset fmi2FullName(fmi2Reset)

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    fmi2Status status;
    int faulty = c && c->mode == MODE_RUN && c->v[K] > FAULTY_K;
#if FAULTY_KIND == FAULT_ERROR
    if (faulty) {
        c->mode = MODE_ERROR;
        FAIL(c, "spring broke: k = %g > %g", c->v[K], FAULTY_K);
    }
#elif FAULTY_KIND == FAULT_CRASH
    if (faulty) raise(SIGSEGV);
#elif FAULTY_KIND == FAULT_HANG
    if (faulty) {
        volatile unsigned long spin = 0;
        for (;;) spin++;
    }
#elif FAULTY_KIND == FAULT_STUBBORN
    if (faulty) {
        volatile unsigned long spin = 0;
        signal(SIGTERM, SIG_IGN);
        for (;;) spin++;
    }
#elif FAULTY_KIND == FAULT_PRINT
    if (c && c->mode == MODE_RUN) {
        int line;
        for (line = 0; line < 64; line++)
            printf("FaultyPrint chatter %02d at t = %-12g .................................\n", line,
                   currentCommunicationPoint);
        fprintf(stderr, "FaultyPrint stderr at t = %g\n", currentCommunicationPoint);
        if (faulty) {
            printf("FaultyPrint last words: k = %g is too stiff\n", c->v[K]);
            fflush(stdout);
            abort();
        }
    }
#elif FAULTY_KIND == FAULT_LEAK
    {
        static void *volatile leaked = NULL; /* a chain the compiler cannot prove unused */
        if (faulty) {
            size_t size = (size_t)16 << 20;
            char *leak = (char *)malloc(size);
            if (leak) {
                memset(leak, 1, size); /* resident, not only reserved */
                *(void **)leak = leaked;
                leaked = leak;
            }
        }
    }
#elif FAULTY_KIND == FAULT_FORK
    {
        static int forked = 0;
        const char *folder = getenv("COSIM_TEST_PID_DIR");
        if (faulty && folder && !forked) {
            pid_t child;
            forked = 1;
            child = fork();
            if (child == 0) {
                char path[4096];
                FILE *file;
                snprintf(path, sizeof path, "%s/%d", folder, (int)getpid());
                file = fopen(path, "w");
                if (file) {
                    fprintf(file, "%d\n", (int)getpid());
                    fclose(file);
                }
                sleep(600);
                _exit(0);
            }
        }
    }
#elif FAULTY_KIND == FAULT_NAN
    /* a step that "succeeds" with NaN states, so NaN outputs (the integrator is not run: it
       would reject NaN states) */
    if (faulty) {
        int i;
        for (i = 0; i < M->nx; i++) c->v[M->x0 + i] = NAN;
        c->time = currentCommunicationPoint + communicationStepSize;
        return fmi2OK;
    }
#endif
    (void)faulty;
    status = oscillator_fmi2DoStep(comp, currentCommunicationPoint, communicationStepSize,
                                   noSetFMUStatePriorToCurrentPoint);
    return status;
}

fmi2Status fmi2Reset(fmi2Component comp) {
#if FAULTY_KIND == FAULT_RESET
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    FAIL(c, "fmi2Reset: this FMU cannot be reset (deliberately)");
#else
    return oscillator_fmi2Reset(comp);
#endif
}
