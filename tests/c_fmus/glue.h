/* What fmi2_glue.c and fmi3_glue.c share: strings and the resources folder of a Model. */
#ifndef GLUE_H
#define GLUE_H

#include <string.h>

#include "model.h"

/* Copy a String value into a model's fixed buffer (longer values are cut). */
static void copy_string(char target[STRING_SIZE], const char *value) {
    strncpy(target, value ? value : "", STRING_SIZE - 1);
    target[STRING_SIZE - 1] = '\0';
}

/* The resources folder as a file path ending in '/': FMI 2.0 passes a file URI
 * (file:///path or file:/path), FMI 3.0 a path. */
static void set_resources(Model *m, const char *location) {
    const char *path = location ? location : "";
    if (strncmp(path, "file://", 7) == 0) path += 7;
    else if (strncmp(path, "file:", 5) == 0) path += 5;
    size_t n = strlen(path);
    if (n + 2 > RESOURCES_SIZE) n = RESOURCES_SIZE - 2;
    memcpy(m->resources, path, n);
    if (n == 0 || path[n - 1] != '/') m->resources[n++] = '/';
    m->resources[n] = '\0';
}

/* model_defaults on a cleared model that keeps its resources folder (fmiReset). */
static void reset_model(Model *m) {
    char resources[RESOURCES_SIZE];
    memcpy(resources, m->resources, RESOURCES_SIZE);
    memset(m, 0, sizeof(Model));
    memcpy(m->resources, resources, RESOURCES_SIZE);
    model_defaults(m);
}

#endif
