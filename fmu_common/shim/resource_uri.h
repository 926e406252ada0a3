/* The FMU's resources folder from the location a host gives at instantiation (resource_uri.c). */
#ifndef SHIM_RESOURCE_URI_H
#define SHIM_RESOURCE_URI_H

#include <stddef.h>

/* `location` is a file URI (file:/path, file:///path, file://localhost/path, percent-encoded or
 * not) or, with `plain_path_allowed`, a plain absolute path. Gives 1 with `folder` the real path
 * of the existing folder it names, else 0 with `why` saying what is wrong with it. */
int shim_resource_folder(const char *location, int plain_path_allowed, char *folder, size_t size,
                         char *why, size_t why_size);

#endif
