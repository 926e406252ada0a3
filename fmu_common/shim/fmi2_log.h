/* Messages to an FMI 2.0 host's logger from C code in front of an FMU binary (model-free).
 *
 * FMI 2.0 passes the logger's `message` as a printf format string, and hosts format it (fmpy's
 * logger proxy calls vsnprintf on it). A message holding text from outside (a value, a name, an
 * inner binary's message) must reach the host with every '%' doubled: a "%s" or "%n" in it would
 * otherwise make the host read or write through arguments that were never passed, and crash.
 * Without a logger the message goes to stderr.
 */
#ifndef FMI2_LOG_H
#define FMI2_LOG_H

#include <stdarg.h>
#include <stdio.h>

#include "fmi2Functions.h"

#define FMI2_LOG_MESSAGE_SIZE 8192

/* `text` into `out` (of `size` bytes) with every '%' doubled, cut to fit. */
static void fmi2_escape_percent(const char *text, char *out, size_t size) {
    size_t n = 0;
    for (; text != NULL && *text != '\0' && n + 2 < size; text++) {
        if (*text == '%') out[n++] = '%';
        out[n++] = *text;
    }
    out[n] = '\0';
}

/* `text` to the host's logger, escaped, as the format itself with no arguments. */
static void fmi2_pass_message(const fmi2CallbackFunctions *callbacks, const char *name, fmi2Status status,
                              const char *category, const char *text) {
    char escaped[2 * FMI2_LOG_MESSAGE_SIZE];
    fmi2_escape_percent(text, escaped, sizeof escaped);
    if (callbacks != NULL && callbacks->logger != NULL) {
        callbacks->logger(callbacks->componentEnvironment, name ? name : "", status,
                          category ? category : "", escaped);
    } else {
        fprintf(stderr, "%s: %s\n", name ? name : "", text ? text : "");
    }
}

/* A printf-formatted message at `status`, in the category logStatusError or logStatusWarning. */
static void fmi2_log(const fmi2CallbackFunctions *callbacks, const char *name, fmi2Status status,
                     const char *format, ...) {
    char message[FMI2_LOG_MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    fmi2_pass_message(callbacks, name, status, status >= fmi2Error ? "logStatusError" : "logStatusWarning",
                      message);
}

#endif
