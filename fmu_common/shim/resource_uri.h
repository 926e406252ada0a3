/* The FMU's resources folder from the location a host gives at instantiation (resource_uri.c). */
#ifndef SHIM_RESOURCE_URI_H
#define SHIM_RESOURCE_URI_H

#include <stddef.h>

/* `location` is a file URI (file:/path, file:///path, file://localhost/path, percent-encoded or
 * not) or, with `plain_path_allowed`, a plain absolute path. Gives 1 with `folder` the real path
 * of the existing folder it names, else 0 with `why` saying what is wrong with it. */
int shim_resource_folder(const char *location, int plain_path_allowed, char *folder, size_t size,
                         char *why, size_t why_size);

/* The resource location to hand pythonfmu's binary for the real folder `folder` (see
 * resource_uri.c); *fd is a descriptor to close at the instance's end, or -1. 0 with `why`
 * when the folder cannot be passed. */
int shim_pythonfmu_location(const char *folder, char *uri, size_t size, int *fd, char *why, size_t why_size);

#endif
