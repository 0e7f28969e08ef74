/* The contract between a test model and the FMI glue (fmi2_glue.c, fmi3_glue.c).
 *
 * A model is plain C: no FMI type or header.  Its variables live in three arrays indexed
 * by value reference (each value reference belongs to one of them, as the model
 * description declares); models keep internal states past N_VARIABLES in ``real``. */
#ifndef MODEL_H
#define MODEL_H

#define N_VARIABLES 64
#define N_REAL 160

typedef struct {
    double real[N_REAL];
    int integer[N_VARIABLES];
    int boolean[N_VARIABLES];
    double time;
    int steps;
} Model;

/* Start values of every variable (before the importer sets any). */
void model_defaults(Model *m);
/* After the importer set parameters and start values: derived values, initial outputs. */
void model_initialize(Model *m);
/* Outputs that depend directly on inputs (called before every get). */
void model_outputs(Model *m);
/* Advance from m->time by h with the inputs held; 0 when done, nonzero to discard. */
int model_step(Model *m, double h);

#endif
