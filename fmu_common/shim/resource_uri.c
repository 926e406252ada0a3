/* The FMU's resources folder from a host's resource location (resource_uri.h).
 *
 * Hosts differ: fmpy gives file:///path with every byte outside [A-Za-z0-9/._~-] percent-encoded
 * (a folder named x_ü arrives as x_%C3%BC), others give file:/path or file://localhost/path, and
 * some put the path in unencoded. The URI's path is decoded as a whole (a resources folder has
 * no query or fragment, so '?' and '#' are part of the name); where the decoded path is no
 * folder but the undecoded one is (a literal '%' a host did not encode), that one is taken.
 */
#define _GNU_SOURCE
#include "resource_uri.h"

#include <ctype.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <fcntl.h>
#include <sys/stat.h>

static int hex_value(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    c = (char)tolower((unsigned char)c);
    return c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
}

/* Percent-decodes `text` into `out`; a '%' not followed by two hex digits stays as it is.
 * 0 when the result would hold a NUL byte (%00) or does not fit. */
static int percent_decode(const char *text, char *out, size_t size) {
    size_t n = 0;
    for (; *text != '\0'; text++) {
        char c = *text;
        if (c == '%' && hex_value(text[1]) >= 0 && hex_value(text[2]) >= 0) {
            c = (char)(hex_value(text[1]) * 16 + hex_value(text[2]));
            if (c == '\0') return 0;
            text += 2;
        }
        if (n + 1 >= size) return 0;
        out[n++] = c;
    }
    out[n] = '\0';
    return 1;
}

/* The path part of a file URI, or NULL with `why` set. */
static const char *uri_path(const char *uri, char *why, size_t why_size) {
    const char *rest = uri + 5; /* after "file:" */
    if (strncmp(rest, "//", 2) != 0) {
        if (*rest == '/') return rest; /* file:/path */
        snprintf(why, why_size, "the file URI \"%s\" has no absolute path", uri);
        return NULL;
    }
    const char *authority = rest + 2, *path = strchr(authority, '/');
    size_t length = path ? (size_t)(path - authority) : strlen(authority);
    if (path == NULL) {
        snprintf(why, why_size, "the file URI \"%s\" has no path", uri);
        return NULL;
    }
    if (length != 0 && !(length == 9 && strncasecmp(authority, "localhost", 9) == 0)) {
        snprintf(why, why_size, "the file URI \"%s\" names the host \"%.*s\", not this machine", uri,
                 (int)length, authority);
        return NULL;
    }
    return path;
}

static int real_folder(const char *path, char *folder, size_t size) {
    char found[PATH_MAX];
    struct stat info;
    if (realpath(path, found) == NULL || stat(found, &info) != 0 || !S_ISDIR(info.st_mode)) return 0;
    if (strlen(found) >= size) return 0;
    snprintf(folder, size, "%s", found);
    return 1;
}

int shim_resource_folder(const char *location, int plain_path_allowed, char *folder, size_t size,
                         char *why, size_t why_size) {
    char decoded[PATH_MAX];
    if (location == NULL || *location == '\0') {
        snprintf(why, why_size, "the resource location is %s", location == NULL ? "NULL" : "empty");
        return 0;
    }
    const char *path = NULL;
    if (strncasecmp(location, "file:", 5) == 0) {
        if ((path = uri_path(location, why, why_size)) == NULL) return 0;
    } else if (plain_path_allowed && location[0] == '/') {
        if (real_folder(location, folder, size)) return 1;
        snprintf(why, why_size, "the resource path \"%s\" is not a folder", location);
        return 0;
    } else {
        snprintf(why, why_size, "the resource location \"%s\" is not a file URI (file:///...)", location);
        return 0;
    }
    if (!percent_decode(path, decoded, sizeof decoded)) {
        snprintf(why, why_size, "the resource location \"%s\" has a %%00 or is too long", location);
        return 0;
    }
    if (real_folder(decoded, folder, size) || real_folder(path, folder, size)) return 1;
    snprintf(why, why_size, "the resource location \"%s\" names no folder (%s)", location, decoded);
    return 0;
}

/* pythonfmu's binary (0.7.0, and pythonfmu3's) removes "file://" and turns "%20" into a space, and
 * decodes nothing else: it gets file:// and the real path as it is. A real path holding "%20"
 * goes by a descriptor of the folder above it (kept in *fd until the instance is freed), so that the
 * resources folder's parent is still the unzipped FMU. */
int shim_pythonfmu_location(const char *folder, char *uri, size_t size, int *fd, char *why, size_t why_size) {
    char parent[PATH_MAX];
    *fd = -1;
    if (strstr(folder, "%20") == NULL) {
        snprintf(uri, size, "file://%s", folder);
        return 1;
    }
    snprintf(parent, sizeof parent, "%s", folder);
    char *name = strrchr(parent, '/');
    *name++ = '\0';
    if (strstr(name, "%20") == NULL && (*fd = open(parent[0] ? parent : "/", O_PATH | O_DIRECTORY | O_CLOEXEC)) >= 0) {
        snprintf(uri, size, "file:///proc/self/fd/%d/%s", *fd, name);
        return 1;
    }
    snprintf(why, why_size, "the resources folder %s cannot be passed to pythonfmu (it reads \"%%20\" as a space)",
             folder);
    return 0;
}
