/* The FMU's resources folder as a local path (resource_path.h). */
#include "resource_path.h"

#include <stdio.h>
#include <string.h>

static int hex_digit(char c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                                                                                     : -1;
}

static int ascii_lower(unsigned char c) { return c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c; }

int ascii_strncasecmp(const char *a, const char *b, size_t n)
{
    for (; n; n--, a++, b++) {
        int x = ascii_lower((unsigned char)*a), y = ascii_lower((unsigned char)*b);
        if (x != y || !x) return x - y;
    }
    return 0;
}

int model_resource_path(ModelInstance *m, const char *name, char *path, size_t size)
{
    const char *uri = m->resource_location;
    if (!uri || ascii_strncasecmp(uri, "file:", 5) != 0) {
        model_log(m, fmi2Error, "%s '%s': the resource location %s is not a file: URI; %s is needed", MODEL_NAME,
                  m->instance_name, uri ? uri : "(none)", name);
        return -1;
    }
    uri += 5;
    if (strncmp(uri, "///", 3) == 0) uri += 2;                              /* file:///path */
    else if (ascii_strncasecmp(uri, "//localhost/", 12) == 0) uri += 11;    /* file://localhost/path */
    else if (strncmp(uri, "//", 2) == 0) {                                  /* file://host/path */
        model_log(m, fmi2Error, "%s '%s': the resource location %s is on another host; %s is needed", MODEL_NAME,
                  m->instance_name, m->resource_location, name);
        return -1;
    }
    size_t used = 0;                                                        /* file:/path */
    for (; *uri && used + 1 < size; uri++) {
        int high, low;
        if (*uri == '%' && (high = hex_digit(uri[1])) >= 0 && (low = hex_digit(uri[2])) >= 0) {
            path[used++] = (char)(16 * high + low);
            uri += 2;
        } else {
            path[used++] = *uri;
        }
    }
#ifdef _WIN32
    /* a drive letter (RFC 8089: file:///C:/x/y, file:/C:/x/y): the path is C:/x/y, not /C:/x/y */
    int letter = used > 2 ? ascii_lower((unsigned char)path[1]) : 0;
    if (letter >= 'a' && letter <= 'z' && path[0] == '/' && path[2] == ':' && (used == 3 || path[3] == '/'))
        memmove(path, path + 1, --used);
#endif
    int written = snprintf(path + used, size - used, "%s%s", used && path[used - 1] == '/' ? "" : "/", name);
    if (*uri || written < 0 || (size_t)written >= size - used) {
        model_log(m, fmi2Error, "%s '%s': the resource path of %s is too long", MODEL_NAME, m->instance_name, name);
        return -1;
    }
    return 0;
}
