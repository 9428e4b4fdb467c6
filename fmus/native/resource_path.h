/* A file of the FMU's resources folder, from the fmuResourceLocation the host gave
 * fmi2Instantiate (a `file:` URI: file:///path, file://localhost/path or file:/path, with
 * %-escapes), for the model files that read a resource (the MPCs' QP data). */
#ifndef RESOURCE_PATH_H
#define RESOURCE_PATH_H

#include "model.h"

/* The file `name` of the resources folder as a local path in `path`; 0 on success, -1 (with a
 * log line) without a usable resource location. */
int model_resource_path(ModelInstance *m, const char *name, char *path, size_t size);

#endif
