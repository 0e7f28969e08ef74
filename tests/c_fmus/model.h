/* The contract between a test model and the FMI glue (fmi2_glue.c, fmi3_glue.c).
 *
 * A model is plain C: no FMI type or header.  Its variables live in three arrays indexed
 * by value reference (each value reference belongs to one of them, as the model
 * description declares); models keep internal states past N_VARIABLES in ``real``. */
#ifndef MODEL_H
#define MODEL_H

#define N_VARIABLES 64
#define N_REAL 160
#define STRING_SIZE 64
#define RESOURCES_SIZE 1024

/* What model_step returns. */
enum { STEP_DONE = 0, STEP_DISCARD = 1, STEP_DONE_TERMINATE = 2 };

typedef struct {
    double real[N_REAL];          /* Real; FMI 3.0 Float64, Float32 */
    int integer[N_VARIABLES];     /* Integer, Enumeration; Int8 ... Int32, UInt8, UInt16 */
    int boolean[N_VARIABLES];
    long long wide[N_VARIABLES];  /* FMI 3.0 Int64, UInt32, Enumeration */
    unsigned long long uwide[N_VARIABLES]; /* FMI 3.0 UInt64 */
    char string[N_VARIABLES][STRING_SIZE]; /* String (longer values are cut) */
    char resources[RESOURCES_SIZE]; /* the FMU's resources/ folder, ending in '/' */
    unsigned char unreadable[N_VARIABLES]; /* set by a model: a get of it fails (logged) */
    double time;
    int steps;
} Model;

/* Start values of every variable (before the importer sets any). */
void model_defaults(Model *m);
/* After the importer set parameters and start values: derived values, initial outputs. */
void model_initialize(Model *m);
/* Outputs that depend directly on inputs (called before every get). */
void model_outputs(Model *m);
/* Advance from m->time by h with the inputs held: STEP_DONE, STEP_DISCARD, or
 * STEP_DONE_TERMINATE (done, and the model asks to end the simulation). */
int model_step(Model *m, double h);

#endif
