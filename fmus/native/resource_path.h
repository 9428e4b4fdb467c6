/* A file of the FMU's resources folder, from the fmuResourceLocation the host gave
 * fmi2Instantiate (a `file:` URI: file:///path, file://localhost/path or file:/path, with
 * %-escapes; on Windows file:///C:/path is the path C:/path), for the model files that read a
 * resource (the MPCs' QP data, the Reference's table). */
#ifndef RESOURCE_PATH_H
#define RESOURCE_PATH_H

#include "model.h"

/* The file `name` of the resources folder as a local path in `path`; 0 on success, -1 (with a
 * log line) without a usable resource location. */
int model_resource_path(ModelInstance *m, const char *name, char *path, size_t size);

/* POSIX strncasecmp in the C locale, for Windows too (which has no <strings.h>): the first n
 * characters of a and b compared with ASCII letters folded to lower case; <0, 0 or >0. */
int ascii_strncasecmp(const char *a, const char *b, size_t n);

#endif
